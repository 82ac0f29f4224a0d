import math

import numpy as np
import pytest
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors
from lerobot.processor import PolicyProcessorPipeline
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_safari import SafariConfig, SafariPolicy
from lerobot_safari.hub import HUB_ALLOW_PATTERNS, write_policy_folder
from lerobot_safari.modeling_safari import OBS_STATE_IS_PAD
from lerobot_safari.training import load_transitions, make_policy_for_dataset
from tests.helpers import state_config


def test_losses_finite_named_and_decreasing(trained):
    history = trained["history"]
    for key in ("policy_loss", "dynamics_loss", "dae_loss", "loss"):
        assert all(math.isfinite(h[key]) for h in history)
        first = np.mean([h[key] for h in history[:50]])
        last = np.mean([h[key] for h in history[-50:]])
        assert last < 0.5 * first, key


def test_save_load_round_trip_is_exact_with_calibration_and_processors(trained, tmp_path):
    policy, pre, post = trained["policy"], trained["pre"], trained["post"]
    folder = write_policy_folder(policy, pre, post, tmp_path / "upload", dataset_repo_id="local/demos")
    # The exact folder push_policy_to_hub uploads: config, weights, processors, card.
    names = sorted(p.name for p in folder.iterdir())
    assert "config.json" in names and "model.safetensors" in names and "README.md" in names
    assert "policy_preprocessor.json" in names and "policy_postprocessor.json" in names
    assert all(any(p.match(pat) for pat in HUB_ALLOW_PATTERNS) for p in folder.iterdir())

    loaded = SafariPolicy.from_pretrained(folder)
    assert loaded.is_calibrated
    for key, value in policy.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[key], value, rtol=0, atol=0, equal_nan=True)
    assert loaded.query_threshold == policy.query_threshold
    assert loaded.failure_threshold == policy.failure_threshold
    assert loaded.config.beta == policy.config.beta

    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(folder))
    state = trained["train_states"][:5]
    raw = torch.randn(5, 28)
    torch.testing.assert_close(
        pre2({OBS_STATE: raw})[OBS_STATE], pre({OBS_STATE: raw})[OBS_STATE], rtol=0, atol=0
    )
    policy.config.beta = loaded.config.beta = 0.0
    a1, a2 = policy.select_action({OBS_STATE: state}), loaded.select_action({OBS_STATE: state})
    policy.config.beta = loaded.config.beta = 0.2
    torch.testing.assert_close(post2(a2), post(a1), rtol=0, atol=0)


def test_uncalibrated_policy_refuses_to_gate_or_stop():
    policy = SafariPolicy(state_config())
    assert not policy.is_calibrated
    with pytest.raises(RuntimeError, match="safari-calibrate"):
        policy.needs_expert(torch.zeros(3))
    with pytest.raises(RuntimeError, match="not calibrated"):
        _ = policy.failure_threshold
    policy.select_action({OBS_STATE: torch.zeros(2, 28)})  # acting itself needs no calibration
    with pytest.raises(RuntimeError, match="not calibrated"):
        _ = policy.failure_predicted


def test_thresholds_follow_the_reference(trained):
    policy = trained["policy"]
    q = policy.heldout_u_quantiles
    assert policy.query_threshold == pytest.approx(policy.config.u_thr * float(q[90]), rel=1e-6)
    policy.config.threshold_reference = "err_train"
    try:
        assert policy.failure_threshold == pytest.approx(
            policy.config.failure_factor * float(policy.err_train)
        )
    finally:
        policy.config.threshold_reference = "heldout_quantile"


def test_failure_flag_is_sticky_until_reset(trained):
    policy = trained["policy"]
    state = trained["train_states"][:2].clone()
    policy.reset()
    policy.select_action({OBS_STATE: state})
    assert not policy.failure_predicted.any()
    far = state.clone()
    far[1] += 50.0  # far outside the training distribution
    policy.select_action({OBS_STATE: far})
    assert policy.failure_predicted.tolist() == [False, True]
    policy.select_action({OBS_STATE: state})
    assert policy.failure_predicted.tolist() == [False, True]
    policy.reset()
    policy.select_action({OBS_STATE: state})
    assert not policy.failure_predicted.any()


def test_uncertainty_is_higher_off_distribution(trained):
    policy, train_states = trained["policy"], trained["train_states"]
    generator = torch.Generator().manual_seed(0)
    off = train_states + 2.0 * torch.randn(train_states.shape, generator=generator)
    u_train = policy.imagined_uncertainty(train_states)
    u_off = policy.imagined_uncertainty(off)
    assert u_off.median() > 5 * u_train.median()
    # Per state, not only on average.
    assert (u_off > u_train).float().mean() > 0.95


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_observation_is_a_clear_error(trained, bad):
    policy, pre = trained["policy"], trained["pre"]
    raw = torch.zeros(3, 28)
    raw[2, 5] = bad
    with pytest.raises(ValueError, match=r"observation.state.*rows \[2\]"):
        policy.select_action(pre({OBS_STATE: raw}))


def test_no_dynamics_pair_crosses_an_episode_boundary(tmp_path):
    """Within an episode the state grows by exactly 1 per frame; each episode starts 1000 higher. A pair
    across a boundary would show a jump of hundreds and a huge dynamics loss."""
    root = tmp_path / "boundaries"
    features = {
        OBS_STATE: {"dtype": "float32", "shape": (2,), "names": None},
        ACTION: {"dtype": "float32", "shape": (1,), "names": None},
    }
    dataset = LeRobotDataset.create(
        "local/boundaries", fps=10, features=features, root=root, use_videos=False
    )
    lengths = [7, 4, 9, 5]
    for ep, length in enumerate(lengths):
        for t in range(length):
            state = np.array([1000.0 * ep + t, 1.0], dtype=np.float32)
            dataset.add_frame({OBS_STATE: state, ACTION: np.ones(1, np.float32), "task": "count"})
        dataset.save_episode()
    dataset.finalize()

    cfg = SafariConfig(device="cpu")
    from lerobot.datasets import LeRobotDatasetMetadata

    policy, pre, _ = make_policy_for_dataset(cfg, LeRobotDatasetMetadata("local/boundaries", root=root), 0)
    identity = PolicyProcessorPipeline(steps=[])  # raw units, to read the deltas directly
    data = load_transitions("local/boundaries", root, list(range(len(lengths))), cfg, identity)
    valid = ~data.is_pad[:, 1]
    deltas = (data.states[:, 1, 0] - data.states[:, 0, 0])[valid]
    assert valid.sum() == sum(lengths) - len(lengths)  # the last frame of every episode has no successor
    torch.testing.assert_close(deltas, torch.ones_like(deltas), rtol=0, atol=0)

    # forward() ignores the padded pairs: changing the padded next states cannot change the loss.
    batch = load_transitions("local/boundaries", root, list(range(len(lengths))), cfg, pre).batch(
        torch.arange(sum(lengths))
    )
    torch.manual_seed(0)
    _, info = policy.forward(batch)
    corrupted = dict(batch)
    corrupted[OBS_STATE] = batch[OBS_STATE].clone()
    corrupted[OBS_STATE][batch[OBS_STATE_IS_PAD][:, 1], 1] += 1e6
    torch.manual_seed(0)
    _, info2 = policy.forward(corrupted)
    assert info2["dynamics_loss"] == info["dynamics_loss"]
    assert info["valid_pairs"] == pytest.approx((sum(lengths) - len(lengths)) / sum(lengths))


def test_predict_action_chunk_has_no_side_effects(trained):
    policy = trained["policy"]
    batch = {"observation.state": trained["train_states"][:3]}
    policy.reset()
    torch.manual_seed(0)
    chunk = policy.predict_action_chunk(batch)  # (B, 1, A)
    assert chunk.shape == (3, 1, policy.config.action_dim)
    assert policy._plan is None and policy.last_uncertainty is None and policy.stop.flags is None
    torch.manual_seed(0)
    action = policy.select_action(batch)
    torch.testing.assert_close(action, chunk[:, 0], rtol=0, atol=0)  # the same computation, same samples
    warm, flags = policy._plan.clone(), policy.failure_predicted.clone()
    policy.predict_action_chunk(batch)
    torch.testing.assert_close(policy._plan, warm, rtol=0, atol=0)
    torch.testing.assert_close(policy.failure_predicted, flags, rtol=0, atol=0)


def test_ensemble_and_state_action_dae_train_and_flag_the_unfamiliar(demo_root, tmp_path):
    """Every member learns the transitions (each its own fit), they agree on the demo states more than on
    states far outside them (what pessimism relies on), and the members survive save / from_pretrained."""
    from lerobot.datasets import LeRobotDatasetMetadata

    from lerobot_safari.imagination import denoising_error
    from lerobot_safari.training import load_frames, train_policy
    from tests.conftest import REPO_ID

    cfg = SafariConfig(device="cpu", dynamics_ensemble_size=3, planner_pessimism=1.0, state_action_dae=True)
    meta = LeRobotDatasetMetadata(REPO_ID, root=demo_root)
    episodes = list(range(10))
    policy, pre, _ = make_policy_for_dataset(cfg, meta, seed=0, train_episodes=episodes)
    data = load_transitions(REPO_ID, demo_root, episodes, cfg, pre)
    batch = data.batch(torch.arange(len(data.states)))
    s, a = batch[OBS_STATE][:, 0], batch[ACTION][:, 0]
    target = batch[OBS_STATE][:, 1] - s
    valid = ~batch[OBS_STATE_IS_PAD][:, 1]

    def member_errors():
        with torch.no_grad():
            deltas = policy.model.dynamics.member_deltas(s, a)
        return ((deltas - target).pow(2).mean(-1)[:, valid]).mean(-1)  # (K,)

    before = member_errors()
    history = train_policy(policy, data, steps=600, seed=0, progress=False)
    after = member_errors()
    assert bool((after < 0.3 * before).all()), (before, after)  # every member fits, not only the first
    # The state-action DAE learns the expert's pairs: its error grows when the action is not the expert's.
    assert history[-1]["pair_dae_loss"] < 0.5 * history[0]["pair_dae_loss"]
    with torch.no_grad():
        pair_dae = policy.model.pair_dae
        expert = denoising_error(pair_dae, torch.cat([s, a], -1)).median()
        other = denoising_error(pair_dae, torch.cat([s, a + 2.0], -1)).median()
    assert other > 3 * expert
    states = load_frames(REPO_ID, demo_root, episodes, cfg, pre)[OBS_STATE]
    with torch.no_grad():
        actions = policy.model.policy(states)
        near = policy.model.dynamics.step_with_disagreement(states, actions)[1].median()
        far = policy.model.dynamics.step_with_disagreement(states + 4.0, actions)[1].median()
    assert far > 5 * near

    policy.save_pretrained(tmp_path / "ensemble")
    loaded = SafariPolicy.from_pretrained(tmp_path / "ensemble")
    assert len(loaded.model.dynamics.peers) == 2 and loaded.config.planner_pessimism == 1.0
    assert loaded.model.pair_dae is not None
    for key, value in policy.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[key], value, rtol=0, atol=0, equal_nan=True)


def test_hybrid_gate_corrects_only_unfamiliar_states(trained):
    """hybrid_gate > 0: familiar states get the BC action exactly, unfamiliar ones BC + beta * plan."""
    import dataclasses

    policy = trained["policy"]
    familiar = trained["train_states"][:4]
    unfamiliar = familiar + 3.0 * torch.randn(familiar.shape, generator=torch.Generator().manual_seed(0))
    batch = {OBS_STATE: torch.cat([familiar, unfamiliar])}
    original = policy.config
    try:
        policy.config = dataclasses.replace(original, hybrid_gate=1.0)
        reference = policy.query_threshold / policy.config.u_thr
        policy.reset()
        torch.manual_seed(0)
        gated = policy.select_action(batch)
        u = policy.last_uncertainty
        policy.config = dataclasses.replace(original, hybrid_gate=0.0)
        policy.reset()
        torch.manual_seed(0)
        always = policy.select_action(batch)
    finally:
        policy.config = original
    with torch.no_grad():  # select_action's path: with autograd on, CPU kernels may differ in the last bits
        bc = policy.model.policy(batch[OBS_STATE])
    steer = u > reference
    assert steer[4:].all() and not steer[:4].all(), "the test needs both kinds of state"
    torch.testing.assert_close(gated[~steer], bc[~steer], rtol=0, atol=0)
    torch.testing.assert_close(gated[steer], always[steer], rtol=0, atol=0)
    assert not torch.allclose(always[~steer], bc[~steer])
