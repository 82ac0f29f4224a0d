import numpy as np
import pytest

from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.envs.factory import make_env
from lerobot_safari.envs.faults import FaultInjection
from lerobot_safari.envs.fetch import FINGERS, OBJECT_POS


def run(env, actions, seed=3):
    obs, _ = env.reset(seed=seed)
    states = [obs["agent_pos"]]
    for a in actions:
        obs, *_ = env.step(a)
        states.append(obs["agent_pos"])
    env.close()
    return np.stack(states)


def test_displace_moves_the_cube_once_at_the_fault_step():
    still = [np.zeros(4, np.float32)] * 6
    clean = run(make_env(SafariFetchPickPlaceEnv()), still)
    faulted = run(FaultInjection(make_env(SafariFetchPickPlaceEnv()), "displace", 3, 0.1), still)
    np.testing.assert_allclose(faulted[:4], clean[:4], atol=1e-6)  # identical before the fault
    moved = np.linalg.norm(faulted[4, OBJECT_POS][:2] - clean[4, OBJECT_POS][:2])
    assert abs(moved - 0.1) < 0.01
    assert np.linalg.norm(faulted[6, OBJECT_POS] - faulted[4, OBJECT_POS]) < 0.01  # once, then it rests


def test_stuck_gripper_ignores_close_and_noise_perturbs_actions():
    close = [np.array([0, 0, 0, -1], np.float32)] * 8
    clean = run(make_env(SafariFetchPickPlaceEnv()), close)
    stuck = run(FaultInjection(make_env(SafariFetchPickPlaceEnv()), "gripper_stuck", 2), close)
    assert clean[-1, FINGERS].sum() < stuck[-1, FINGERS].sum() - 0.02
    noisy = run(FaultInjection(make_env(SafariFetchPickPlaceEnv()), "action_noise", 0, 0.5), close)
    assert np.linalg.norm(noisy[-1, :3] - clean[-1, :3]) > 0.02
    again = run(FaultInjection(make_env(SafariFetchPickPlaceEnv()), "action_noise", 0, 0.5), close)
    np.testing.assert_array_equal(noisy, again)  # seeded


def test_unknown_fault_is_a_clear_error():
    with pytest.raises(ValueError, match="fault must be one of"):
        FaultInjection(make_env(SafariFetchPickPlaceEnv()), "meteor", 1)


def test_fault_study_smoke(tmp_path):
    from lerobot_safari.experiments.fault_study import FaultStudyConfig, run_fault_study

    cfg = FaultStudyConfig(
        n_seeds=1, n_demos=3, n_heldout=1, n_test=3, n_validation=4, train_steps=50,
        output_dir=tmp_path / "out", work_dir=tmp_path / "work",
    )  # fmt: skip
    seeds = run_fault_study(cfg)
    assert len(seeds[0]["episodes"]) == 4 * 3 and (tmp_path / "out" / "results.md").exists()
    stops = seeds[0]["stops"]["failure_threshold"]
    assert 0 <= stops["false_stops"] <= 1 or np.isnan(stops["false_stops"])
