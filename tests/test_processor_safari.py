import numpy as np
import torch
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.utils.constants import OBS_STATE

from lerobot_safari import SafariConfig
from lerobot_safari.processor_safari import floored_state_stats
from lerobot_safari.training import episodes_stats, make_policy_for_dataset
from tests.conftest import REPO_ID


def test_a_dim_that_never_varied_in_training_is_scaled_like_a_typical_dim(demo_root):
    """One training demo: the goal is constant in it (std 0). Without the floor another episode's goal reads
    as ~1e7 training stds; with it, as a typical dim's few. The policy and its preprocessor normalize alike."""
    meta = LeRobotDatasetMetadata(REPO_ID, root=demo_root)
    frames = LeRobotDataset(REPO_ID, root=demo_root).hf_dataset.with_format("numpy")
    episodes = np.asarray(frames["episode_index"])
    other = torch.from_numpy(np.stack(frames[OBS_STATE])[episodes == 1])
    std = episodes_stats(meta, [0], [OBS_STATE])[OBS_STATE]["std"]
    constant = np.flatnonzero(std == 0)
    assert constant.size > 0, "the goal of a single demo should have std 0"

    reach = {}
    for floor in (0.0, 0.05):
        cfg = SafariConfig(device="cpu", state_std_floor=floor)
        policy, pre, _ = make_policy_for_dataset(cfg, meta, seed=0, train_episodes=[0])
        normalized = pre({OBS_STATE: other})[OBS_STATE]
        reach[floor] = normalized[:, constant].abs().max().item()
        # The policy's own raw <-> normalized map (safe actions) is the preprocessor's.
        torch.testing.assert_close(
            other, normalized * policy.state_scale + policy.state_shift, atol=1e-4, rtol=1e-4
        )
    assert reach[0.0] > 1e5
    assert reach[0.05] < 30

    # Dims that barely varied (std < 5 % of the median std of the varying dims) get that median; others keep
    # theirs (the feature-median floor alone; named axes first take their siblings' scale: test_few_demos.py).
    cfg.state_std_floor_axes = False
    stats = episodes_stats(meta, [0], [OBS_STATE])
    floored = floored_state_stats(cfg, stats)[OBS_STATE]["std"]
    typical = np.median(std[std > 0])
    small = std < 0.05 * typical
    assert set(constant) <= set(np.flatnonzero(small))
    np.testing.assert_allclose(floored[small], typical, rtol=1e-6)
    np.testing.assert_array_equal(floored[~small], std[~small])
    # Idempotent: a saved policy's (already floored) statistics come back unchanged.
    again = floored_state_stats(cfg, {OBS_STATE: {**stats[OBS_STATE], "std": floored}})[OBS_STATE]["std"]
    np.testing.assert_array_equal(again, floored)
