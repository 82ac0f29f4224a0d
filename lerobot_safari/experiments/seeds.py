"""One experiment seed's policy: its own expert demos recorded into a fresh dataset, SAFARI trained on all but
the last `n_heldout` of them and calibrated on those (shared by the experiment runners)."""

import copy
import shutil
from pathlib import Path

from lerobot.envs.configs import EnvConfig

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.record.durable import DurableRecorder
from lerobot_safari.record.loop import record_expert_episodes
from lerobot_safari.training import TrainedSafari, train_and_calibrate


def seed_policy(
    env_cfg: EnvConfig,
    config: SafariConfig,
    root: Path,
    repo_id: str,
    n_demos: int,
    n_heldout: int,
    demo_seeds: range,
    train_steps: int,
    seed: int,
) -> TrainedSafari:
    """Record n_demos + n_heldout expert demos of `env_cfg` (seeds from `demo_seeds`) into a new dataset at
    `root`, then train SAFARI on the first n_demos and calibrate it on the rest."""
    if root.exists():
        shutil.rmtree(root)
    total = n_demos + n_heldout
    recorder = DurableRecorder.create(repo_id, root, env_cfg)
    try:
        record_expert_episodes(env_cfg, recorder, make_expert(env_cfg.type), total, demo_seeds, "t")
    finally:
        recorder.close()
    return train_and_calibrate(
        copy.deepcopy(config), repo_id, root, list(range(n_demos)), list(range(n_demos, total)), train_steps,
        seed=seed, progress=False,
    )  # fmt: skip
