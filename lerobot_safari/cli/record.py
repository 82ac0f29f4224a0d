"""safari-record: expert demonstrations of a SAFARI sim into a LeRobotDataset v3 (lerobot-record's flags).

    safari-record --env.type=safari_fetch_pick_place --dataset.repo_id=local/pp \
        --dataset.root=outputs/datasets/pp --dataset.num_episodes=50
"""

import logging
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser
from lerobot.datasets import LeRobotDataset
from lerobot.envs.configs import EnvConfig

from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import dataset_features
from lerobot_safari.record.loop import record_expert_episodes


@dataclass
class SafariDatasetRecordConfig:
    # Dataset identifier, e.g. `local/fetch_pick_place` or `{hf_user}/{name}` for the Hub.
    repo_id: str = "local/safari_demos"
    # Local folder of the dataset (must not exist yet). Defaults to $HF_LEROBOT_HOME/{repo_id}.
    root: str | Path | None = None
    # Number of episodes to record (failed expert episodes are discarded and do not count).
    num_episodes: int = 50
    # Task string stored with every frame; defaults to the env's task description.
    single_task: str | None = None
    # Upload to the Hugging Face Hub when done.
    push_to_hub: bool = False
    private: bool = False
    tags: list[str] | None = None
    # Store image features as videos (vision tasks only).
    video: bool = False


@dataclass
class SafariRecordConfig:
    env: EnvConfig = field(default_factory=SafariFetchPickPlaceEnv)
    dataset: SafariDatasetRecordConfig = field(default_factory=SafariDatasetRecordConfig)
    # Seed of the first episode; episode i uses seed + i (seeds reserved for testing are refused).
    seed: int = 0
    # passive: the scripted expert acts for the whole episode.
    mode: str = "passive"

    def __post_init__(self):
        if self.mode != "passive":
            raise ValueError(f"mode must be 'passive', got {self.mode!r}")
        if self.dataset.num_episodes < 1:
            raise ValueError(f"dataset.num_episodes must be >= 1, got {self.dataset.num_episodes}")


def record(cfg: SafariRecordConfig) -> LeRobotDataset:
    env_cfg = cfg.env
    task = cfg.dataset.single_task or make_task_description(env_cfg)
    dataset = LeRobotDataset.create(
        repo_id=cfg.dataset.repo_id,
        fps=env_cfg.fps,
        features=dataset_features(env_cfg),
        root=cfg.dataset.root,
        robot_type=env_cfg.type,
        use_videos=cfg.dataset.video,
    )
    try:
        summary = record_expert_episodes(
            env_cfg,
            dataset,
            make_expert(env_cfg.type),
            cfg.dataset.num_episodes,
            seeds=range(cfg.seed, 2**31),
            task=task,
        )
    finally:
        dataset.finalize()
    print(
        f"Recorded {summary.saved} episodes to {dataset.root} "
        f"(expert success {summary.expert_success_rate:.0%} over {len(summary.episodes)} tries)"
    )
    if cfg.dataset.push_to_hub:
        dataset.push_to_hub(tags=cfg.dataset.tags, private=cfg.dataset.private)
    return dataset


def make_task_description(env_cfg: EnvConfig) -> str:
    from lerobot_safari.envs.factory import make_safari_env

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
    record_cli()


if __name__ == "__main__":
    main()
