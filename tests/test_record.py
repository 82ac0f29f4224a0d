import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_safari.envs.configs import TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import make_safari_env
from lerobot_safari.record.loop import DurableRecorder, record_expert_episodes
from tests.conftest import REPO_ID


def test_recorded_dataset_loads_back_with_expert_actions(demo_root):
    dataset = LeRobotDataset(REPO_ID, root=demo_root)
    assert dataset.meta.total_episodes == 12
    assert dataset.meta.info.codebase_version == "v3.0"
    assert set(dataset.meta.features) >= {OBS_STATE, ACTION}
    assert dataset.meta.tasks.index.tolist() == ["pick and place"]
    # Replaying episode 0's stored actions from its seed reproduces its stored states.
    frames = dataset.hf_dataset.with_format("numpy")
    ep = np.asarray(frames["episode_index"]) == 0
    states, actions = np.stack(frames[OBS_STATE])[ep], np.stack(frames[ACTION])[ep]
    env = make_safari_env(SafariFetchPickPlaceEnv())
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs["agent_pos"], states[0], atol=1e-6)
    for t in range(len(actions) - 1):
        obs, *_ = env.step(actions[t])
        np.testing.assert_allclose(obs["agent_pos"], states[t + 1], atol=1e-5)
    np.testing.assert_allclose(make_expert("safari_fetch_pick_place")(states[0]), actions[0])


def test_recording_refuses_test_seeds(tmp_path):
    env_cfg = SafariFetchPickPlaceEnv()
    recorder = DurableRecorder.create("local/x", tmp_path / "x", env_cfg)
    with pytest.raises(ValueError, match="reserved for testing"):
        record_expert_episodes(
            env_cfg, recorder, make_expert(env_cfg.type), 3, range(TEST_SEED_START - 1, 2000), task="t"
        )
    recorder.close()
    # The episode recorded before the refusal is kept and readable.
    assert LeRobotDataset("local/x", root=tmp_path / "x").meta.total_episodes == 1
