import numpy as np
import pytest
import torch
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_safari import SafariConfig
from lerobot_safari.training import episodes_stats, make_policy_for_dataset
from tests.conftest import REPO_ID


def test_normalization_statistics_come_from_the_training_episodes_only(demo_root):
    meta = LeRobotDatasetMetadata(REPO_ID, root=demo_root)
    frames = LeRobotDataset(REPO_ID, root=demo_root).hf_dataset.with_format("numpy")
    episodes = np.asarray(frames["episode_index"])
    train = episodes < 10
    states, actions = np.stack(frames[OBS_STATE]), np.stack(frames[ACTION])

    stats = episodes_stats(meta, list(range(10)), [OBS_STATE, ACTION])
    np.testing.assert_allclose(stats[OBS_STATE]["mean"], states[train].mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(stats[OBS_STATE]["std"], states[train].std(0), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(stats[ACTION]["max"], actions[train].max(0), rtol=0, atol=0)
    # ... which is not what LeRobot's dataset-wide statistics (held-out episodes included) say.
    assert not np.allclose(meta.stats[OBS_STATE]["mean"], stats[OBS_STATE]["mean"], rtol=0, atol=1e-6)

    # The policy's normalizer uses exactly those statistics.
    _, pre, _ = make_policy_for_dataset(
        SafariConfig(device="cpu"), meta, seed=0, train_episodes=list(range(10))
    )
    normalized = pre({OBS_STATE: torch.from_numpy(states[train])})[OBS_STATE].numpy()
    np.testing.assert_allclose(normalized.mean(0), 0.0, atol=1e-4)


def test_statistics_of_unknown_episodes_are_a_clear_error(demo_root):
    meta = LeRobotDatasetMetadata(REPO_ID, root=demo_root)
    with pytest.raises(ValueError, match=r"episodes \[40\] are not in"):
        episodes_stats(meta, [0, 40], [OBS_STATE])
    with pytest.raises(ValueError, match="at least one training episode"):
        episodes_stats(meta, [], [OBS_STATE])
