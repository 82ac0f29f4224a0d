import pytest

from lerobot_safari.envs.configs import TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.evaluation import failure_prediction_scores, rollout_policy
from lerobot_safari.modeling_safari import SafariPolicy
from tests.helpers import state_config


def test_rollout_stops_at_predicted_failure(trained):
    policy, pre, post = trained["policy"], trained["pre"], trained["post"]
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    seeds = list(range(TEST_SEED_START, TEST_SEED_START + 6))
    policy.config.beta = 0.0  # deterministic acting (the planner samples), so both runs see the same states
    try:
        free = rollout_policy(policy, pre, post, env_cfg, seeds, progress=False)
        stopped = rollout_policy(policy, pre, post, env_cfg, seeds, stop_on_failure=True, progress=False)
    finally:
        policy.config.beta = 0.2
    assert any(r.failure_step is not None for r in free)
    for a, b in zip(free, stopped, strict=True):
        assert a.failure_step == b.failure_step  # same seeds, same networks: same first warning
        if b.failure_step is not None:
            assert b.stopped and not b.success and b.length == b.failure_step
            assert len(b.uncertainty) == b.failure_step + 1
        else:
            assert not b.stopped and b.uncertainty == a.uncertainty
    scores = failure_prediction_scores(free)
    assert scores["predicted_failures"] == sum(r.failure_step is not None for r in free)


def test_stop_on_failure_needs_calibration(trained):
    policy = SafariPolicy(state_config())
    with pytest.raises(RuntimeError, match="not calibrated"):
        rollout_policy(
            policy, trained["pre"], trained["post"], SafariFetchPickPlaceEnv(), [0], stop_on_failure=True
        )


def test_rollout_runs_the_full_configured_episode_length(trained):
    # An untrained policy fails every episode, so each runs to the configured limit, above the class default.
    policy = SafariPolicy(state_config())
    env_cfg = SafariFetchPickPlaceEnv(episode_length=70)
    results = rollout_policy(
        policy, trained["pre"], trained["post"], env_cfg, [TEST_SEED_START], progress=False
    )
    assert results[0].length == 70 and len(results[0].uncertainty) == 70


def test_rollout_feeds_camera_tasks_through_lerobots_observation_mapping(tmp_path):
    import torch
    from lerobot.datasets import LeRobotDatasetMetadata

    from lerobot_safari import SafariConfig
    from lerobot_safari.envs.configs import SafariSawyerPushVisionEnv
    from lerobot_safari.envs.experts import make_expert
    from lerobot_safari.record.loop import DurableRecorder, record_expert_episodes
    from lerobot_safari.record.random_frames import collect_random_frames
    from lerobot_safari.training import make_policy_for_dataset
    from lerobot_safari.vision import train_conv_autoencoder

    env_cfg = SafariSawyerPushVisionEnv(episode_length=12)
    frames = torch.from_numpy(collect_random_frames(env_cfg, 64, seed=3))
    encoder, _ = train_conv_autoencoder(frames, steps=5, progress=False)
    encoder.save(tmp_path / "enc")
    demo_cfg = SafariSawyerPushVisionEnv()
    recorder = DurableRecorder.create("local/vision", tmp_path / "demos", demo_cfg)
    record_expert_episodes(demo_cfg, recorder, make_expert(env_cfg.type), 1, range(7, 900), task="push")
    recorder.close()
    meta = LeRobotDatasetMetadata("local/vision", root=tmp_path / "demos")
    cfg = SafariConfig(device="cpu", vision_encoder_path=str(tmp_path / "enc"), beta=0.0)
    policy, pre, post = make_policy_for_dataset(cfg, meta, seed=0, train_episodes=[0])
    results = rollout_policy(
        policy, pre, post, env_cfg, [TEST_SEED_START, TEST_SEED_START + 1], progress=False
    )
    assert [len(r.uncertainty) for r in results] == [r.length for r in results]
    assert all(r.length >= 1 and all(u >= 0 for u in r.uncertainty) for r in results)
    # Different camera frames give different states, hence different uncertainty.
    assert results[0].uncertainty[0] != results[1].uncertainty[0]
    # Training encodes each frame once (the encoder is frozen): the same losses as encoding at every step.
    import copy

    from lerobot_safari.training import load_transitions, train_policy

    data = load_transitions("local/vision", tmp_path / "demos", [0], cfg, pre)
    encoded = data.encoded(policy)
    assert set(encoded.inputs) == {"observation.safari_state"} and encoded.inputs["observation.safari_state"].shape[1:] == (
        2, cfg.state_dim,
    )  # fmt: skip
    torch.manual_seed(0)
    idx = torch.arange(8)
    raw_loss = copy.deepcopy(policy).train().forward(data.batch(idx))[1]
    torch.manual_seed(0)
    enc_loss = copy.deepcopy(policy).train().forward(encoded.batch(idx))[1]
    assert raw_loss == enc_loss
    assert len(train_policy(copy.deepcopy(policy), data, 3, 4, progress=False)) == 3


def test_stop_on_failure_holds_still_with_the_zero_action(trained):
    import copy

    import numpy as np

    policy = copy.deepcopy(trained["policy"])
    policy.config = copy.deepcopy(policy.config)
    policy.config.beta, policy.config.stop_on_failure = 0.0, True
    policy.config.failure_factor = 1e-9  # every state "predicts failure": the stop engages at step 0
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=5)
    from lerobot_safari.envs.factory import make_env
    from lerobot_safari.record.loop import Actor, SimFrames

    env = make_env(env_cfg)
    obs, _ = env.reset(seed=TEST_SEED_START)
    actor, frames = Actor(policy, trained["pre"], trained["post"]), SimFrames(env_cfg)
    actor.reset()
    grips = []
    for _ in range(8):
        action = actor.action(frames.frame(obs))
        np.testing.assert_allclose(action, 0.0, atol=1e-5)  # raw zero: no displacement, gripper neutral
        obs, *_ = env.step(action)
        grips.append(obs["agent_pos"][:3])
    assert np.ptp(np.stack(grips), axis=0).max() < 0.005  # the gripper holds still
    env.close()


def test_hold_safe_action_sends_the_current_position():
    import torch
    from lerobot.utils.constants import ACTION, OBS_STATE

    from lerobot_safari import SafariPolicy
    from tests.helpers import state_config

    cfg = state_config(6, 6, safe_action="hold", stop_on_failure=True)
    stats = {
        OBS_STATE: {"mean": torch.arange(6.0), "std": torch.full((6,), 2.0)},
        ACTION: {"mean": torch.full((6,), 1.0), "std": torch.full((6,), 4.0)},
    }
    policy = SafariPolicy(cfg, dataset_stats=stats)
    raw = torch.tensor([[3.0, -1.0, 0.5, 2.0, 7.0, 1.0]])
    normalized_state = (raw - stats[OBS_STATE]["mean"]) / (stats[OBS_STATE]["std"] + 1e-8)
    safe = policy.safe_action(normalized_state)
    torch.testing.assert_close(safe * (4.0 + 1e-8) + 1.0, raw)  # unnormalized: exactly the current position
