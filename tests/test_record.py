import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_safari.envs.configs import TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import make_env
from lerobot_safari.record.loop import EPISODE_SEED, DurableRecorder, record_expert_episodes
from lerobot_safari.seeds import SECOND_TEST_SEED_START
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
    env = make_env(SafariFetchPickPlaceEnv())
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
    with pytest.raises(ValueError, match="reserved for testing"):  # the second reserved block too
        record_expert_episodes(
            env_cfg, recorder, make_expert(env_cfg.type), 3, iter([SECOND_TEST_SEED_START]), task="t"
        )
    recorder.close()
    # The episode recorded before the refusal is kept and readable.
    assert LeRobotDataset("local/x", root=tmp_path / "x").meta.total_episodes == 1


def test_dart_executes_noisy_actions_and_stores_clean_expert_labels(tmp_path):
    env_cfg = SafariFetchPickPlaceEnv()
    recorder = DurableRecorder.create("local/dart", tmp_path / "dart", env_cfg)
    expert = make_expert(env_cfg.type)
    record_expert_episodes(
        env_cfg, recorder, expert, 2, range(50, 900), task="t", mode="dart", dart_noise_std=0.3
    )
    recorder.close()
    frames = LeRobotDataset("local/dart", root=tmp_path / "dart").hf_dataset.with_format("numpy")
    states, actions = np.stack(frames[OBS_STATE]), np.stack(frames[ACTION])
    episodes = np.asarray(frames["episode_index"])
    # Labels are the clean expert action of each stored state (the expert is a function of the state).
    np.testing.assert_allclose(np.stack([expert(s) for s in states]), actions, atol=1e-6)
    # The executed actions were not the labels: replaying the labels from the same seed diverges.
    env = make_env(env_cfg)
    obs, _ = env.reset(seed=int(np.asarray(frames[EPISODE_SEED]).ravel()[0]))
    ep0 = episodes == 0
    for action in actions[ep0][:5]:
        obs, *_ = env.step(action)
    assert not np.allclose(obs["agent_pos"], states[ep0][5], atol=1e-3)
    env.close()


def test_vision_dataset_stores_32x32_images(tmp_path):
    from lerobot.utils.constants import OBS_IMAGE

    from lerobot_safari.envs.configs import SafariSawyerPushVisionEnv

    env_cfg = SafariSawyerPushVisionEnv()
    recorder = DurableRecorder.create("local/vision", tmp_path / "vision", env_cfg)
    record_expert_episodes(env_cfg, recorder, make_expert(env_cfg.type), 1, range(7, 900), task="push")
    recorder.close()
    dataset = LeRobotDataset("local/vision", root=tmp_path / "vision")
    assert dataset.meta.features[OBS_IMAGE]["dtype"] == "image"
    item = dataset[0]
    assert (
        item[OBS_IMAGE].shape == (3, 32, 32) and 0.0 <= item[OBS_IMAGE].min() <= item[OBS_IMAGE].max() <= 1.0
    )
    assert item[OBS_STATE].shape == (6,)
    # The stored frame is the env's frame of that seed (lossless PNG).
    env = make_env(env_cfg)
    obs, _ = env.reset(seed=7)
    np.testing.assert_array_equal((item[OBS_IMAGE].numpy().transpose(1, 2, 0) * 255).round(), obs["pixels"])
    env.close()


def test_an_error_while_cleaning_up_after_ctrl_c_is_still_a_stop(tmp_path, capsys):
    import pytest

    from lerobot_safari.cli.common import run_with_clean_errors

    def command():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise KeyError("size")  # noqa: B904 -- what LeRobot's half-saved episode buffer raised in cleanup

    with pytest.raises(SystemExit) as stop:
        run_with_clean_errors("safari-record", command)
    assert stop.value.code == 130 and "stopped; every committed episode is on disk" in capsys.readouterr().err


def test_close_after_an_interrupted_save_drops_the_half_saved_episode(tmp_path):
    import numpy as np

    from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
    from lerobot_safari.record.durable import DurableRecorder

    recorder = DurableRecorder.create("local/half", tmp_path / "half", SafariFetchPickPlaceEnv())
    frame = {k: np.zeros(ft["shape"], dtype=ft["dtype"]) for k, ft in recorder.dataset.meta.features.items()
             if k not in ("timestamp", "frame_index", "episode_index", "index", "task_index")}  # fmt: skip
    recorder.add_frame({**frame, "task": "t"})
    recorder.dataset.writer.episode_buffer.pop("size")  # as an interrupt inside save_episode leaves it
    recorder.close()  # no KeyError: the half-saved episode is dropped
    again = DurableRecorder.resume("local/half", tmp_path / "half", SafariFetchPickPlaceEnv())
    assert again.num_episodes == 0 and not again.dataset.has_pending_frames()
    again.close()


def test_recorded_datasets_name_every_dimension(demo_root):
    import json

    info = json.loads((demo_root / "meta" / "info.json").read_text())
    state_names = info["features"][OBS_STATE]["names"]
    assert len(state_names) == 28 and state_names[:3] == ["gripper_pos.x", "gripper_pos.y", "gripper_pos.z"]
    assert state_names[-3:] == ["goal.x", "goal.y", "goal.z"]
    assert info["features"][ACTION]["names"] == ["dx", "dy", "dz", "gripper"]


def test_split_layout_records_trains_and_acts_with_environment_state(tmp_path):
    from lerobot_safari import SafariConfig
    from lerobot_safari.evaluation import rollout_policy
    from lerobot_safari.training import train_and_calibrate

    env_cfg = SafariFetchPickPlaceEnv(obs_layout="split")
    recorder = DurableRecorder.create("local/split", tmp_path / "split", env_cfg)
    record_expert_episodes(env_cfg, recorder, make_expert(env_cfg.type), 4, range(0, 900), "t")
    recorder.close()
    dataset = LeRobotDataset("local/split", root=tmp_path / "split")
    assert dataset.meta.features["observation.environment_state"]["shape"] == (18,)
    assert dataset.meta.features["observation.environment_state"]["names"][-3:] == [
        "goal.x",
        "goal.y",
        "goal.z",
    ]
    trained = train_and_calibrate(
        SafariConfig(device="cpu"), "local/split", tmp_path / "split", [0, 1, 2], [3], 50
    )
    assert [k for k, _ in trained.policy.config.state_layout] == [OBS_STATE, "observation.environment_state"]
    results = rollout_policy(
        trained.policy, trained.preprocessor, trained.postprocessor, env_cfg, [5, 6], progress=False
    )
    assert len(results) == 2 and all(np.isfinite(r.uncertainty).all() for r in results)
