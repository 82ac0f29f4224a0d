import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lerobot_safari.envs import ENV_CONFIGS
from lerobot_safari.envs.configs import TEST_SEEDS, SafariFetchPickPlaceEnv, SafariSawyerPushVisionEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import env_cli_args, make_env

ENVS = [cls() for cls in ENV_CONFIGS]
IDS = [cfg.type for cfg in ENVS]
# Required expert success over 100 seeds (issues #2 and #3).
MIN_EXPERT_SUCCESS = {
    "safari_fetch_pick_place": 0.95,
    "safari_fetch_stack": 0.90,
    "safari_sawyer_nut_peg": 0.95,
    "safari_sawyer_push_vision": 0.95,
}


@pytest.mark.parametrize("env_cfg", ENVS, ids=IDS)
def test_check_env(env_cfg):
    env = gym.make(env_cfg.gym_id, **env_cfg.gym_kwargs)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def rollout(env, seed: int, steps: int = 15):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = [np.concatenate([v.ravel().astype(np.float64) for v in obs.values()])]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        trace.append(np.concatenate([v.ravel().astype(np.float64) for v in obs.values()]))
        if terminated or truncated:
            break
    return np.stack(trace)


@pytest.mark.parametrize("env_cfg", ENVS, ids=IDS)
def test_same_seed_same_episode_and_seeds_randomize(env_cfg):
    env = make_env(env_cfg)
    a, b, c = rollout(env, 3), rollout(env, 3), rollout(env, 4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(env.unwrapped.expert_state(), 0)
    env.reset(seed=3)
    s3 = env.unwrapped.expert_state()
    env.reset(seed=4)
    assert not np.allclose(s3, env.unwrapped.expert_state())  # object and goal are randomized per seed
    assert not np.array_equal(a, c)
    env.close()


@pytest.mark.parametrize("env_cls", ENV_CONFIGS, ids=IDS)
def test_perturbed_start_moves_the_gripper_reproducibly(env_cls):
    nominal, perturbed = make_env(env_cls()), make_env(env_cls(perturb_steps=10))
    nominal.reset(seed=5)
    s0 = nominal.unwrapped.expert_state()
    perturbed.reset(seed=5)
    s1 = perturbed.unwrapped.expert_state()
    perturbed.reset(seed=5)
    np.testing.assert_array_equal(s1, perturbed.unwrapped.expert_state())
    assert np.linalg.norm(s1[:3] - s0[:3]) > 0.01  # the hand was moved by the random actions
    nominal.close()
    perturbed.close()


@pytest.mark.parametrize("env_cls", ENV_CONFIGS, ids=IDS)
def test_fixed_episode_length_and_success_info(env_cls):
    env = make_env(env_cls(episode_length=7))
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        assert isinstance(info["is_success"], bool) and not terminated
        steps += 1
    assert steps == 7
    env.close()


@pytest.mark.parametrize("env_cfg", ENVS, ids=IDS)
def test_bad_action_is_a_clear_error(env_cfg):
    env = make_env(env_cfg)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0, 0, 0], np.float32))
    env.close()


@pytest.mark.parametrize("env_cfg", ENVS, ids=IDS)
def test_expert_success_over_100_seeds(env_cfg):
    env, expert = make_env(env_cfg), make_expert(env_cfg.type)
    successes = []
    for seed in range(100):
        _, info = env.reset(seed=seed)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(expert(env.unwrapped.expert_state()))
            done = terminated or truncated
        successes.append(info["is_success"])
    env.close()
    assert np.mean(successes) >= MIN_EXPERT_SUCCESS[env_cfg.type]


def test_push_camera_sees_puck_and_goal_correctly_oriented():
    """The goal marker's pixel matches the pinhole projection of the goal position through the camera."""
    import mujoco

    from lerobot_safari.envs.metaworld import PUSH_CAMERA

    env = make_env(SafariSawyerPushVisionEnv())
    inner = env.unwrapped._env
    model, data = inner.model, inner.data
    camera = model.camera(PUSH_CAMERA).id
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        image = obs["pixels"].astype(int)
        assert obs["pixels"].shape == (32, 32, 3) and obs["pixels"].dtype == np.uint8
        green = (image[..., 1] > 150) & (image[..., 0] < 100) & (image[..., 2] < 100)
        blue = (image[..., 2] > 120) & (image[..., 0] < 100) & (image[..., 1] < image[..., 2] - 40)  # puck
        assert green.sum() >= 1 and blue.sum() >= 1  # goal marker and puck are visible
        mujoco.mj_forward(model, data)
        rel = data.cam_xmat[camera].reshape(3, 3).T @ (
            env.unwrapped.expert_state()[-3:] - data.cam_xpos[camera]
        )
        focal = 16 / np.tan(np.deg2rad(model.cam_fovy[camera]) / 2)
        col, row = 16 + focal * rel[0] / -rel[2], 16 - focal * rel[1] / -rel[2]
        rows, cols = np.nonzero(green)
        assert abs(cols.mean() - col) < 1.5 and abs(rows.mean() - row) < 1.5
        # A mirrored image would put the marker nearer the mirrored projection.
        if abs(col - 16) > 3:
            assert abs(cols.mean() - col) < abs(cols.mean() - (32 - col))
        if abs(row - 16) > 3:
            assert abs(rows.mean() - row) < abs(rows.mean() - (32 - row))
    env.close()


def test_test_seeds_are_reserved_and_start_at_lerobot_eval_default():
    from lerobot.configs.eval import EvalPipelineConfig

    assert EvalPipelineConfig.__dataclass_fields__["seed"].default in TEST_SEEDS
    assert 0 not in TEST_SEEDS
    assert SafariFetchPickPlaceEnv().episode_length == 50


@pytest.mark.parametrize("env_cls", ENV_CONFIGS, ids=IDS)
def test_episode_length_above_the_class_default_is_honoured(env_cls):
    # gym.make's own `max_episode_steps` only adds a TimeLimit wrapper; the length must reach the env itself,
    # in our factory and in LeRobot's `create_envs` (what lerobot-eval builds and reads `_max_episode_steps` of).
    cfg = env_cls(episode_length=env_cls().episode_length + 20)
    env = make_env(cfg)
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(4, np.float32))
        done = terminated or truncated
        steps += 1
    assert steps == cfg.episode_length
    env.close()
    vec = next(iter(cfg.create_envs(n_envs=1)[cfg.type].values()))
    assert vec.call("_max_episode_steps")[0] == cfg.episode_length
    vec.close()


def named(env_cfg, states: np.ndarray, name: str) -> np.ndarray:
    """The columns of (T, D) states that the env config names `name.*` (x, y, z order)."""
    names = env_cfg.feature_names["agent_pos"]
    return states[:, [i for i, n in enumerate(names) if n.rsplit(".", 1)[0] == name]]


@pytest.mark.parametrize("env_cfg", ENVS, ids=IDS)
def test_every_state_and_action_dimension_has_a_name_that_fits_its_values(env_cfg):
    names = env_cfg.feature_names
    assert len(names["action"]) == 4 and len(set(names["agent_pos"])) == len(names["agent_pos"])
    assert len(names["agent_pos"]) == env_cfg.features["agent_pos"].shape[0]
    env = make_env(env_cfg)
    obs, _ = env.reset(seed=3)
    rng, states = np.random.default_rng(3), [obs["agent_pos"]]
    for _ in range(6):
        obs, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        states.append(obs["agent_pos"])
    env.close()
    s = np.stack(states).astype(np.float64)
    if env_cfg.type == "safari_fetch_pick_place":
        rel = named(env_cfg, s, "object0_pos") - named(env_cfg, s, "gripper_pos")
        np.testing.assert_allclose(named(env_cfg, s, "object0_rel_pos"), rel, atol=1e-5)
        assert np.ptp(named(env_cfg, s, "goal"), axis=0).max() == 0  # the goal is fixed within an episode
    elif env_cfg.type == "safari_fetch_stack":
        for i in (0, 1):
            rel = named(env_cfg, s, f"object{i}_pos") - named(env_cfg, s, "gripper_pos")
            np.testing.assert_allclose(named(env_cfg, s, f"object{i}_rel_pos"), rel, atol=1e-5)
        top = named(env_cfg, s, "goal_top") - named(env_cfg, s, "goal_bottom")
        np.testing.assert_allclose(top[:, :2], 0, atol=1e-6)  # the top target sits right above the bottom one
    elif env_cfg.type == "safari_sawyer_nut_peg":
        np.testing.assert_allclose(
            named(env_cfg, s, "prev_hand_pos")[1:], named(env_cfg, s, "hand_pos")[:-1], atol=1e-5
        )
        assert np.all(named(env_cfg, s, "padding") == 0)
    else:
        velocity = np.diff(named(env_cfg, s, "hand_pos"), axis=0) * env_cfg.fps
        np.testing.assert_allclose(named(env_cfg, s, "hand_vel")[1:], velocity, rtol=0.05, atol=1e-3)


@pytest.mark.parametrize("env_cls", [type(c) for c in ENVS], ids=IDS)
def test_split_layout_carries_the_flat_state_as_proprioception_and_world(env_cls):
    from lerobot_safari.envs.base import proprio_mask

    flat_cfg, split_cfg = env_cls(perturb_steps=3), env_cls(perturb_steps=3, obs_layout="split")
    mask = proprio_mask(flat_cfg.feature_names["agent_pos"])
    flat, split = make_env(flat_cfg), make_env(split_cfg)
    a, _ = flat.reset(seed=7)
    b, _ = split.reset(seed=7)
    action = np.array([0.3, -0.2, 0.1, 1.0], np.float32)
    for _ in range(2):
        if mask.all():  # the camera task: nothing but proprioception besides the camera, both layouts alike
            assert set(b) == set(a) and "environment_state" not in split_cfg.features
        else:
            np.testing.assert_array_equal(b["agent_pos"], a["agent_pos"][mask])
            np.testing.assert_array_equal(b["environment_state"], a["agent_pos"][~mask])
            names = split_cfg.feature_names
            assert names["agent_pos"] + names["environment_state"] == [
                n for n in flat_cfg.feature_names["agent_pos"] if n in names["agent_pos"]
            ] + [n for n in flat_cfg.feature_names["agent_pos"] if n in names["environment_state"]]
            assert split.observation_space.contains(b)
        a, *_ = flat.step(action)
        b, *_ = split.step(action)
    flat.close()
    split.close()


def test_an_unknown_obs_layout_names_the_field():
    with pytest.raises(ValueError, match="env.obs_layout must be one of"):
        SafariFetchPickPlaceEnv(obs_layout="stacked")


def test_env_cli_args_rebuild_the_config_and_name_a_user_plugin_package():
    split = SafariFetchPickPlaceEnv(obs_layout="split", perturb_steps=10)
    assert env_cli_args(SafariFetchPickPlaceEnv()) == ["--env.type=safari_fetch_pick_place"]
    assert sorted(env_cli_args(split)[1:]) == ["--env.obs_layout=split", "--env.perturb_steps=10"]
    plugin_dir = str(Path(__file__).parent / "user_task")
    sys.path.insert(0, plugin_dir)
    try:
        from safari_reach_plugin import ReachGoalEnvConfig
    finally:
        sys.path.remove(plugin_dir)
    assert env_cli_args(ReachGoalEnvConfig(episode_length=30)) == [
        "--env.type=user_reach_goal",
        "--env.discover_packages_path=safari_reach_plugin",
        "--env.episode_length=30",
    ]
    renamed = SafariFetchPickPlaceEnv()
    renamed.features_map = {**renamed.features_map, "agent_pos": "observation.joints"}
    with pytest.raises(ValueError, match="field 'features_map'"):
        env_cli_args(renamed)


@pytest.mark.parametrize("env_cfg", ENVS, ids=IDS)
def test_rendering_a_frame_leaves_the_episode_as_it_was(env_cfg):
    """lerobot-eval films episodes (env.render() after every step): a filmed episode must be the same episode."""
    plain, filmed = make_env(env_cfg, render=True), make_env(env_cfg, render=True)
    expert = make_expert(env_cfg.type)
    expert.reset()
    a, _ = plain.reset(seed=7)
    b, _ = filmed.reset(seed=7)
    filmed.render()
    for _ in range(30):
        action = expert.act(a, plain.unwrapped)
        a, *_ = plain.step(action)
        b, *_ = filmed.step(action)
        assert filmed.render() is not None
        for key in a:
            np.testing.assert_array_equal(
                a[key], b[key], err_msg=f"{env_cfg.type}: {key} after a rendered step"
            )
    plain.close()
    filmed.close()
