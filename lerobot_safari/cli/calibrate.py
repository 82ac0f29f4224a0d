"""safari-calibrate: store err_train and held-out uncertainty quantiles in a trained SAFARI checkpoint.

After `lerobot-train --policy.type=safari --dataset.eval_split=0.1 ...` the held-out episodes are the ones
lerobot-train held out (recomputed with LeRobot's own split from the checkpoint's train_config.json):

    safari-calibrate --policy_path=outputs/train/safari/checkpoints/last/pretrained_model

Episodes can also be given explicitly: --train_episodes='[0,1,2]' --heldout_episodes='[3]'.

With a simulator, also a conformal stop threshold from the policy's own validation rollouts (starts 3000+,
outside the reserved test seeds): the episode-max u that at most `false_stop_rate` of successful episodes
exceed (`calibration.conformal_threshold`). The policy's default failure_rule="auto" then stops on it:

    safari-calibrate --policy_path=... --env.type=safari_fetch_pick_place --env.perturb_steps=10 \
        --validation_episodes=50 --false_stop_rate=0.1
"""

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path

from lerobot.configs import parser
from lerobot.configs.train import TrainPipelineConfig
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.datasets.factory import make_train_eval_datasets
from lerobot.envs.configs import EnvConfig
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.constants import OBS_STATE

from lerobot_safari.cli.common import run_cli
from lerobot_safari.envs.configs import TEST_SEEDS
from lerobot_safari.hub import push_policy_to_hub, write_policy_folder
from lerobot_safari.modeling_safari import SafariPolicy
from lerobot_safari.seeds import VALIDATION_SEED_START as VALIDATION_SEED
from lerobot_safari.seeds import validation_seeds
from lerobot_safari.training import (
    calibrate_policy,
    check_dataset_matches,
    check_same_dataset,
    load_frames,
    state_dim_names,
)


@dataclass
class CalibrateConfig:
    # A `pretrained_model` folder written by lerobot-train (or save_pretrained).
    policy_path: Path | None = None
    # The training dataset; defaults to the one in the checkpoint's train_config.json.
    dataset_repo_id: str | None = None
    dataset_root: Path | None = None
    # Episodes the policy was trained on and held-out episodes it never saw. Default: the split
    # lerobot-train made (dataset.episodes and dataset.eval_split in train_config.json).
    train_episodes: list[int] | None = None
    heldout_episodes: list[int] | None = None
    # Where to write the calibrated policy; default: in place.
    output_dir: Path | None = None
    # Measured results to state in the model card: lerobot-eval's eval_info.json (its "overall" entry).
    results_path: Path | None = None
    push_to_hub: bool = False
    repo_id: str | None = None
    # A conformal stop threshold from validation rollouts in this simulator (--env.type=...; 0 episodes: none).
    env: EnvConfig | None = None
    validation_episodes: int = 0
    validation_seed: int = VALIDATION_SEED
    false_stop_rate: float = 0.1

    def __post_init__(self):
        if self.policy_path is None:
            raise ValueError("--policy_path is required (a pretrained_model folder)")
        if self.validation_episodes < 0:
            raise ValueError(f"--validation_episodes must be >= 0, got {self.validation_episodes}")
        if self.validation_episodes and self.env is None:
            raise ValueError("--validation_episodes needs a simulator to roll out in: pass --env.type=...")
        if not 0 < self.false_stop_rate < 1:
            raise ValueError(f"--false_stop_rate must be in (0, 1), got {self.false_stop_rate}")
        seeds = range(self.validation_seed, self.validation_seed + self.validation_episodes)
        if self.validation_episodes and (set(seeds) & set(TEST_SEEDS)):
            raise ValueError(
                f"--validation_seed={self.validation_seed} with {self.validation_episodes} episodes overlaps the "
                f"reserved test seeds {TEST_SEEDS.start}-{TEST_SEEDS.stop - 1}: choose starts outside them"
            )
        if self.push_to_hub and not self.repo_id:
            raise ValueError("--push_to_hub=true needs --repo_id")


def split_from_train_config(policy_path: Path) -> tuple[str, Path | None, list[int], list[int]]:
    """Dataset and (train, held-out) episodes as lerobot-train split them for this checkpoint."""
    train_config = policy_path / "train_config.json"
    if not train_config.is_file():
        raise FileNotFoundError(
            f"{train_config} not found: pass --dataset_repo_id, --train_episodes and --heldout_episodes"
        )
    cfg = TrainPipelineConfig.from_pretrained(policy_path)
    if cfg.dataset.eval_split == 0.0:
        raise ValueError(
            f"{policy_path} was trained with dataset.eval_split=0 (no held-out episodes): retrain with "
            "--dataset.eval_split=0.1 or pass --heldout_episodes with episodes that were not trained on"
        )
    train_ds, eval_ds = make_train_eval_datasets(cfg)
    return cfg.dataset.repo_id, cfg.dataset.root, list(train_ds.episodes), list(eval_ds.episodes)


def eval_results(path: Path) -> dict:
    """The model card's results entry from lerobot-eval's eval_info.json."""
    if not Path(path).is_file():
        raise FileNotFoundError(
            f"--results_path={path} does not exist (expected lerobot-eval's eval_info.json)"
        )
    overall = json.loads(Path(path).read_text()).get("overall")
    if not overall or "pc_success" not in overall:
        raise ValueError(
            f"--results_path={path} has no 'overall.pc_success': is it lerobot-eval's eval_info.json?"
        )
    return {
        f"lerobot-eval, {overall.get('n_episodes', '?')} episodes": f"{overall['pc_success']:.1f} % success "
        f"(avg sum reward {overall.get('avg_sum_reward', float('nan')):.3g})"
    }


def calibrate(cfg: CalibrateConfig) -> dict:
    path = Path(cfg.policy_path)
    if cfg.train_episodes is None or cfg.heldout_episodes is None or cfg.dataset_repo_id is None:
        repo_id, root, train_eps, heldout_eps = split_from_train_config(path)
    else:
        repo_id, root, train_eps, heldout_eps = cfg.dataset_repo_id, cfg.dataset_root, [], []
    repo_id = cfg.dataset_repo_id or repo_id
    root = cfg.dataset_root or root
    train_eps = cfg.train_episodes if cfg.train_episodes is not None else train_eps
    heldout_eps = cfg.heldout_episodes if cfg.heldout_episodes is not None else heldout_eps
    overlap = sorted(set(train_eps) & set(heldout_eps))
    if overlap:
        raise ValueError(f"held-out episodes must not be trained on; both lists contain {overlap}")
    if not (path / "config.json").is_file():
        raise FileNotFoundError(f"--policy_path={path} is not a policy folder (no config.json in it)")
    policy = SafariPolicy.from_pretrained(path)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(path))
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    check_dataset_matches(policy.config, meta)
    check_same_dataset(pre, meta, train_eps, OBS_STATE)
    summary = calibrate_policy(
        policy,
        load_frames(repo_id, root, train_eps, policy.config, pre),
        load_frames(repo_id, root, heldout_eps, policy.config, pre),
        state_names=state_dim_names(policy.config, meta.features),
    )
    summary.update(train_episodes=len(train_eps), heldout_episodes=heldout_eps)
    training = {"train_episodes": len(train_eps), "held-out (calibration) episodes": heldout_eps}
    if cfg.validation_episodes:
        stop = calibrate_conformal_stop(policy, pre, post, cfg)
        summary.update(stop)
        training["conformal stop"] = (
            f"u > {stop['conformal_stop_u']:.4g}: at most {cfg.false_stop_rate:.0%} of successes stopped "
            f"({stop['validation_successes']} of {cfg.validation_episodes} validation episodes solved)"
        )
    out = Path(cfg.output_dir) if cfg.output_dir else path
    results = eval_results(cfg.results_path) if cfg.results_path else None
    write_policy_folder(policy, pre, post, out, repo_id, training, results)
    if out != path and (path / "train_config.json").is_file():
        (out / "train_config.json").write_text((path / "train_config.json").read_text())
    print(json.dumps(summary, indent=2))
    print(f"calibrated policy written to {out}")
    if cfg.push_to_hub:
        print(push_policy_to_hub(policy, pre, post, cfg.repo_id, None, repo_id, training, results))
    return summary


def calibrate_conformal_stop(policy: SafariPolicy, pre, post, cfg: CalibrateConfig) -> dict:
    """Roll the policy out (as configured: BC or hybrid, no stop) on the validation starts and store the
    conformal stop threshold of its successful episodes."""
    from lerobot_safari.evaluation import validation_rollouts, validation_stop_threshold

    seeds = validation_seeds(cfg.validation_episodes, cfg.validation_seed)
    results = validation_rollouts(policy, pre, post, cfg.env, seeds)
    threshold, n_solved = validation_stop_threshold(results, cfg.false_stop_rate)
    if math.isinf(threshold):
        logging.warning(
            "%d successful validation episodes of %d are too few for a %.0f%% false-stop bound: the conformal "
            "stop never fires (threshold inf); roll out more (--validation_episodes)",
            n_solved,
            len(seeds),
            100 * cfg.false_stop_rate,
        )
    policy.set_conformal_stop(threshold)
    return {
        "conformal_stop_u": threshold,
        "false_stop_rate": cfg.false_stop_rate,
        "validation_seeds": [seeds[0], seeds[-1]],
        "validation_successes": n_solved,
        "factor_failure_threshold": policy.judge.stop_level("factor"),
    }


@parser.wrap()
def calibrate_cli(cfg: CalibrateConfig) -> None:
    calibrate(cfg)


def main() -> None:
    run_cli("safari-calibrate", calibrate_cli)


if __name__ == "__main__":
    main()
