"""The judge of the policy core (`lerobot_safari.judge`): its scores, levels, sticky stop and safe action, on
hand-made networks and traces with known answers."""

import math

import pytest
import torch

from lerobot_safari.calibration import level
from lerobot_safari.judge import SCORES, StickyStop, check_hold, safe_action
from tests.helpers import known_answer_policy


def calibrated(policy, err: float = 2.0):
    """The policy with err_train = err and held-out quantiles 0..100 (the q-quantile is 100 q)."""
    policy.err_train.fill_(err)
    policy.heldout_u_quantiles.copy_(torch.linspace(0.0, 100.0, policy.heldout_u_quantiles.numel()))
    return policy


def test_level_is_the_rule_times_the_reference_elementwise():
    assert level(1.5, 4.0) == 6.0
    torch.testing.assert_close(level(2.0, torch.tensor([1.0, 3.0])), torch.tensor([2.0, 6.0]))


def test_query_and_stop_levels_are_one_rule_times_one_reference():
    policy = calibrated(known_answer_policy(2, u_thr=1.5, failure_factor=3.0, heldout_quantile=0.9))
    judge = policy.judge
    assert float(judge.reference()) == pytest.approx(90.0)  # the held-out 0.9-quantile
    assert judge.query_level == pytest.approx(135.0) and judge.stop_level("factor") == pytest.approx(270.0)
    assert judge.failure_rule == "factor"  # auto without a conformal level
    policy.set_conformal_stop(42.0)
    assert judge.failure_rule == "conformal" and judge.stop_level() == 42.0
    assert judge.stop_level("factor") == pytest.approx(270.0)  # a rule is an argument, not a flipped config
    policy.config.threshold_reference = "err_train"
    assert judge.query_level == pytest.approx(3.0)


def test_the_known_answer_scores():
    """f = 0, d(s, a) = a, g = 0: e(s) = |s|^2, and u(s) = |s|^2 (the BC head stands still)."""
    policy = known_answer_policy(2, imagination_horizon=2)
    judge, state = policy.judge, torch.tensor([[3.0, 4.0], [0.0, 1.0]])
    torch.testing.assert_close(judge.u(state), torch.tensor([25.0, 1.0]))
    torch.testing.assert_close(judge.u(state, cpu=True), torch.tensor([25.0, 1.0]))
    torch.testing.assert_close(judge.u_now(state), torch.tensor([25.0, 1.0]))
    # an actor's chunk moving toward the origin: states s, s + a_0, s + a_0 + a_1 (raw actions, identity maps)
    policy.action_shift.fill_(0.0)
    policy.action_scale.fill_(1.0)
    chunk = torch.tensor([[[-3.0, -4.0], [0.0, 0.0], [9.0, 9.0]], [[0.0, 1.0], [0.0, 1.0], [0.0, 0.0]]])
    # (25 + 0 + 0) / 3 and (1 + 4 + 9) / 3: only the first T = 2 actions are imagined
    torch.testing.assert_close(judge.intent(state, chunk), torch.tensor([25.0 / 3, 14.0 / 3]))
    assert judge.score("intent", state, chunk=None).tolist() == judge.u(state).tolist()  # the BC head's own
    reference = torch.tensor([[3.0, 4.0], [0.0, 0.0]])
    torch.testing.assert_close(judge.knn(state, reference), torch.tensor([0.0, 1.0]))
    assert not judge.has_ensemble and judge.ensemble(state, chunk[:, 0]).isnan().all()  # absent, not zero
    assert set(judge.scores(state, chunk=chunk, reference_states=reference)) == set(SCORES) - {
        "ensemble",
        "rnd",
        "chunk_spread",
    }  # those need the actor's action, rnd's networks and sampled chunks
    from lerobot_safari.judge import RandomNetworkDistillation

    rnd = RandomNetworkDistillation(2, [8], 4, seed=0)  # rnd with its networks: their error, failing safe
    torch.testing.assert_close(judge.score("rnd", state, rnd=rnd), rnd(state))
    assert "rnd" in judge.scores(state, chunk=chunk, rnd=rnd)
    with pytest.raises(ValueError, match="rnd=..."):
        judge.score("rnd", state)
    with pytest.raises(ValueError, match="unknown score 'kNN'"):
        judge.score("kNN", state)
    with pytest.raises(ValueError, match="reference_states"):
        judge.score("knn", state)


def test_an_overflowing_state_scores_inf_never_nan():
    policy = known_answer_policy(2)
    u = policy.judge.u(torch.tensor([[1e30, 1e30]]))
    assert math.isinf(float(u)) and float(u) > 0


def test_the_stop_is_sticky_records_its_first_step_and_resets():
    stop = StickyStop()
    assert stop.update(torch.tensor([False, False, False])) == [] and not stop.any
    assert stop.update(torch.tensor([False, True, False])) == [1]
    assert stop.update(torch.tensor([False, False, True])) == [
        2
    ]  # episode 1 stays stopped without a new flag
    assert stop.flags.tolist() == [False, True, True] and stop.stop_steps == [None, 1, 2]
    action, safe = torch.ones(3, 2), torch.zeros(3, 2)
    assert stop.apply(action, safe).tolist() == [[1.0, 1.0], [0.0, 0.0], [0.0, 0.0]]
    stop.reset()
    assert stop.flags is None and stop.stop_steps == []
    assert stop.update(torch.tensor([True, False])) == [0] and stop.stop_steps == [
        0,
        None,
    ]  # a new batch size


def test_the_safe_action_zero_or_hold_and_the_hold_check():
    position = torch.tensor([[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]])
    assert safe_action("zero", position, 2).tolist() == [[0.0, 0.0], [0.0, 0.0]]
    assert safe_action("hold", position, 2).tolist() == position[:, :2].tolist()
    check_hold("hold", 3, 3, "observation.state")
    with pytest.raises(ValueError, match="action_dim <= the 'observation.state' dim, got 4 > 3"):
        check_hold("hold", 4, 3, "observation.state")
    with pytest.raises(ValueError, match="safe_action must be one of"):
        check_hold("brake", 2, 3, "observation.state")


def test_select_action_takes_beta_and_stop_as_arguments_and_leaves_the_config_alone():
    policy = calibrated(known_answer_policy(2, beta=0.5), err=1.0)
    policy.set_normalization({"action": {"mean": torch.zeros(2), "std": torch.ones(2)},
                              "observation.state": {"mean": torch.zeros(2), "std": torch.ones(2)}})  # fmt: skip
    policy.set_conformal_stop(1.0)  # u = |s|^2 > 1 predicts a failure
    far = {"observation.state": torch.tensor([[3.0, 4.0]])}
    before = (policy.config.beta, policy.config.stop_on_failure)
    plain = policy.select_action(far, beta=0.0, stop=False)
    assert plain.tolist() == [[0.0, 0.0]] and policy.failure_predicted.tolist() == [
        True
    ]  # BC: f = 0; flagged
    policy.reset()
    stopped = policy.select_action(far, beta=0.5, stop=True)
    assert stopped.tolist() == [[0.0, 0.0]]  # the safe action (zero) though the plan would move
    policy.reset()
    hybrid = policy.select_action(far, beta=0.5, stop=False)
    assert hybrid.abs().sum() > 0  # the plan's correction toward the familiar origin
    assert (policy.config.beta, policy.config.stop_on_failure) == before


def test_a_guard_stops_on_every_step_score_of_the_judge():
    from lerobot_safari.configuration_safari_guard import GUARD_SCORES
    from lerobot_safari.judge import LEARNED, STEP_SCORES

    # knn and rnd need the judge's training states (or networks fit on them): a guard reads them only inside
    # "learned", whose failure predictor carries those states and networks in its own file
    assert (*STEP_SCORES, LEARNED) == GUARD_SCORES and set(STEP_SCORES) == set(SCORES) - {"knn", "rnd"}


def test_chunk_spread_is_the_variance_over_sampled_chunks_in_normalized_units():
    policy = known_answer_policy(2)
    policy.action_shift.fill_(1.0)
    policy.action_scale.fill_(2.0)
    judge, state = policy.judge, torch.zeros(2, 2)
    # K = 2 samples, B = 2, H = 2, A = 2. Element 0: the samples agree. Element 1: at its first step the first
    # dim differs by 2 raw, 1 normalized: variance (1/2)^2 = 0.25 over the 2 samples; the mean over 2 steps x
    # 2 dims 0.25 / 4
    first = torch.tensor([[[1.0, 1.0], [5.0, 5.0]], [[1.0, 1.0], [5.0, 5.0]]])
    second = torch.tensor([[[1.0, 1.0], [5.0, 5.0]], [[3.0, 1.0], [5.0, 5.0]]])
    spread = judge.score("chunk_spread", state, samples=torch.stack([first, second]))
    torch.testing.assert_close(spread, torch.tensor([0.0, 0.25 / 4]))
    with pytest.raises(ValueError, match="chunk_spread needs K >= 2 sampled chunks"):
        judge.score("chunk_spread", state, samples=first[None])
    with pytest.raises(ValueError, match="chunk_spread score needs the actor's sampled chunks"):
        judge.score("chunk_spread", state)
    assert "chunk_spread" not in judge.scores(state, chunk=first)  # only with samples
    assert "chunk_spread" in judge.scores(state, samples=torch.stack([first, second]))


def test_chunk_shift_compares_the_overlap_of_consecutive_chunks_in_normalized_units():
    policy = known_answer_policy(2)
    policy.action_shift.fill_(1.0)
    policy.action_scale.fill_(2.0)
    judge, state = policy.judge, torch.zeros(2, 2)
    before = torch.tensor([[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]])
    # the first chunk goes on where the previous one said; the second moves its first step by (2, 0) raw, 1
    # normalized: squared 1 over 2 steps x 2 dims
    now = torch.tensor([[[1.0, 1.0], [2.0, 2.0], [7.0, 7.0]], [[3.0, 1.0], [2.0, 2.0], [0.0, 0.0]]])
    shift = judge.score("chunk_shift", state, chunk=now, previous_chunk=before)
    torch.testing.assert_close(shift, torch.tensor([0.0, 1.0 / 4]))
    assert judge.score("chunk_shift", state, chunk=now).tolist() == [0.0, 0.0]  # an episode's first step
    with pytest.raises(ValueError, match="chunk_shift score needs the actor's predicted chunk"):
        judge.score("chunk_shift", state)
