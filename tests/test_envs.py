import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lerobot_safari.envs.configs import TEST_SEEDS, SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import make_safari_env

ENV_CONFIGS = [SafariFetchPickPlaceEnv()]


@pytest.mark.parametrize("env_cfg", ENV_CONFIGS, ids=lambda c: c.type)
def test_check_env(env_cfg):
    env = gym.make(env_cfg.gym_id, **env_cfg.gym_kwargs)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def rollout(env, seed: int, steps: int = 20):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = [obs["agent_pos"]]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        trace.append(obs["agent_pos"])
        if terminated or truncated:
            break
    return np.stack(trace)


@pytest.mark.parametrize("env_cfg", ENV_CONFIGS, ids=lambda c: c.type)
def test_same_seed_same_episode_and_seeds_randomize(env_cfg):
    env = make_safari_env(env_cfg)
    a, b, c = rollout(env, 3), rollout(env, 3), rollout(env, 4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[0], c[0])  # object and goal are randomized per seed
    env.close()


def test_perturbed_start_moves_the_gripper_reproducibly():
    nominal = make_safari_env(SafariFetchPickPlaceEnv())
    perturbed = make_safari_env(SafariFetchPickPlaceEnv(perturb_steps=10))
    s0 = nominal.reset(seed=5)[0]["agent_pos"]
    s1 = perturbed.reset(seed=5)[0]["agent_pos"]
    s2 = perturbed.reset(seed=5)[0]["agent_pos"]
    np.testing.assert_array_equal(s1, s2)
    assert np.linalg.norm(s1[:3] - s0[:3]) > 0.02  # the gripper was moved by the random actions
    np.testing.assert_allclose(s1[-3:], s0[-3:])  # same goal


def test_episode_length_and_success_info():
    env = make_safari_env(SafariFetchPickPlaceEnv(episode_length=7))
    env.reset(seed=0)
    steps = 0
    truncated = False
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        assert "is_success" in info and not terminated
        steps += 1
    assert steps == 7


def test_bad_action_is_a_clear_error():
    env = make_safari_env(SafariFetchPickPlaceEnv())
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0, 0, 0], np.float32))


@pytest.mark.parametrize(
    ("env_cfg", "min_success"), [(SafariFetchPickPlaceEnv(), 0.95)], ids=["fetch_pick_place"]
)
def test_expert_success_over_100_seeds(env_cfg, min_success):
    env, expert = make_safari_env(env_cfg), make_expert(env_cfg.type)
    successes = []
    for seed in range(100):
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(expert(obs["agent_pos"]))
            done = terminated or truncated
        successes.append(info["is_success"])
    assert np.mean(successes) >= min_success


def test_test_seeds_are_reserved_and_start_at_lerobot_eval_default():
    from lerobot.configs.eval import EvalPipelineConfig

    assert EvalPipelineConfig.__dataclass_fields__["seed"].default in TEST_SEEDS
    assert 0 not in TEST_SEEDS
