"""`--active.*`: the active phase's settings (the gate, its threshold and scale, retraining, held-out episodes,
the budgeted gate, DAgger relabelling), validated when parsed (`record/active.py` runs the phase)."""

import math
from dataclasses import dataclass
from pathlib import Path

from lerobot_safari.normalization import INSTANCE_SCALE_DIMS
from lerobot_safari.record.gates import GATES

ACTORS = ("bc", "hybrid")
DEMO_FROM = ("query", "start")
PREFIXES = ("drop", "relabel")


@dataclass
class ActiveConfig:
    # When the expert takes over: uncertainty (SAFARI), zero (ask at step 0: the ZERO control), random
    # (Random On-Policy), ensemble (policy-ensemble disagreement), oracle (sim only: |a_policy - a_expert|).
    gate: str = "uncertainty"
    # Uncertainty gate: no query in the first `grace_steps` policy steps.
    grace_steps: int = 0
    # Uncertainty gate: if set (r > 1), also require u(s_t) > r * u(s_0), so that an unfamiliar start alone
    # does not trigger a query but a drifting policy does.
    start_relative: float | None = None
    # Uncertainty gate: a fixed query threshold in place of the judge's calibrated one (None: the judge's, from
    # its held-out demos), e.g. the conformal threshold over the acting policy's own successful validation
    # rollouts that `safari-guard --validation_episodes` prints: a foreign actor's starts may lie farther from
    # the demos than the held-out ones, and then the judge's threshold asks at step 0 of every episode.
    query_threshold: float | None = None
    # Uncertainty gate: judge u against the u typical at that point of an episode (0 = off, the paper): at policy
    # step t the threshold is max(the judge's threshold, u_thr x the held-out demos' heldout_quantile of u over
    # their steps t - w .. t + w), so that a phase where u is high in every episode (nut-peg's grasp, where the
    # imagined nut turns) does not ask by itself. The held-out demos' per-step u is kept with each checkpoint.
    step_reference_window: int = 0
    # Where that per-step u comes from: 0 = the held-out demos; n > 0 = n episodes of the acting SAFARI policy
    # itself (as it acts in the phase: BC head or hybrid) in the sim from the phase's kind of start, after each
    # training, and the u per step of those it solves (a band from successful rollouts, as FAIL-Detect's), so
    # that the policy's own grasp, which expert demos do not show, sets the level there. Sim only; with no
    # solved episode the held-out demos' reference is used.
    step_reference_episodes: int = 0
    # Uncertainty gate: after every active episode that failed without asking, the query threshold x this for
    # the rest of the phase (1 = off, the paper): a stall remedy (docs/results/fig5a/miss_decay_0.75/).
    miss_decay: float = 1.0
    # Uncertainty gate: once the acting checkpoint has solved this many episodes of the phase without asking,
    # their policy frames join the gate's reference: it asks above u_thr x the heldout_quantile of u over them
    # (pooled with the held-out demos' frames, below), where one held-out demo's u alone may lie far above the
    # u of the robot's own successes (a new goal higher than every training goal) and the policy then fails
    # without ever asking (docs/calibration.md). 0 = off: the held-out demos alone (the paper). None (the
    # default): 1 for the uncertainty gate, 0 where another gate acts or active.query_threshold or
    # active.step_reference_window sets the threshold.
    solved_reference: int | None = None
    # With solved_reference: pool those episodes' frames with the held-out demos' frames (one sample of frames
    # known to be fine), so that a few solved episodes move the threshold a little and many move it far; false:
    # replace the held-out reference by them (worse at gamma 0.9 on Fig. 5A's tuning seeds).
    solved_reference_pool: bool = True
    # Oracle gate: take over when the policy's action differs from the expert's by more than this (inf-norm,
    # action units).
    oracle_epsilon: float = 0.5
    # Ensemble gate: number of SAFARI policies (BC heads) trained with different seeds.
    ensemble_size: int = 5
    # Who acts before the takeover: SAFARI's BC head ("bc") or its hybrid action, eq. (1) ("hybrid").
    actor: str = "bc"
    # What a query adds to the demos: "query" (the paper) the expert's takeover from the state where the robot
    # asked; "start" a full expert demo of the same task instance from its start (the episode stops at the
    # query; sim only: the env resets to the episode's seed). The robot still chooses which instances to ask.
    demo_from: str = "query"
    # The budgeted gate (0 = off, the paper): the policy acts n instances to their end while u is scored, then
    # the expert demonstrates, from its start, the one with the highest mean u (needs demo_from="start": sim
    # only). Mean u ranked failures best on nut-peg tuning seeds (docs/results/table1_tune/std_floor0.5_nut_peg/).
    pool: int = 0
    # With demo_from="query", the policy's frames before the query: "drop" (the paper: the demo is the
    # expert's takeover alone) or "relabel" (DAgger: they join the demo with the expert's action at each of
    # those states as the label, so the demo covers the whole episode, drift included; sim only: the scripted
    # expert labels states it does not control). The dynamics head then learns those transitions with the
    # label in place of the executed action.
    prefix: str = "drop"
    # Retrain after every this many new demos (1 = the paper); 0 = never retrain (keep the first policy).
    retrain_every: int = 1
    # The gate's scale from few demos: before its first episode the robot looks at this many task instances
    # (their initial states: each instance reset, nobody acts; on hardware the operator sets up each scene),
    # and a state dim is scaled at least by its spread over them (`normalization.instance_floored_stats`), so
    # that another goal or object position reads as about one std, not 10^15, with 1-4 training demos.
    # 0 = off (the training stds alone, floored by the feature median: `state_std_floor`).
    scale_instances: int = 0
    # Which dims that spread floors: "barely_varied" (those the training demos left nearly constant) or "all".
    scale_dims: str = "barely_varied"
    # Training of each SAFARI policy (gradient steps, minibatch size).
    train_steps: int = 5000
    batch_size: int = 64
    # The last `n_heldout` of the initial demos are never trained on: they calibrate the thresholds.
    n_heldout: int = 2
    # When --dataset.root does not exist yet: record this many passive demos first.
    initial_demos: int = 10
    # Stop after this many active episodes even if fewer demos were collected (0: 20 x the requested demos).
    max_tries: int = 0
    # Sim: after a takeover the expert may act this many steps past the task's horizon (0 = the paper: the
    # episode ends at the horizon, and a late takeover fails for want of time, its frames spent, no demo).
    recovery_steps: int = 0
    # Stop once the expert has controlled this many frames (failed takeovers included), whatever the demo
    # count: a budget of the person's time, equal across gates when they are compared (0 = off).
    expert_frames: int = 0
    # Checkpoints, full active episodes and the active-phase state. Default: <dataset.root>_active.
    output_dir: Path | None = None

    def __post_init__(self):
        if self.solved_reference is None:
            other = (
                self.gate != "uncertainty" or self.query_threshold is not None or self.step_reference_window
            )
            self.solved_reference = 0 if other else 1
        if self.gate not in GATES:
            raise ValueError(f"active.gate must be one of {GATES}, got {self.gate!r}")
        if self.actor not in ACTORS:
            raise ValueError(f"active.actor must be one of {ACTORS}, got {self.actor!r}")
        if self.demo_from not in DEMO_FROM:
            raise ValueError(f"active.demo_from must be one of {DEMO_FROM}, got {self.demo_from!r}")
        if self.prefix not in PREFIXES:
            raise ValueError(f"active.prefix must be one of {PREFIXES}, got {self.prefix!r}")
        if self.prefix == "relabel" and self.demo_from != "query":
            raise ValueError(
                f"active.prefix='relabel' keeps the frames before a takeover; with active.demo_from="
                f"{self.demo_from!r} there is no takeover: use active.demo_from='query'"
            )
        if self.pool and (self.demo_from != "start" or self.gate != "uncertainty"):
            raise ValueError(
                f"active.pool={self.pool} (the budgeted gate) ranks whole policy episodes by u and asks for the "
                "most uncertain instance from its start: it needs active.gate='uncertainty' and "
                f"active.demo_from='start', got active.gate={self.gate!r}, active.demo_from={self.demo_from!r}"
            )
        for name in (
            "grace_steps", "retrain_every", "n_heldout", "initial_demos", "max_tries", "pool", "scale_instances",
            "expert_frames", "step_reference_window", "step_reference_episodes", "recovery_steps",
            "solved_reference",
        ):  # fmt: skip
            if getattr(self, name) < 0:
                raise ValueError(f"active.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("train_steps", "batch_size", "ensemble_size", "n_heldout"):
            if getattr(self, name) < 1:
                raise ValueError(f"active.{name} must be >= 1, got {getattr(self, name)}")
        if not 0 < self.miss_decay <= 1:
            raise ValueError(f"active.miss_decay must be in (0, 1] (1 = off), got {self.miss_decay}")
        if self.scale_dims not in INSTANCE_SCALE_DIMS:
            raise ValueError(
                f"active.scale_dims must be one of {INSTANCE_SCALE_DIMS}, got {self.scale_dims!r}"
            )
        if self.scale_instances == 1:
            raise ValueError(
                "active.scale_instances must be 0 (off) or >= 2 (a spread needs two instances), got 1"
            )
        if self.oracle_epsilon <= 0:
            raise ValueError(f"active.oracle_epsilon must be > 0, got {self.oracle_epsilon}")
        if self.query_threshold is not None and not (
            math.isfinite(self.query_threshold) and self.query_threshold > 0
        ):
            raise ValueError(
                f"active.query_threshold must be a finite number > 0, got {self.query_threshold}"
            )
        if self.step_reference_episodes and not self.step_reference_window:
            raise ValueError(
                f"active.step_reference_episodes={self.step_reference_episodes} rolls the policy out for a "
                "per-step reference, which active.step_reference_window=0 turns off: set a window (e.g. 5)"
            )
        if self.solved_reference and (self.query_threshold is not None or self.step_reference_window):
            raise ValueError(
                f"active.solved_reference={self.solved_reference} sets the threshold from the policy's own solved "
                "episodes; active.query_threshold / active.step_reference_window set it otherwise: choose one"
            )
        if self.query_threshold is not None and self.step_reference_window:
            raise ValueError(
                "active.query_threshold fixes the threshold; active.step_reference_window sets one per step from "
                "the judge's held-out demos: choose one"
            )
        if self.query_threshold is not None and self.retrain_every != 0:
            raise ValueError(
                "active.query_threshold is a u level of one judge; retraining it (active.retrain_every="
                f"{self.retrain_every}) changes u's scale under it: pass active.retrain_every=0"
            )
        if self.start_relative is not None and self.start_relative <= 0:
            raise ValueError(f"active.start_relative must be > 0, got {self.start_relative}")
