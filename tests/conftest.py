import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
if os.environ.get("PYTEST_XDIST_WORKER"):
    # one xdist worker per core: one thread each, here and in the CLIs the tests start
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")

import pytest  # noqa: E402
import torch  # noqa: E402

from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv  # noqa: E402
from lerobot_safari.envs.experts import make_expert  # noqa: E402
from lerobot_safari.record.loop import DurableRecorder, record_expert_episodes  # noqa: E402

REPO_ID = "local/safari_test_demos"


def record_demos(root, num_episodes: int, seed: int = 0):
    env_cfg = SafariFetchPickPlaceEnv()
    recorder = DurableRecorder.create(REPO_ID, root, env_cfg)
    try:
        record_expert_episodes(
            env_cfg,
            recorder,
            make_expert(env_cfg.type),
            num_episodes,
            range(seed, 900),
            task="pick and place",
        )
    finally:
        recorder.close()
    return recorder.dataset


@pytest.fixture(scope="session")
def demo_root(tmp_path_factory):
    """12 expert episodes of Fetch pick-and-place on disk (LeRobotDataset v3)."""
    root = tmp_path_factory.mktemp("data") / "demos"
    record_demos(root, 12)
    return root


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


@pytest.fixture(scope="session")
def trained(demo_root):
    """A SAFARI policy trained on episodes 0-9 of the demo dataset and calibrated on episodes 10-11."""
    from lerobot.datasets import LeRobotDatasetMetadata

    from lerobot_safari import SafariConfig
    from lerobot_safari.training import (
        calibrate_policy,
        load_frames,
        load_transitions,
        make_policy_for_dataset,
        train_policy,
    )

    cfg = SafariConfig(device="cpu")
    meta = LeRobotDatasetMetadata(REPO_ID, root=demo_root)
    train_eps, heldout_eps = list(range(10)), [10, 11]
    policy, pre, post = make_policy_for_dataset(cfg, meta, seed=0, train_episodes=train_eps)
    data = load_transitions(REPO_ID, demo_root, train_eps, cfg, pre)
    history = train_policy(policy, data, steps=1500, seed=0, progress=False)
    train_frames = load_frames(REPO_ID, demo_root, train_eps, cfg, pre)
    calibrate_policy(policy, train_frames, load_frames(REPO_ID, demo_root, heldout_eps, cfg, pre))
    train_states = train_frames["observation.state"]
    return {"policy": policy, "pre": pre, "post": post, "history": history, "train_states": train_states}
