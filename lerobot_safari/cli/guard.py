"""safari-guard: a LeRobot policy folder in which any pretrained LeRobot policy acts and SAFARI stops it in time.

safari-guard --actor.path=outputs/train/act/checkpoints/last/pretrained_model \\
    --judge.path=outputs/train/safari/checkpoints/last/pretrained_model --output_dir=outputs/guarded \\
    --env.type=safari_fetch_pick_place --env.obs_layout=split --env.perturb_steps=10 \\
    --validation_episodes=50 --false_stop_rate=0.1
lerobot-eval --policy.path=outputs/guarded --env.type=safari_fetch_pick_place --env.obs_layout=split ...

--obs_layout=flat (with --env.type) writes a guard that reads the task's whole state as one observation.state, the
only state LeRobot 0.6.1's `lerobot-rollout` hands a policy, and splits it for an actor and a judge trained on the
split layout: `lerobot-rollout --robot.type=safari_sim --policy.path=outputs/guarded` then deploys an ACT
(which needs observation.environment_state) on a state task. Its validation rollouts run in the flat layout.

With --env.type and --validation_episodes, the guarded actor runs that many validation episodes (starts 3000+,
outside the test seeds) without a stop, and the stop threshold becomes the conformal level of u over its
successful episodes (at most --false_stop_rate of them would have been stopped). No sim of your robot? Calibrate
on the actor's own recorded episodes instead (lerobot-rollout, lerobot-record, safari-record, the dagger strategy):

safari-guard --actor.path=A --judge.path=J --output_dir=outputs/guarded \
    --episodes.repo_id=me/so101_runs --episodes.root=DIR [--episodes.success_key=next.success | \
    --episodes.failed='[3,7]']     # default outcome: LeRobot's per-frame `intervention` column

The judge replays the recorded frames in order (`lerobot_safari.replay`); an episode a person took over counts as
not solved alone. Without either, the judge's own failure threshold stops.

--score=learned (the default where it can be fit) stops on SAFARI's learned judge: the failure log-odds from every
score of the judge so far (`judge.FailurePredictor`), fit on the calibration episodes of both outcomes (two folds,
its level conformal on the successes' out-of-fold log-odds). Its knn and rnd inputs read the judge's training
frames: --reference.repo_id/--reference.root/--reference.episodes, by default the dataset and training episodes of
the judge's own lerobot-train run (its train_config.json). --push_to_hub=true --repo_id=<hf_user>/<name> uploads the folder it wrote.
"""

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lerobot.configs import FeatureType, PolicyFeature, parser
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from lerobot_safari.cli.common import run_cli
from lerobot_safari.configuration_safari_guard import SPREAD_SAMPLES, U_LEVEL_SCORES, SafariGuardConfig
from lerobot_safari.judge import (
    LEARNED,
    LEARNED_SCORES,
    FailurePredictor,
    RandomNetworkDistillation,
)
from lerobot_safari.modeling_safari_guard import SafariGuardPolicy, load_part, resolve_folder
from lerobot_safari.seeds import VALIDATION_SEED_START, validation_seeds  # noqa: F401  (the starts it validates on)

STOP_RULES = ("level", "band")
SCORE_CARD = {
    "u": "u along the judge's BC head",
    "u_now": "the denoising error of the current state alone",
    "intent": "u along the actor's own predicted chunk",
    "ensemble": "the judge's dynamics ensemble disagreeing on the actor's action",
    "chunk_shift": "the actor's chunk against its chunk of the step before",
    "chunk_spread": "the spread of the chunks the actor samples at each step (a stochastic actor: diffusion)",
    "learned": "the failure log-odds from every judge score so far, fit on this actor's labelled episodes",
}


@dataclass
class PartPath:
    path: str | None = None  # a pretrained LeRobot policy folder (or a Hub id)


@dataclass
class RecordedEpisodes:
    # A LeRobotDataset of the actor's own episodes (Hub id or local name) and its folder.
    repo_id: str | None = None
    root: Path | None = None
    # Outcomes: a per-frame success column, or the failed episodes (all others solved); default: the per-frame
    # `intervention` column (a takeover = not solved alone).
    success_key: str | None = None
    failed: list[int] | None = None
    intervention_key: str = "intervention"
    # A subset of the dataset's episodes (default: all).
    episodes: list[int] | None = None

    def source(self):
        from lerobot_safari.replay import OutcomeSource

        return OutcomeSource(self.failed, self.success_key, self.intervention_key, self.episodes)

    def load(self):
        from lerobot.datasets import LeRobotDataset

        return LeRobotDataset(self.repo_id, root=self.root)


@dataclass
class ReferenceFrames:
    # The judge's training frames (score "learned": knn's reference states, rnd's fit): a LeRobotDataset (Hub id or
    # local name), its folder, its training episodes (default: every episode). Unset: the judge's train_config.json.
    repo_id: str | None = None
    root: Path | None = None
    episodes: list[int] | None = None


@dataclass
class SafariGuardCliConfig:
    actor: PartPath = field(default_factory=PartPath)
    judge: PartPath = field(default_factory=PartPath)
    output_dir: Path | None = None
    safe_action: str = "zero"
    stop_on_failure: bool = True
    # The stop's score (SafariGuardConfig.score, judge.STEP_SCORES): "u" (u along the judge's BC head), "u_now"
    # (e(s_t) alone), "intent" (u along the actor's own predicted chunk), "ensemble" (the judge's dynamics
    # ensemble disagreeing on the actor's action; a judge trained with dynamics_ensemble_size > 1), "chunk_shift"
    # (the actor's chunk against its chunk of the step before: the action side), "chunk_spread" (the spread of
    # the chunks a stochastic actor, diffusion, samples at each step: `spread_samples` of them), "learned" (SAFARI's learned judge:
    # the failure log-odds from all of them, knn and rnd too, fit on the calibration episodes; see the module
    # docstring). Unset: "learned" where calibration episodes and the judge's training frames are at hand and the
    # episodes hold both outcomes, else "u". The evidence: `report.choose_judge` chose it on tuning seeds
    # (docs/results/judge_fresh2_tune/choice.json); on the fresh test seeds of docs/results/judge_fresh2/ it warns
    # 0.94 of pick-place's failures before their point of no return at 0.05 false stops (u's level 0.87 at 0.11).
    score: str | None = None
    # The judge's training frames for score "learned"; the seed of its rnd networks and of chunk_spread's samples.
    reference: ReferenceFrames = field(default_factory=ReferenceFrames)
    seed: int = 0
    # Score "chunk_spread": the chunks sampled per step (one batched pass of the actor).
    spread_samples: int = SPREAD_SAMPLES
    # The observation layout the guard reads (the env types' --env.obs_layout): "flat" reads the task's whole state
    # as one observation.state and splits it for parts trained on the split layout (SafariGuardConfig
    # .flat_robot_dims); None: the layout its parts read.
    obs_layout: str | None = None
    env: EnvConfig | None = None
    validation_episodes: int = 0
    # The actor's own recorded episodes to calibrate on, in place of --env.type (see the module docstring).
    episodes: RecordedEpisodes = field(default_factory=lambda: RecordedEpisodes())
    false_stop_rate: float = 0.1
    # The stop's level from the calibration episodes: "level" (one conformal level of the episode-max score: at
    # most --false_stop_rate of the successes cross it) or "band" (a level per step since reset, FAIL-Detect's
    # functional conformal band, `calibration.conformal_band`: its shape from half the successes and its c from
    # the other half; a phase where every episode's score runs high does not stop by itself; too few successes:
    # the one level). The default is the rule chosen on tuning seeds by `report.choose_stop_rule` (the most
    # failures warned before their point of no return among rules that keep their false stops):
    # docs/results/judge_fresh2_tune/choice.json, the one level (0.95 warned in time at 0.085 false stops; the
    # band 0.71 at 0.146). The first band, shape and c from the same successes, stopped 0.17 of the test
    # successes at a nominal 0.1 (docs/results/judge_fresh/).
    stop_rule: str = "level"
    push_to_hub: bool = False
    repo_id: str | None = None
    private: bool = False

    def __post_init__(self):
        for name, part in (("actor", self.actor), ("judge", self.judge)):
            if not part.path:
                raise ValueError(f"--{name}.path is required: a pretrained LeRobot policy folder or Hub id")
        if self.output_dir is None:
            raise ValueError("--output_dir is required: the folder the guarded policy is written to")
        if self.validation_episodes and self.env is None:
            raise ValueError("--validation_episodes needs --env.type=... (the task to run the actor in)")
        if self.episodes.repo_id and self.validation_episodes:
            raise ValueError(
                "calibrate either on recorded episodes (--episodes.repo_id) or on validation rollouts in a sim "
                "(--env.type --validation_episodes), not both"
            )
        if self.obs_layout not in (None, "flat", "split"):
            raise ValueError(f"--obs_layout must be 'flat' or 'split' (or unset), got {self.obs_layout!r}")
        if self.obs_layout == "flat" and self.env is None:
            raise ValueError("--obs_layout=flat needs --env.type=... (the task whose state dims it splits)")
        if not 0 < self.false_stop_rate < 1:
            raise ValueError(f"--false_stop_rate must be in (0, 1), got {self.false_stop_rate}")
        if self.stop_rule not in STOP_RULES:
            raise ValueError(f"--stop_rule must be one of {STOP_RULES}, got {self.stop_rule!r}")
        if self.score is not None and self.score not in SCORE_CARD:
            raise ValueError(f"--score must be one of {list(SCORE_CARD)} (or unset), got {self.score!r}")
        if self.score == LEARNED and not (self.validation_episodes or self.episodes.repo_id):
            raise ValueError(
                "--score=learned is fit on labelled calibration episodes: give --env.type with --validation_episodes, "
                "or --episodes.repo_id (the actor's recorded episodes)"
            )
        if self.score not in (None, *U_LEVEL_SCORES) and not (
            self.validation_episodes or self.episodes.repo_id
        ):
            raise ValueError(
                f"--score={self.score} is not in u's units, so the judge's own levels do not apply: calibrate its "
                "level on the actor's episodes (--env.type with --validation_episodes, or --episodes.repo_id)"
            )
        if self.score == LEARNED and self.stop_rule == "band":
            raise ValueError("--stop_rule=band is u's per-step band; --score=learned stops at one level")
        if self.push_to_hub and not self.repo_id:
            raise ValueError("--push_to_hub=true needs --repo_id=<hf_user>/<name>")


def flat_layout(env_cfg: EnvConfig) -> tuple[EnvConfig, list[bool], PolicyFeature]:
    """The task in its flat layout, which of its state dims are the robot's, and its whole-state feature."""
    from lerobot_safari.envs.base import proprio_mask

    names = env_cfg.feature_names.get("agent_pos")
    if names is None:
        raise ValueError(f"--obs_layout=flat needs a state task with named state dims, got {env_cfg.type}")
    flat = dataclasses.replace(env_cfg, obs_layout="flat")
    return flat, proprio_mask(names).tolist(), PolicyFeature(type=FeatureType.STATE, shape=(len(names),))


def build_guard(
    actor_path,
    judge_path,
    safe_action: str = "zero",
    stop_on_failure: bool = True,
    score: str = "u",
    flat: tuple[list[bool], PolicyFeature] | None = None,
    reference: ReferenceFrames | None = None,
    seed: int = 0,
    spread_samples: int = SPREAD_SAMPLES,
):
    """The guarded policy of an actor folder and a judge folder, with its own processors; `flat` (robot dims,
    whole-state feature) makes it read the flat layout: one observation.state (SafariGuardConfig.flat_robot_dims).
    Score "learned": its failure predictor on the judge's training frames (`reference`, `failure_predictor`), not
    fit yet (`fit_learned`)."""
    from lerobot_safari.processor_safari_guard import make_safari_guard_pre_post_processors

    actor = load_part(resolve_folder(actor_path))
    judge = load_part(resolve_folder(judge_path))
    missing = sorted(set(judge[0].config.input_features) - set(actor[0].config.input_features))
    if missing:
        raise ValueError(
            f"the judge reads {missing}, which the actor's observations lack: train the judge on the actor's "
            "dataset (the same features, e.g. --env.obs_layout=split for both)"
        )
    inputs = dict(actor[0].config.input_features)
    if flat is not None:
        inputs = {k: v for k, v in inputs.items() if k not in (OBS_STATE, OBS_ENV_STATE)}
        inputs = {OBS_STATE: flat[1], **inputs}
    predictor = failure_predictor(judge[0], judge[1], reference, seed) if score == LEARNED else None
    config = SafariGuardConfig(
        device="cpu", actor_type=actor[0].config.type, safe_action=safe_action, stop_on_failure=stop_on_failure, score=score,
        flat_robot_dims=None if flat is None else flat[0], spread_samples=spread_samples, spread_seed=seed,
        input_features=inputs, output_features=dict(actor[0].config.output_features),
        failure_model=None if predictor is None else predictor.failure_model(),
    )  # fmt: skip
    guard = SafariGuardPolicy(config, actor=actor, judge=judge, failure_predictor=predictor).eval()
    pre, post = make_safari_guard_pre_post_processors(config)
    return guard, pre, post


def reference_frames(reference: ReferenceFrames, judge_path) -> ReferenceFrames | None:
    """The judge's training frames: as given, else its lerobot-train run's dataset and training episodes (the
    judge folder's train_config.json), else None."""
    if reference.repo_id:
        return reference
    from lerobot_safari.cli.calibrate import split_from_train_config

    try:
        repo_id, root, train_episodes, _ = split_from_train_config(resolve_folder(judge_path))
    except (FileNotFoundError, ValueError):
        return None
    return ReferenceFrames(repo_id, root, train_episodes)


def failure_predictor(judge, judge_pre, reference: ReferenceFrames | None, seed: int) -> FailurePredictor:
    """SAFARI's learned judge before its fit: every score the judge has (ensemble with a dynamics ensemble), the
    judge's states of its training frames (knn) and rnd networks fit on them (`RandomNetworkDistillation.fit_on`)."""
    from lerobot_safari.training import load_frames

    if reference is None or not reference.repo_id:
        raise ValueError(
            "--score=learned reads the judge's training frames (knn, rnd): give --reference.repo_id and "
            "--reference.root (and --reference.episodes, its training episodes), or a judge folder with lerobot-train's "
            "train_config.json"
        )
    dataset = LeRobotDatasetMetadata(reference.repo_id, root=reference.root)
    episodes = list(range(dataset.total_episodes)) if reference.episodes is None else list(reference.episodes)
    frames = load_frames(reference.repo_id, reference.root, episodes, judge.config, judge_pre)
    states = judge.policy_state(frames).detach()
    scores = [s for s in LEARNED_SCORES if s != "ensemble" or judge.judge.has_ensemble]
    return FailurePredictor(scores, states, RandomNetworkDistillation.fit_on(states, seed))


def fit_learned(guard, results, alpha: float) -> tuple[float, None, dict]:
    """(stop level, no query level, what was measured) of score "learned" from calibration episodes run to their
    end with no stop, each with every score of every step (`EpisodeResult.scores`): the fold models
    (`calibration.fold_models` on `score_features`) set in the guard, and the stop level the conformal level of
    the successes' out-of-fold log-odds (as the judge studies' `learned` rule). Raises where the episodes cannot
    fit it (each fold's complement needs both outcomes)."""
    from lerobot_safari.calibration import (
        FAILURE_PREDICTOR_FOLDS,
        conformal_threshold,
        fold_models,
        out_of_fold_logits,
        score_features,
    )

    predictor = guard.failure_predictor
    results = [r for r in results if r.scores]
    features = [score_features([r.scores[name] for name in predictor.scores]) for r in results]
    failed = [not r.success for r in results]
    models = fold_models(features, failed)
    if models is None:
        raise ValueError(
            f"--score=learned is fit on calibration episodes of both outcomes ({FAILURE_PREDICTOR_FOLDS} folds, each "
            f"fit on the others: every fold's complement needs a success and a failure); got {failed.count(False)} "
            f"successes and {failed.count(True)} failures: calibrate on more episodes, or give --score=u"
        )
    logits = out_of_fold_logits(models, features)  # each episode's, by the model not fit on it
    threshold = conformal_threshold([x.max() for x, f in zip(logits, failed, strict=True) if not f], alpha)
    predictor.models = models
    guard.config.failure_model["models"] = models
    over = [x.max() > threshold for x, f in zip(logits, failed, strict=True) if f]
    measured = {
        "validation_success": failed.count(False) / len(results), "false_stop_rate": alpha,
        "validation_failures_over_threshold": sum(over) / len(over), "band": None,
    }  # fmt: skip
    return threshold, None, measured


def calibrated_levels(
    guard, results, alpha: float, fallback: bool = False
) -> tuple[float, float | None, dict]:
    """(stop level, query level, what was measured) by the guard's score from episodes run to their end with no
    stop: `fit_learned` for "learned" (with `fallback`, u's `levels` where the episodes cannot fit it: the guard
    becomes a u guard, the episodes' traces being u while it collects), else `levels`."""
    if guard.config.score == LEARNED and fallback and not learnable(results):
        guard.config.score, guard.config.failure_model, guard.failure_predictor = "u", None, None
    if guard.config.score == LEARNED:
        return fit_learned(guard, results, alpha)
    return levels(guard, results, alpha)


def calibrate_stop(
    guard, pre, post, env_cfg: EnvConfig, episodes: int, alpha: float, fallback: bool = False
) -> tuple[float, float | None, dict]:
    """(stop level, query level, what was measured) of this actor from `episodes` validation rollouts (no stop),
    by `calibrated_levels`: for u, the stop is the conformal level of u over its successes, and the query the
    active loop asks at with this guard (`safari-record --guard.path`) the judge's own rule over every frame of the
    successful rollouts (the robot-gated DAgger study's evidence: docs/guard.md)."""
    from lerobot_safari.evaluation import validation_rollouts

    seeds = validation_seeds(episodes)
    results = validation_rollouts(guard, pre, post, env_cfg, seeds)
    stop, query, measured = calibrated_levels(guard, results, alpha, fallback)
    return stop, query, {"env": env_cfg.type, "validation_seeds": [seeds[0], seeds[-1]], **measured}


def calibrate_on_recorded(
    guard, pre, recorded: RecordedEpisodes, alpha: float, fallback: bool = False
) -> tuple[float, float | None, dict]:
    """`calibrate_stop` on the actor's recorded episodes (no sim): the judge replays them (`replay.replay`), and
    the levels come from the same rules as from validation rollouts (`calibrated_levels`)."""
    from lerobot_safari.replay import recorded_outcomes, replay

    dataset = recorded.load()
    outcomes = recorded_outcomes(dataset, recorded.source())
    if any(o.solved is None for o in outcomes):
        raise ValueError(
            f"--episodes.repo_id={recorded.repo_id}: no outcome for its episodes (no {recorded.intervention_key!r} "
            "column): give --episodes.success_key=<per-frame success column> or --episodes.failed=[...]"
        )
    results = replay(guard, pre, dataset, outcomes)
    stop, query, measured = calibrated_levels(guard, results, alpha, fallback)
    return stop, query, {"episodes": recorded.repo_id, "recorded_episodes": len(outcomes), **measured}


def levels(guard, results, alpha: float) -> tuple[float, float | None, dict]:
    """(stop level, query level, what was measured) from an actor's episodes run to their end with no stop: the
    stop is the conformal level of u over the successes (`evaluation.validation_stop_threshold`), the query the
    judge's own rule over every frame of the successes (`calibration.frames_threshold`); `measured["band"]` the
    per-step conformal band of the successes (`calibration.conformal_band`; None when they are too few)."""
    from lerobot_safari.calibration import conformal_band, frames_threshold
    from lerobot_safari.evaluation import validation_stop_threshold

    threshold, n_solved = validation_stop_threshold(results, alpha)
    failed = [max(r.uncertainty) for r in results if not r.success and r.uncertainty]
    judge = guard.judge.config
    query = frames_threshold(
        [r.uncertainty for r in results if r.success], judge.u_thr, judge.heldout_quantile
    )
    band = conformal_band([r.uncertainty for r in results if r.success and r.uncertainty], alpha)
    measured = {
        "validation_success": n_solved / len(results), "false_stop_rate": alpha,
        "validation_failures_over_threshold": sum(u > threshold for u in failed) / len(failed) if failed else None,
        "band": band.tolist() if np.isfinite(band).all() else None,  # the per-step levels (stop_rule=band)
    }  # fmt: skip
    return threshold, (query if math.isfinite(query) else None), measured


def learnable(results) -> bool:
    """Whether calibration episodes can fit score "learned" (`calibration.fold_models`: both outcomes in every
    fold's complement)."""
    from lerobot_safari.calibration import folds_fittable

    return folds_fittable([not r.success for r in results if r.scores])


def guard_card(guard: SafariGuardPolicy, actor_path: str, judge_path: str) -> str:
    cal = guard.config.calibration
    lines = [
        "---", "library_name: lerobot", "tags: [lerobot, safari, safari_guard, robotics]", "---", "",
        "# A guarded LeRobot policy (SAFARI)", "",
        f"The actor, a LeRobot `{guard.config.actor_type}` policy (`actor/`, from `{actor_path}`), acts as LeRobot runs "
        f"it; a SAFARI policy (`judge/`, from `{judge_path}`) scores every state (the score below) and, when the "
        f"score crosses the stop threshold, the guard sends the safe action (`{guard.config.safe_action}`) until "
        "the episode is reset. Run it with LeRobot's own commands: `lerobot-eval --policy.path=<this folder>` or "
        "`lerobot-rollout --policy.path=<this folder>` (with `pip install lerobot_policy_safari`).", "",
        f"- stop on a predicted failure: {guard.config.stop_on_failure}",
        f"- score: `{guard.config.score}` ({SCORE_CARD[guard.config.score]})",
        f"- stop threshold: {guard.failure_threshold:.4g} ("
        + ("conformal, from validation rollouts of this actor" if guard.config.stop_threshold is not None
           else "the judge's own failure threshold" if guard.config.score in U_LEVEL_SCORES
           else "none: this score has no level until calibrated, the guard never stops") + ")"
        + (f"; the stop follows a per-step band instead ({len(guard.config.stop_band)} steps, "
           f"{min(guard.config.stop_band):.4g} .. {max(guard.config.stop_band):.4g})" if guard.config.stop_band
           else ""),
        "- query threshold (`safari-record --mode=active --guard.path=<this folder>` asks above it): "
        + (f"{guard.config.query_threshold:.4g} (the judge's rule over every frame of the successful validation "
           "rollouts)" if guard.config.query_threshold is not None else "the stop threshold"),
    ]  # fmt: skip
    if guard.config.flat_robot_dims is not None:
        robot = sum(guard.config.flat_robot_dims)
        lines.append(
            f"- reads one flat `observation.state` ({len(guard.config.flat_robot_dims)} dims, the state `lerobot-rollout` "
            f"hands a policy) and gives the actor and the judge its {robot} robot dims as `observation.state`, the "
            "others as `observation.environment_state`"
        )
    if cal:
        lines += [
            f"- calibration: {cal.get('validation_success', 0) * 100:.0f} % of "
            + (
                f"{cal['validation_seeds']} validation starts on `{cal['env']}`"
                if "env" in cal
                else f"{cal['recorded_episodes']} recorded episodes of `{cal['episodes']}`"
            )
            + f" solved; at most {100 * cal['false_stop_rate']:.0f} % of the successes stopped; "
            f"validation failures over the threshold: {cal['validation_failures_over_threshold']}",
        ]
    return "\n".join(lines) + "\n"


def chosen_score(cfg: SafariGuardCliConfig) -> tuple[str, ReferenceFrames | None]:
    """The guard's score and, for "learned", the judge's training frames: --score, else "learned" where it can be
    fit (calibration episodes and the judge's training frames at hand), else "u"."""
    calibrated = bool(cfg.validation_episodes or cfg.episodes.repo_id)
    reference = (
        reference_frames(cfg.reference, cfg.judge.path)
        if cfg.score in (None, LEARNED) and calibrated
        else None
    )
    if cfg.score is not None:
        return cfg.score, reference
    return (LEARNED, reference) if reference is not None else ("u", None)


def guard(cfg: SafariGuardCliConfig) -> Path:
    env_cfg, flat = cfg.env, None
    if cfg.obs_layout == "flat":
        env_cfg, robot_dims, feature = flat_layout(cfg.env)
        flat = robot_dims, feature
    score, reference = chosen_score(cfg)
    policy, pre, post = build_guard(
        cfg.actor.path,
        cfg.judge.path,
        cfg.safe_action,
        cfg.stop_on_failure,
        score,
        flat,
        reference,
        cfg.seed,
        cfg.spread_samples,
    )
    if cfg.validation_episodes or cfg.episodes.repo_id:
        fallback = cfg.score is None  # the default score: u's level where learned cannot be fit
        stop, query, measured = (
            calibrate_stop(policy, pre, post, env_cfg, cfg.validation_episodes, cfg.false_stop_rate, fallback)
            if cfg.validation_episodes
            else calibrate_on_recorded(policy, pre, cfg.episodes, cfg.false_stop_rate, fallback)
        )
        band = measured.pop("band")
        policy.config.calibration = {**measured, "stop_rule": cfg.stop_rule if band else "level"}
        policy.config.stop_threshold, policy.config.query_threshold = stop, query
        policy.config.stop_band = band if cfg.stop_rule == "band" else None
    out = Path(cfg.output_dir)
    policy.save_pretrained(out)
    pre.save_pretrained(out)
    post.save_pretrained(out)
    (out / "README.md").write_text(guard_card(policy, cfg.actor.path, cfg.judge.path))
    summary = {"actor": cfg.actor.path, "judge": cfg.judge.path, "score": policy.config.score,
               "stop_threshold": policy.failure_threshold, "calibration": policy.config.calibration}  # fmt: skip
    print(json.dumps(summary, indent=2, default=str))
    if cfg.push_to_hub:
        from lerobot_safari.hub import HUB_ALLOW_PATTERNS, upload_folder

        url = upload_folder(
            out, cfg.repo_id, "Upload a SAFARI-guarded policy", HUB_ALLOW_PATTERNS, cfg.private
        )
        print(f"uploaded: {url}")
    return out


@parser.wrap()
def guard_cli(cfg: SafariGuardCliConfig) -> None:
    guard(cfg)


def main() -> None:
    run_cli("safari-guard", guard_cli)


if __name__ == "__main__":
    main()
