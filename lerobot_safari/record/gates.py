"""When does the expert act? Each recording method is a gate, asked once per step until it fires.

Once a gate fires, the expert acts for the rest of the episode (the takeover). Methods:
- `zero`: at step 0, so the expert demonstrates the whole episode from the episode's start (passive and
  DART recording, and the ZERO control of active learning: full demos from the test start distribution);
- `random`: at a step drawn uniformly from [0, max_steps) per episode (Random On-Policy);
- `uncertainty`: SAFARI (paper, Sec. III.C): u(s_t) > the calibrated query threshold, optionally after a
  grace period and relative to the episode's own start;
- `ensemble`: disagreement of a policy ensemble above its held-out threshold (ThriftyDAgger's novelty);
- `oracle` (sim only): the acting policy's action differs from the expert's by more than epsilon.

`NeverGate` lets the policy act the whole episode while the judge scores it: the screening episodes of the
budgeted gate (`--active.pool`), which asks for the instances it was least sure of afterwards.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

GATES = ("uncertainty", "zero", "random", "ensemble", "oracle")


@dataclass
class StepContext:
    """What a gate may look at on step `step` (before anything is executed)."""

    step: int
    uncertainty: float  # u(s_t) from the judge (nan without one)
    policy_action: np.ndarray | None  # the acting policy's action (env units), None without an actor
    expert_action: Callable[[], np.ndarray]  # the expert's action now (queried lazily: costs a human's time)
    disagreement: float = float("nan")  # ensemble disagreement (only computed for the ensemble gate)


class Gate:
    """Decides, step by step, whether the expert takes over now. `threshold` is what the decision compares
    against (for logging), nan where there is none."""

    name = "gate"
    threshold = float("nan")
    needs_judge = False
    needs_ensemble = False

    def reset(self, rng: np.random.Generator, max_steps: int) -> None:
        """Start of an episode."""

    def __call__(self, ctx: StepContext) -> bool:
        raise NotImplementedError


class ZeroGate(Gate):
    name = "zero"

    def __call__(self, ctx: StepContext) -> bool:
        return ctx.step == 0


class NeverGate(Gate):
    """The policy acts to the episode's end (the budgeted gate's screening episodes: u is scored, no query)."""

    name = "never"

    def __call__(self, ctx: StepContext) -> bool:
        return False


class RandomGate(Gate):
    """Random On-Policy: take over at a step drawn uniformly from [0, max_steps) for each episode."""

    name = "random"

    def reset(self, rng: np.random.Generator, max_steps: int) -> None:
        self.query_step = int(rng.integers(0, max_steps))

    def __call__(self, ctx: StepContext) -> bool:
        return ctx.step >= self.query_step


class UncertaintyGate(Gate):
    """SAFARI's gate: u(s_t) > threshold.

    Args:
        threshold: the judge's calibrated query threshold (u_thr x held-out reference).
        grace_steps: no query in the first k policy steps (the policy acts at least k steps).
        start_relative: if set (a ratio r > 1), also require u(s_t) > r * u(s_0): an unfamiliar *start*
            (high u from step 0) does not trigger a query by itself, a policy that *drifts* further does.
        step_thresholds: if set, per policy step t the threshold is max(threshold, step_thresholds[t]): u judged
            against the u typical at that point of held-out episodes (`calibration.per_step_reference`), so a
            phase where u is high in every episode (nut-peg's grasp) does not ask by itself.
    """

    name = "uncertainty"
    needs_judge = True

    def __init__(
        self,
        threshold: float,
        grace_steps: int = 0,
        start_relative: float | None = None,
        step_thresholds: np.ndarray | None = None,
    ):
        if not np.isfinite(threshold) or threshold <= 0:
            raise ValueError(f"the uncertainty gate needs a finite threshold > 0, got {threshold}")
        if grace_steps < 0:
            raise ValueError(f"grace_steps must be >= 0, got {grace_steps}")
        if start_relative is not None and start_relative <= 0:
            raise ValueError(f"start_relative must be > 0 (a ratio to u(s_0)), got {start_relative}")
        self.threshold, self.grace_steps, self.start_relative = threshold, grace_steps, start_relative
        self.base_threshold = threshold
        # per step t the threshold is max(threshold, step_thresholds[t]) (the last entry past its end)
        self.step_thresholds = (
            None
            if step_thresholds is None
            else np.maximum(np.asarray(step_thresholds, dtype=float), threshold)
        )
        self.start_u = float("nan")

    def threshold_at(self, step: int) -> float:
        if self.step_thresholds is None or len(self.step_thresholds) == 0:
            return self.base_threshold
        return float(self.step_thresholds[min(step, len(self.step_thresholds) - 1)])

    def reset(self, rng: np.random.Generator, max_steps: int) -> None:
        self.start_u = float("nan")

    def __call__(self, ctx: StepContext) -> bool:
        self.threshold = self.threshold_at(ctx.step)
        if ctx.step == 0:
            self.start_u = ctx.uncertainty
        if ctx.step < self.grace_steps:
            return False
        fire = ctx.uncertainty > self.threshold
        if self.start_relative is not None:
            fire = fire and ctx.uncertainty > self.start_relative * self.start_u
        return bool(fire)


class EnsembleGate(Gate):
    """Ensemble disagreement (variance of the members' normalized actions, averaged over action dims) above
    its threshold (u_thr x the held-out quantile of disagreement)."""

    name = "ensemble"
    needs_ensemble = True

    def __init__(self, threshold: float):
        if not np.isfinite(threshold) or threshold <= 0:
            raise ValueError(f"the ensemble gate needs a finite threshold > 0, got {threshold}")
        self.threshold = threshold

    def __call__(self, ctx: StepContext) -> bool:
        return bool(ctx.disagreement > self.threshold)


class OracleGate(Gate):
    """Sim-only upper bound: take over when |a_policy - a_expert|_inf > epsilon (env action units)."""

    name = "oracle"

    def __init__(self, epsilon: float):
        if epsilon <= 0:
            raise ValueError(f"oracle epsilon must be > 0, got {epsilon}")
        self.threshold = epsilon

    def __call__(self, ctx: StepContext) -> bool:
        if ctx.policy_action is None:
            raise ValueError(
                "the oracle gate compares the acting policy's action with the expert's: no actor"
            )
        return bool(np.max(np.abs(ctx.policy_action - ctx.expert_action())) > self.threshold)
