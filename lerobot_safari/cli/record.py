"""safari-record: expert demonstrations of a SAFARI sim into a LeRobotDataset v3 (lerobot-record's flags).

    safari-record --env.type=safari_fetch_pick_place --dataset.repo_id=local/pp \\
        --dataset.root=outputs/datasets/pp --dataset.num_episodes=50
    safari-record ... --mode=dart --dart_noise_std=0.1      # DART: noisy execution, clean labels
    safari-record ... --resume=true --dataset.num_episodes=20   # append 20 more episodes

Every finished episode is durable on disk as soon as it is saved; an interruption loses only the episode
in progress, and `--resume=true` continues with the next unused seed.
"""

import logging
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig

from lerobot_safari.envs.configs import TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import make_safari_env
from lerobot_safari.record.loop import RECORD_MODES, DurableRecorder, record_expert_episodes


@dataclass
class SafariDatasetRecordConfig:
    # Dataset identifier, e.g. `local/fetch_pick_place` or `{hf_user}/{name}` for the Hub.
    repo_id: str = "local/safari_demos"
    # Local folder of the dataset (must not exist yet unless --resume). Default: $HF_LEROBOT_HOME/{repo_id}.
    root: str | Path | None = None
    # Number of episodes to record in this run (failed expert episodes are discarded and do not count).
    num_episodes: int = 50
    # Task string stored with every frame; defaults to the env's task description.
    single_task: str | None = None
    # Upload to the Hugging Face Hub when done.
    push_to_hub: bool = False
    private: bool = False
    tags: list[str] | None = None
    # Store camera frames as MP4 videos instead of PNG images in parquet. Off by default: 32x32 frames are
    # tiny, PNG is lossless and decodes without FFmpeg, and training reads random frames fast.
    video: bool = False


@dataclass
class SafariRecordConfig:
    env: EnvConfig = field(default_factory=SafariFetchPickPlaceEnv)
    dataset: SafariDatasetRecordConfig = field(default_factory=SafariDatasetRecordConfig)
    # Seed of the first episode; later episodes use the next seeds (seeds reserved for testing are refused).
    seed: int = 0
    # passive: the expert's actions are executed; dart: expert action + N(0, dart_noise_std^2) is executed
    # and the clean expert action is stored (Laskey et al. 2017).
    mode: str = "passive"
    # DART noise (action units, all 4 dims, clipped to [-1, 1]). 0.1 keeps the Fetch experts' success at
    # 100% (pick-and-place) and ~90% (stack) while visibly widening the visited states.
    dart_noise_std: float = 0.1
    # Append to an existing dataset at --dataset.root, continuing after its largest recorded seed.
    resume: bool = False

    def __post_init__(self):
        if self.mode not in RECORD_MODES:
            raise ValueError(f"mode must be one of {RECORD_MODES}, got {self.mode!r}")
        if self.dart_noise_std < 0:
            raise ValueError(f"dart_noise_std must be >= 0, got {self.dart_noise_std}")
        if self.dataset.num_episodes < 1:
            raise ValueError(f"dataset.num_episodes must be >= 1, got {self.dataset.num_episodes}")


def record(cfg: SafariRecordConfig) -> Path:
    env_cfg = cfg.env
    task = cfg.dataset.single_task or make_task_description(env_cfg)
    if cfg.resume:
        if cfg.dataset.root is None or not Path(cfg.dataset.root).exists():
            raise FileNotFoundError(f"--resume=true needs an existing --dataset.root, got {cfg.dataset.root}")
        recorder = DurableRecorder.resume(cfg.dataset.repo_id, cfg.dataset.root, env_cfg)
        used = recorder.recorded_seeds()
        start = max(cfg.seed, max(used) + 1) if used else cfg.seed
    else:
        recorder = DurableRecorder.create(cfg.dataset.repo_id, cfg.dataset.root, env_cfg, cfg.dataset.video)
        start = cfg.seed
    seeds = range(start, TEST_SEED_START) if start < TEST_SEED_START else range(start, 2**31 - 1)
    try:
        summary = record_expert_episodes(
            env_cfg,
            recorder,
            make_expert(env_cfg.type),
            cfg.dataset.num_episodes,
            seeds=seeds,
            task=task,
            mode=cfg.mode,
            dart_noise_std=cfg.dart_noise_std,
        )
    finally:
        recorder.close()
    print(
        f"Recorded {summary.saved} {cfg.mode} episodes to {recorder.root} ({recorder.num_episodes} in total; "
        f"expert success {summary.expert_success_rate:.0%} over {len(summary.episodes)} tries)"
    )
    if cfg.dataset.push_to_hub:
        recorder.dataset.push_to_hub(tags=cfg.dataset.tags, private=cfg.dataset.private)
    return recorder.root


def make_task_description(env_cfg: EnvConfig) -> str:
    env = make_safari_env(env_cfg)
    try:
        return env.unwrapped.task_description
    finally:
        env.close()


@parser.wrap()
def record_cli(cfg: SafariRecordConfig) -> None:
    record(cfg)


def main() -> None:
    logging.basicConfig(level=logging.INFO)
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    record_cli()


if __name__ == "__main__":
    main()
