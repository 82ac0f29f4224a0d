"""The gate of an active phase, from its settings (`--active.*`), its judge and the episodes so far: which gate
(`record/gates.py`), and the uncertainty gate's threshold (a level of the judge, scaled)."""

import numpy as np

from lerobot_safari.calibration import level, solved_reference_level
from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.record.active_config import ActiveConfig
from lerobot_safari.record.active_state import ActiveEpisodeLog
from lerobot_safari.record.bundle import SafariBundle
from lerobot_safari.record.gates import (
    EnsembleGate,
    Gate,
    NeverGate,
    OracleGate,
    RandomGate,
    UncertaintyGate,
    ZeroGate,
)


def threshold_scale(active: ActiveConfig, episodes: list["ActiveEpisodeLog"]) -> float:
    """The uncertainty gate's threshold multiplier after these episodes: miss_decay ** (failed episodes
    without a query). Recomputed from the log, so a resumed phase continues with the same threshold."""
    misses = sum(e.query_step is None and not e.success for e in episodes)
    return active.miss_decay**misses


def solved_threshold(
    active: ActiveConfig,
    config: SafariConfig,
    episodes: list["ActiveEpisodeLog"],
    policy_demos: int,
    heldout_u: np.ndarray | None = None,
) -> float | None:
    """active.solved_reference's query threshold: u_thr x the heldout_quantile of u over the frames of the
    episodes the acting checkpoint (trained on `policy_demos` demos) solved without asking, pooled with the
    held-out frames' u (`heldout_u`) under active.solved_reference_pool; None while it has solved fewer than
    active.solved_reference (the judge's own threshold applies)."""
    if not active.solved_reference:
        return None
    solved = [e.solved_u for e in episodes if e.policy_demos == policy_demos and e.solved_u]
    if len(solved) < active.solved_reference:
        return None
    if active.solved_reference_pool:
        if heldout_u is None:
            raise ValueError("active.solved_reference_pool needs the held-out frames' u (heldout_frame_u)")
        solved = [heldout_u, *solved]
    return level(config.u_thr, solved_reference_level(np.concatenate(solved), config.heldout_quantile))


def make_gate(
    active: ActiveConfig, bundle: SafariBundle, scale: float = 1.0, solved: float | None = None
) -> Gate:
    if active.pool:  # the budgeted gate's screening episodes: the policy acts to the end, u is scored
        return NeverGate()
    if active.gate == "uncertainty":
        # active.solved_reference: the policy's own successes set the scale, else a fixed or the judge's threshold
        base = solved if solved is not None else active.query_threshold or bundle.policy.query_threshold
        threshold = level(scale, base)
        steps = None
        if active.step_reference_window:
            steps = level(scale * bundle.policy.config.u_thr, np.asarray(bundle.step_reference, dtype=float))
        return UncertaintyGate(threshold, active.grace_steps, active.start_relative, steps)
    if active.gate == "zero":
        return ZeroGate()
    if active.gate == "random":
        return RandomGate()
    if active.gate == "ensemble":
        return EnsembleGate(bundle.ensemble_threshold)
    return OracleGate(active.oracle_epsilon)
