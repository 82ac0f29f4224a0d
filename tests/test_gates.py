import numpy as np
import pytest

from lerobot_safari.record.gates import (
    EnsembleGate,
    NeverGate,
    OracleGate,
    RandomGate,
    StepContext,
    UncertaintyGate,
    ZeroGate,
)


def ctx(step, u=1.0, policy=None, expert=None, disagreement=float("nan")):
    return StepContext(step, u, policy, lambda: expert, disagreement)


def first_query(gate, us, **kw):
    gate.reset(np.random.default_rng(0), len(us))
    return next((t for t, u in enumerate(us) if gate(ctx(t, u, **kw))), None)


def test_zero_gate_fires_at_step_zero_only():
    gate = ZeroGate()
    assert gate(ctx(0)) and not gate(ctx(1))


def test_never_gate_lets_the_policy_act_whatever_u_is():
    assert first_query(NeverGate(), [0.0, 1e30, float("inf"), float("nan")]) is None


def test_random_gate_is_seeded_and_uniform():
    gate = RandomGate()
    steps = []
    for seed in range(400):
        gate.reset(np.random.default_rng([seed, 1]), 50)
        steps.append(next(t for t in range(50) if gate(ctx(t))))
    again = []
    for seed in range(5):
        gate.reset(np.random.default_rng([seed, 1]), 50)
        again.append(next(t for t in range(50) if gate(ctx(t))))
    assert again == steps[:5]
    assert min(steps) >= 0 and max(steps) <= 49 and abs(np.mean(steps) - 24.5) < 3


def test_uncertainty_gate_threshold_grace_and_start_relative():
    us = [5.0, 1.0, 1.0, 3.0, 12.0, 30.0]
    assert first_query(UncertaintyGate(2.0), us) == 0  # an unfamiliar start fires at once
    assert first_query(UncertaintyGate(2.0, grace_steps=2), us) == 3
    # Relative to the start's own u (5): fire only once u > 2 x 5 (and above the threshold).
    assert first_query(UncertaintyGate(2.0, start_relative=2.0), us) == 4
    assert first_query(UncertaintyGate(100.0), us) is None
    with pytest.raises(ValueError, match="finite threshold"):
        UncertaintyGate(float("nan"))
    with pytest.raises(ValueError, match="grace_steps"):
        UncertaintyGate(1.0, grace_steps=-1)


def test_uncertainty_gate_judges_u_against_the_threshold_of_its_step():
    # the judge's threshold 2; the held-out demos' u was high at steps 2-3 (a grasp): 10 there
    gate = UncertaintyGate(2.0, step_thresholds=[1.0, 1.0, 10.0, 10.0, 1.0])
    assert [gate.threshold_at(t) for t in (0, 2, 3, 4, 9)] == [2.0, 10.0, 10.0, 2.0, 2.0]  # never below 2
    assert first_query(gate, [1.5, 1.5, 8.0, 9.0, 2.5]) == 4  # u 8-9 at the grasp is typical there
    assert gate.threshold == 2.0  # what the query is logged against
    assert (
        first_query(UncertaintyGate(2.0), [1.5, 1.5, 8.0, 9.0, 2.5]) == 2
    )  # the paper's gate asks at the grasp


def test_oracle_gate_compares_policy_and_expert_actions():
    gate = OracleGate(0.5)
    a = np.zeros(4, np.float32)
    assert not gate(ctx(3, policy=a, expert=a + 0.4))
    assert gate(ctx(3, policy=a, expert=np.array([0, 0, -0.6, 0], np.float32)))
    with pytest.raises(ValueError, match="no actor"):
        gate(ctx(0, policy=None, expert=a))


def test_ensemble_gate_uses_disagreement():
    gate = EnsembleGate(0.2)
    assert not gate(ctx(0, disagreement=0.1)) and gate(ctx(0, disagreement=0.3))
