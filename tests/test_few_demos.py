"""The gate from few demonstrations: its state scale from the task instances the robot looked at."""

import json

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.utils.constants import OBS_STATE

from lerobot_safari import SafariConfig
from lerobot_safari.envs.configs import PICK_PLACE_STATE_NAMES, SafariFetchPickPlaceEnv
from lerobot_safari.normalization import axis_floored_stats, floored_state_stats, instance_floored_stats
from lerobot_safari.record.active import STATE_FILE, ActiveConfig, run_sim_active
from lerobot_safari.record.bundle import checkpoint_dir, load_bundle
from tests.conftest import REPO_ID, record_demos

GOAL = [PICK_PLACE_STATE_NAMES.index(f"goal.{a}") for a in "xyz"]


def stats_with(std):
    return {OBS_STATE: {"mean": np.zeros(len(std), np.float32), "std": np.asarray(std, np.float32)}}


def test_instance_spread_floors_barely_varied_dims_or_every_dim():
    config = SafariConfig(device="cpu", state_std_floor=0.05)
    config.input_features = {OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(4,))}
    stats = stats_with([0.01, 0.02, 0.03, 0.0])  # the last dim constant in training (a goal, one demo)
    spread = {OBS_STATE: [0.0, 0.1, 0.0, 0.2]}
    barely = instance_floored_stats(config, stats, spread, "barely_varied")[OBS_STATE]["std"]
    np.testing.assert_allclose(barely, [0.01, 0.02, 0.03, 0.2], rtol=1e-6)  # only the constant dim
    every = instance_floored_stats(config, stats, spread, "all")[OBS_STATE]["std"]
    np.testing.assert_allclose(every, [0.01, 0.1, 0.03, 0.2], rtol=1e-6)
    # A barely varied dim whose instances do not vary either keeps the feature-median floor.
    low = instance_floored_stats(config, stats, {OBS_STATE: [0, 0, 0, 0.001]}, "barely_varied")[OBS_STATE]
    np.testing.assert_allclose(low["std"], [0.01, 0.02, 0.03, 0.02], rtol=1e-6)
    assert instance_floored_stats(config, stats, None)[OBS_STATE]["std"] is stats[OBS_STATE]["std"]
    with pytest.raises(ValueError, match=r"instance_std\['observation.state'\] has 3 dims, the dataset's 4"):
        instance_floored_stats(config, stats, {OBS_STATE: [0.1, 0.1, 0.1]})


def test_a_barely_varied_axis_takes_the_scale_of_its_sibling_axes():
    """Goal z constant and cube z barely varied in the training demos (goals on the table): each takes the
    median std of the same vector's x and y, not the feature median that the small velocities pull down."""
    names = [
        "goal.x",
        "goal.y",
        "goal.z",
        "cube.x",
        "cube.y",
        "cube.z",
        "vel.x",
        "vel.y",
        "vel.z",
        "finger.pos",
    ]
    std = [0.1, 0.12, 0.0, 0.06, 0.08, 0.0002, 0.004, 0.005, 0.006, 0.0]
    config = SafariConfig(device="cpu", state_std_floor=0.05, state_std_floor_axes=True)
    config.input_features = {OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(len(std),))}
    axes = axis_floored_stats(config, stats_with(std), {OBS_STATE: names})
    expected = [0.1, 0.12, 0.11, 0.06, 0.08, 0.07, 0.004, 0.005, 0.006, 0.0]
    np.testing.assert_allclose(axes[OBS_STATE]["std"], expected, rtol=1e-5)
    # What no sibling explains is left to the feature-median floor; both together are idempotent.
    both = floored_state_stats(config, axes)[OBS_STATE]["std"]
    np.testing.assert_allclose(both, [*expected[:-1], 0.07], rtol=1e-5)  # the median of the mended stds
    again = floored_state_stats(
        config, axis_floored_stats(config, {OBS_STATE: {"mean": 0, "std": both}}, {OBS_STATE: names})
    )[OBS_STATE]["std"]
    np.testing.assert_allclose(again, both, rtol=1e-6)
    # LeRobot's make_policy hands the dataset's features to the config; the policy's floor then reads them.
    config.set_dataset_feature_metadata({OBS_STATE: {"dtype": "float32", "shape": [10], "names": names}})
    np.testing.assert_allclose(
        floored_state_stats(config, stats_with(std))[OBS_STATE]["std"], both, rtol=1e-5
    )
    config.state_std_floor_axes = False  # off: the stds come back as they were
    np.testing.assert_allclose(
        axis_floored_stats(config, stats_with(std), {OBS_STATE: names})[OBS_STATE]["std"], std, rtol=1e-6
    )


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"scale_dims": "some"}, "active.scale_dims must be one of"),
        ({"scale_instances": 1}, "active.scale_instances must be 0 .off. or >= 2"),
        ({"scale_instances": -3}, "active.scale_instances must be >= 0"),
    ],
)
def test_bad_instance_scale_settings_name_the_field(fields, message):
    with pytest.raises(ValueError, match=message):
        ActiveConfig(**fields)


def test_a_two_demo_active_phase_asks_mid_episode_and_completes(tmp_path):
    """One demo to train on and one held out: the gate looks at 10 task instances first, scales the goal by
    their spread, then asks where its policy drifts (not at step 0 of every episode, not never) and gets every
    demo it needs."""
    root = tmp_path / "demos"
    record_demos(root, 2, seed=40)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    active = ActiveConfig(train_steps=1000, n_heldout=1, retrain_every=0, max_tries=40, scale_instances=10)
    config = SafariConfig(device="cpu")
    summary = run_sim_active(config, active, env_cfg, REPO_ID, root, tmp_path / "active", 3, 500)
    state = json.loads((tmp_path / "active" / STATE_FILE).read_text())
    assert state["instance_seeds"] == list(range(500, 510))
    spread = np.asarray(state["instance_std"][OBS_STATE])
    assert (spread[GOAL] > 0.05).all()  # goals differ between instances by centimetres to decimetres
    # The gate's policy scales the goal (constant in its one training demo) by that spread.
    bundle = load_bundle(checkpoint_dir(tmp_path / "active", 2))
    step = next(s for s in bundle.preprocessor.steps if hasattr(s, "stats") and OBS_STATE in (s.stats or {}))
    goal_std = torch.as_tensor(step.stats[OBS_STATE]["std"]).numpy()[GOAL]
    np.testing.assert_allclose(goal_std, spread[GOAL], rtol=1e-5)
    assert summary.demos_added == 3
    steps = [e.query_step for e in summary.episodes if e.query_step is not None]
    assert any(step > 0 for step in steps), steps
    assert np.isfinite(bundle.policy.query_threshold) and bundle.policy.query_threshold < 1e3
