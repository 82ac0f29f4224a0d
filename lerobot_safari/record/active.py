"""Active learning (paper, Sec. III.C): the robot asks for a demonstration when it is uncertain.

Starting from the demos already in the dataset, until K new demonstrations exist: train SAFARI on the
current demos (`SafariPolicy.forward`, its optimizer preset, LeRobot's dataset items with the policy's delta
timestamps and processors: `lerobot_safari.training`), calibrate it on held-out episodes, reset to a new task
instance, let the policy act while the gate watches; when it fires, the expert takes over from the current
state and finishes the task. Retrain every `retrain_every` new demos.

The budgeted gate (`--active.pool=n`, sim only) asks in a fixed share of episodes instead of comparing u with
a threshold: the policy acts `n` task instances to their end while the judge scores them, then the expert
demonstrates, from its start, the one with the highest mean u.

Two datasets come out:
- the demonstrations (`--dataset.root`): expert-labelled frames only (the takeover segments; with
  `--active.prefix=relabel` also the policy's frames before the takeover, labelled with the expert's action
  there), so that `lerobot-train` on it trains on expert actions and nothing else;
- the full active episodes (`<output_dir>/rollouts`): policy and expert frames, with per-frame
  `intervention` (bool) and `uncertainty` (float32) columns, for inspection (`lerobot-dataset-viz`).

Durable: every episode is committed as soon as it ends; the policy checkpoints are written atomically and
named by the number of demos they were trained on, and `--resume=true` continues from what is on disk
(seeds after the largest one used, the demo count, the latest checkpoint).
"""

import dataclasses
import json
import logging
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE
from tqdm import tqdm

from lerobot_safari.calibration import level, solved_reference_level
from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.configs import TEST_SEEDS
from lerobot_safari.normalization import INSTANCE_SCALE_DIMS
from lerobot_safari.record.bundle import (  # noqa: F401  (re-exported: the active phase's API in one place)
    SafariBundle,
    checkpoint_dir,
    heldout_frame_u,
    load_bundle,
    load_bundle_from_policy_path,
    save_bundle,
    step_reference,
    train_bundle,
)
from lerobot_safari.record.durable import DurableRecorder
from lerobot_safari.record.features import EPISODE_SEED, INTERVENTION, UNCERTAINTY, rollout_features
from lerobot_safari.record.gates import (
    GATES,
    EnsembleGate,
    Gate,
    NeverGate,
    OracleGate,
    RandomGate,
    UncertaintyGate,
    ZeroGate,
)
from lerobot_safari.record.loop import Devices, EpisodeRecord, run_episode, sim_devices, write_episode
from lerobot_safari.record.roles import BCHeadActor, make_roles  # noqa: F401  (BCHeadActor: re-exported)
from lerobot_safari.seeds import REFERENCE_SEED_OFFSET

STATE_FILE = "active_state.json"
ACTORS = ("bc", "hybrid")
DEMO_FROM = ("query", "start")
PREFIXES = ("drop", "relabel")
# The policy's own reference episodes (active.step_reference_episodes) start at seed + this: far from the demo,
# active and test starts of every experiment seed.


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


@dataclass
class ActiveEpisodeLog:
    """One active episode, as logged and stored in `episodes.jsonl`."""

    try_index: int
    seed: int
    length: int
    success: bool
    query_step: int | None
    query_u: float | None
    threshold: float | None
    expert_frames: int
    demo_saved: bool
    policy_demos: int  # demo episodes the acting policy was trained on (incl. held-out)
    seconds: float
    labeled_frames: int = 0  # policy frames relabelled by the expert into the demo (active.prefix="relabel")
    mean_u: float | None = None  # mean u over the policy's frames (None: no policy frame or no judge)
    pool_of: int = 0  # budgeted gate: this demo is of the most uncertain of the last `pool_of` episodes
    solved_u: list[float] | None = None  # solved without a query: u of every frame (active.solved_reference)


@dataclass
class ActiveSummary:
    demos_added: int = 0
    tries: int = 0
    no_query: int = 0
    failed_takeovers: int = 0
    expert_frames: int = 0
    labeled_frames: int = 0
    timings: dict = field(default_factory=lambda: {"train_s": 0.0, "episodes_s": 0.0})
    episodes: list[ActiveEpisodeLog] = field(default_factory=list)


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


def policies_schedule(n_initial: int, demos_added: int, retrain_every: int) -> int:
    """Demo episodes the acting policy should have been trained on after `demos_added` new demos."""
    if retrain_every == 0:
        return n_initial
    return n_initial + retrain_every * (demos_added // retrain_every)


def default_heldout(n_initial: int, n_heldout: int) -> list[int]:
    if n_initial <= n_heldout:
        raise ValueError(
            f"the dataset has {n_initial} demos; with active.n_heldout={n_heldout} none would be left to train "
            f"on: record more initial demos (active.initial_demos) or lower active.n_heldout"
        )
    return list(range(n_initial - n_heldout, n_initial))


@dataclass
class ActiveSession:
    """Everything the active loop needs, set up by the CLI (sim or hardware)."""

    config: SafariConfig
    active: ActiveConfig
    demos: DurableRecorder
    repo_id: str
    devices: Devices  # robot, expert, episode control, frame layout, task, pace, live view
    seed: int
    num_demos: int
    output_dir: Path
    pretrained: SafariBundle | None = None
    resume: bool = False
    extra_log: dict = field(default_factory=dict)
    # Any LeRobot policy as the actor, (policy, preprocessor, postprocessor); None: SAFARI acts (active.actor).
    actor: tuple | None = None
    # The spread of each state dim over the task instances looked at (active.scale_instances), per feature.
    instance_std: dict | None = None
    # The sim's env (None on hardware): where the policy's own reference episodes run
    # (active.step_reference_episodes).
    env_cfg: object | None = None


def read_state(output_dir: Path) -> dict | None:
    path = output_dir / STATE_FILE
    return json.loads(path.read_text()) if path.exists() else None


def write_state(output_dir: Path, state: dict) -> None:
    output_dir.mkdir(parents=True, exist_ok=True)
    tmp = output_dir / (STATE_FILE + ".tmp")
    tmp.write_text(json.dumps(state, indent=2))
    os.replace(tmp, output_dir / STATE_FILE)


def count_rollouts(rollouts: DurableRecorder) -> tuple[int, int, int]:
    """(episodes, episodes without any expert frame, hand-over frames) in the full-episode dataset. With
    demo_from="start" the expert's frames are in the demos instead; `resumed_summary` counts them from the log."""
    if rollouts.num_episodes == 0:
        return 0, 0, 0
    from lerobot.datasets import LeRobotDataset

    data = LeRobotDataset(rollouts.repo_id, root=rollouts.root).hf_dataset.with_format("numpy")
    episodes = np.asarray(data["episode_index"])
    intervened = np.asarray(data[INTERVENTION]).reshape(-1).astype(bool)
    no_query = sum(not intervened[episodes == e].any() for e in np.unique(episodes))
    return rollouts.num_episodes, int(no_query), int(intervened.sum())


def resumed_summary(rollouts: DurableRecorder, log_path: Path, state: dict) -> ActiveSummary:
    """The summary of the episodes already committed (none for a fresh phase). The full-episode dataset says
    how many tries were committed; their log lines (written right after each commit) restore the rest: query
    steps, failed takeovers, the expert's frames (demo_from="start" included) and the time spent."""
    summary = ActiveSummary(timings=dict(state.get("timings", ActiveSummary().timings)))
    summary.tries, summary.no_query, summary.expert_frames = count_rollouts(rollouts)
    lines = log_path.read_text().splitlines() if log_path.exists() else []
    summary.episodes = [ActiveEpisodeLog(**json.loads(line)) for line in lines if line.strip()][
        : summary.tries
    ]
    summary.failed_takeovers = sum(e.query_step is not None and not e.demo_saved for e in summary.episodes)
    summary.labeled_frames = sum(e.labeled_frames for e in summary.episodes)
    if len(summary.episodes) == summary.tries:
        summary.expert_frames = sum(e.expert_frames for e in summary.episodes)
    else:
        logging.warning(
            "%s logs %d of the %d committed episodes (a crash between a commit and its log line): the "
            "missing ones' query steps and failed takeovers are not counted",
            log_path,
            len(summary.episodes),
            summary.tries,
        )
    return summary


def run_active(session: ActiveSession) -> ActiveSummary:
    """The active phase: until `num_demos` robot-requested demos were added (or `max_tries` episodes)."""
    s, active = session, session.active
    out = s.output_dir
    state = read_state(out) if s.resume else None

    # a phase resumes with the gate's reference rule it started with; a state written before the rule was
    # recorded was gated by the held-out demos alone (that version's default); without solved episodes in the
    # reference the pool setting does not matter
    def rule(n: int, pool: bool) -> list:
        return [n, bool(n) and pool]

    solved_rule = rule(active.solved_reference, active.solved_reference_pool)
    if state is None:
        n_initial = s.demos.num_episodes
        state = {
            "initial_demos": n_initial,
            "target_demos": s.num_demos,
            "heldout_episodes": default_heldout(n_initial, active.n_heldout),
            "gate": active.gate,
            "prefix": active.prefix,
            "pool": active.pool,
            "query_threshold": active.query_threshold,  # None: the judge's own
            "solved_reference": solved_rule,
        }
        if (out / "rollouts").exists():
            raise FileExistsError(
                f"{out} already holds an active phase: pass --resume=true to continue it, or choose another "
                "--active.output_dir"
            )
        write_state(out, state)
    elif state["gate"] != active.gate:
        raise ValueError(
            f"{out} holds an active phase with gate {state['gate']!r}; cannot resume it with gate {active.gate!r}"
        )
    elif state.get("prefix", "drop") != active.prefix:
        raise ValueError(
            f"{out} holds an active phase with active.prefix={state.get('prefix', 'drop')!r}; cannot resume it "
            f"with active.prefix={active.prefix!r}"
        )
    elif state.get("pool", 0) != active.pool:
        raise ValueError(
            f"{out} holds an active phase with active.pool={state.get('pool', 0)}; cannot resume it with "
            f"active.pool={active.pool}"
        )
    elif rule(*state.get("solved_reference", [0, False])) != solved_rule:
        n, pooled = rule(*state.get("solved_reference", [0, False]))
        when = (
            ""
            if "solved_reference" in state
            else " (recorded before the rule was stored: that version's default)"
        )
        raise ValueError(
            f"{out} holds an active phase gated with active.solved_reference={n}, active.solved_reference_pool="
            f"{str(pooled).lower()}{when}; cannot resume it with active.solved_reference="
            f"{active.solved_reference}, active.solved_reference_pool={str(active.solved_reference_pool).lower()}: "
            "pass the phase's settings"
        )
    n_initial, heldout = state["initial_demos"], state["heldout_episodes"]
    target = state["target_demos"]
    rollout_spec = rollout_features(s.devices.frames.features)
    rollouts = DurableRecorder.open(
        f"{s.repo_id}_rollouts",
        out / "rollouts",
        features=rollout_spec,
        fps=s.demos.dataset.meta.fps,
        robot_type=s.demos.dataset.meta.robot_type,
    )
    log_path = out / "episodes.jsonl"
    summary = resumed_summary(rollouts, log_path, state)
    summary.demos_added = s.demos.num_episodes - n_initial
    used = s.demos.recorded_seeds() + rollouts.recorded_seeds()
    next_seed = max([s.seed - 1, *used]) + 1 if used else s.seed
    if EPISODE_SEED not in s.devices.frames.features:
        next_seed = s.seed + rollouts.num_episodes  # hardware: the seed only numbers the episode
    if active.demo_from == "start" and EPISODE_SEED not in s.devices.frames.features:
        raise ValueError(
            "active.demo_from='start' needs a simulator that resets to an episode's seed; on a real robot use "
            "active.demo_from='query' (the expert takes over where the robot asked)"
        )
    if active.prefix == "relabel" and EPISODE_SEED not in s.devices.frames.features:
        raise ValueError(
            "active.prefix='relabel' needs an expert that labels the states the policy acted in (the sims' "
            "scripted experts); a teleoperator cannot: use active.prefix='drop'"
        )
    max_tries = active.max_tries or 20 * target
    bundle, bundle_demos = None, -1
    held_u = None  # the held-out frames' u under the acting judge (active.solved_reference_pool)
    # ZERO: the expert acts from step 0 and no policy ever acts or judges, so none is trained (its frames'
    # uncertainty is recorded as NaN)
    zero = active.gate == "zero" and not active.pool
    if active.scale_instances and not zero and "instance_std" not in state:
        looked = try_seeds(next_seed, active.scale_instances)
        state["instance_std"] = instance_spread(s.devices, looked)
        state["instance_seeds"] = looked
        write_state(out, state)
    s.instance_std = state.get("instance_std")
    try:
        name = f"{active.gate}, pool {active.pool}" if active.pool else active.gate
        with tqdm(total=target, initial=summary.demos_added, desc=f"active ({name})", unit="demo") as bar:
            while summary.demos_added < target and summary.tries < max_tries and not spent(active, summary):
                want = policies_schedule(n_initial, summary.demos_added, active.retrain_every)
                if bundle_demos != want and not zero:
                    started = time.perf_counter()
                    bundle = acting_bundle(s, want, n_initial, heldout)
                    summary.timings["train_s"] += time.perf_counter() - started
                    if active.solved_reference and active.solved_reference_pool:
                        held_u = heldout_frame_u(bundle, s.repo_id, s.demos.root, heldout)[0]
                bundle_demos = want
                solved = (
                    None
                    if zero
                    else solved_threshold(active, s.config, summary.episodes, bundle_demos, held_u)
                )
                gate = make_gate(active, bundle, threshold_scale(active, summary.episodes), solved)
                actor, judge = (None, None) if zero else make_roles(bundle, active.actor, s.actor)
                started = time.perf_counter()
                screened = pool_pending(summary.episodes) if active.pool else []
                if active.pool and len(screened) >= active.pool:
                    # The budgeted gate's query: the expert demonstrates the least certain instance from its start.
                    chosen = most_uncertain(screened[-active.pool :])
                    record = run_episode(s.devices, ZeroGate(), chosen.seed, judge=judge)
                    log = commit_active_episode(s, rollouts, record, rollout_spec, summary, bundle_demos)
                    log.query_u, log.pool_of = chosen.mean_u, active.pool
                else:
                    seed = try_seeds(next_seed, 1)[0]
                    next_seed = seed + 1
                    on_query = getattr(s.devices.episodes, "alert", None)
                    restart = active.demo_from == "start"
                    record = run_episode(
                        s.devices,
                        gate,
                        seed,
                        actor,
                        judge,
                        on_query=on_query,
                        stop_at_query=restart,
                        label_prefix=active.prefix == "relabel",
                    )
                    demo = None
                    if restart and record.query is not None:  # the expert shows this instance from its start
                        quiet = dataclasses.replace(s.devices, live=None)
                        demo = run_episode(quiet, ZeroGate(), seed)
                    log = commit_active_episode(
                        s, rollouts, record, rollout_spec, summary, bundle_demos, demo
                    )
                log.seconds = time.perf_counter() - started
                summary.timings["episodes_s"] += log.seconds
                summary.episodes.append(log)
                with log_path.open("a") as f:
                    f.write(json.dumps(asdict(log)) + "\n")
                state["timings"] = summary.timings
                write_state(out, state)
                bar.update(int(log.demo_saved))
                tqdm.write(format_log(log, summary, target))
    finally:
        rollouts.close()
    if summary.demos_added < target and not spent(active, summary):
        logging.warning(
            "stopped after %d active episodes with %d of %d demos (active.max_tries)",
            summary.tries,
            summary.demos_added,
            target,
        )
    return summary


def spent(active: ActiveConfig, summary: ActiveSummary) -> bool:
    """Whether the expert's frame budget (active.expert_frames) is used up."""
    return bool(active.expert_frames) and summary.expert_frames >= active.expert_frames


def try_seeds(start: int, n: int) -> list[int]:
    """The seeds of the next `n` active episodes from `start` on (the reserved test seeds skipped)."""
    seeds, seed = [], start
    while len(seeds) < n:
        seed = seed if seed not in TEST_SEEDS else TEST_SEEDS.stop
        seeds.append(seed)
        seed += 1
    return seeds


def instance_spread(devices: Devices, seeds: list[int]) -> dict[str, list[float]]:
    """The std of every state dim over the initial states of these task instances: each one started (a sim
    reset to its seed; on hardware the operator sets up the scene) and observed, with nobody acting."""
    firsts = []
    for seed in tqdm(seeds, desc="looking at task instances", unit="instance", leave=False):
        devices.episodes.start(seed)
        firsts.append(devices.frames.frame(devices.robot.get_observation()))
    keys = [k for k in (OBS_STATE, OBS_ENV_STATE) if k in firsts[0]]
    return {k: np.stack([np.asarray(f[k], dtype=np.float64) for f in firsts]).std(0).tolist() for k in keys}


def pool_pending(episodes: list[ActiveEpisodeLog]) -> list[ActiveEpisodeLog]:
    """The budgeted gate's screening episodes since its last query (the trailing episodes without one)."""
    pending = []
    for log in reversed(episodes):
        if log.query_step is not None:
            break
        pending.append(log)
    return pending[::-1]


def most_uncertain(screened: list[ActiveEpisodeLog]) -> ActiveEpisodeLog:
    """The screened episode with the highest mean u over the policy's frames (the first of equals)."""
    scores = [log.mean_u if log.mean_u is not None else -math.inf for log in screened]
    return screened[int(np.argmax(scores))]


def acting_bundle(s: ActiveSession, n_demos: int, n_initial: int, heldout: list[int]) -> SafariBundle:
    """The policy trained on the first `n_demos` demo episodes: given (--policy.path) for the initial ones,
    loaded from its checkpoint if it exists (resume), else trained, calibrated and checkpointed."""
    if n_demos == n_initial and s.pretrained is not None:
        ensure_step_reference(s, s.pretrained, heldout)  # a given judge: its held-out demos are these
        return s.pretrained
    folder = checkpoint_dir(s.output_dir, n_demos)
    if (folder / "pretrained_model").exists():
        logging.info("using the checkpoint %s", folder)
        bundle = load_bundle(folder)
        ensure_step_reference(s, bundle, heldout)
        return bundle
    train_eps = [e for e in range(n_demos) if e not in heldout]
    bundle = train_bundle(
        s.config, s.active, s.repo_id, s.demos.root, train_eps, heldout, seed=s.seed + n_demos,
        instance_std=s.instance_std,
    )  # fmt: skip
    ensure_step_reference(s, bundle, heldout)
    save_bundle(bundle, folder)
    tqdm.write(
        f"trained SAFARI on {len(train_eps)} demos (+{len(heldout)} held out): query threshold "
        f"{bundle.policy.query_threshold:.4g}, checkpoint {folder}"
    )
    return bundle


def ensure_step_reference(s: ActiveSession, bundle: SafariBundle, heldout: list[int]) -> None:
    """Give the bundle the per-step u reference the gate needs (active.step_reference_window), from the source
    the phase asks for, unless it already holds one from there."""
    window, episodes = s.active.step_reference_window, s.active.step_reference_episodes
    if not window:
        return
    wanted = "policy" if episodes else "heldout"
    if bundle.step_reference is not None and bundle.step_reference_source in (
        wanted,
        f"{wanted}: none solved",
        "given",
    ):
        return
    reference = policy_step_reference(s, bundle) if episodes else None
    source = wanted
    if reference is None:
        if episodes:
            source = "policy: none solved"
            tqdm.write(
                f"the policy solved none of its {episodes} reference episodes: the held-out demos' u per step"
            )
        reference = step_reference(bundle, s.repo_id, s.demos.root, heldout, window)
    bundle.step_reference, bundle.step_reference_source = reference, source


def policy_step_reference(s: ActiveSession, bundle: SafariBundle) -> list[float] | None:
    """u per step of the acting SAFARI policy's own solved sim episodes (`calibration.traces_step_reference`),
    from starts `s.seed + REFERENCE_SEED_OFFSET ...` (seeded: the same for every checkpoint and on resume);
    None when it solves none."""

    from lerobot_safari.calibration import traces_step_reference
    from lerobot_safari.evaluation import validation_rollouts

    if s.env_cfg is None:
        raise ValueError(
            "active.step_reference_episodes rolls the policy out in a simulator; on hardware use the held-out "
            "demos' per-step reference (active.step_reference_episodes=0)"
        )
    if s.actor is not None:
        raise ValueError(
            "active.step_reference_episodes rolls SAFARI's own policy out; with --actor.path the actor is "
            "another policy: use the held-out demos' per-step reference (active.step_reference_episodes=0)"
        )
    policy, first = bundle.policy, s.seed + REFERENCE_SEED_OFFSET
    seeds = list(range(first, first + s.active.step_reference_episodes))
    if set(seeds) & set(TEST_SEEDS):
        raise ValueError(f"the reference episodes' seeds {seeds[0]}..{seeds[-1]} overlap the test seeds")
    beta = 0.0 if s.active.actor == "bc" else None  # the BC head alone, as it acts in the phase
    results = validation_rollouts(policy, bundle.preprocessor, bundle.postprocessor, s.env_cfg, seeds, beta)
    solved = [r.uncertainty for r in results if r.success and r.uncertainty]
    steps = traces_step_reference(solved, s.active.step_reference_window, policy.config.heldout_quantile)
    return None if steps is None else steps.tolist()


def commit_active_episode(
    s: ActiveSession,
    rollouts: DurableRecorder,
    record: EpisodeRecord,
    rollout_spec: dict,
    summary: ActiveSummary,
    policy_demos: int,
    demo: EpisodeRecord | None = None,
) -> ActiveEpisodeLog:
    """Save the full episode, then (a query whose takeover succeeded) its expert part as a new demo; with
    `demo` (demo_from="start": the expert's episode from the same start) that episode instead."""
    write_episode(rollouts, record.frames, [k for k in rollout_spec if k in record.frames[0]])
    source = record if demo is None else demo
    expert = source.expert_frames
    saved = record.query is not None and source.success and len(expert) > 0
    demo_frames = record.relabeled_demo() if saved and s.active.prefix == "relabel" else expert
    if saved:
        write_episode(s.demos, demo_frames, [k for k in s.devices.frames.features if k in expert[0]])
    summary.tries += 1
    summary.no_query += int(record.query is None)
    summary.failed_takeovers += int(record.query is not None and not saved)
    summary.expert_frames += len(expert)
    labeled = len(demo_frames) - len(expert) if saved else 0
    summary.labeled_frames += labeled
    summary.demos_added += int(saved)
    q = record.query
    policy_u = [float(f[UNCERTAINTY][0]) for f in record.frames if not bool(f[INTERVENTION][0])]
    mean_u = float(np.mean(policy_u)) if policy_u and np.all(np.isfinite(policy_u)) else None
    return ActiveEpisodeLog(
        try_index=summary.tries,
        seed=record.seed,
        length=record.length,
        success=record.success,
        query_step=q.step if q else None,
        query_u=q.uncertainty if q and math.isfinite(q.uncertainty) else None,
        threshold=q.threshold if q and math.isfinite(q.threshold) else None,
        expert_frames=len(expert),
        demo_saved=saved,
        policy_demos=policy_demos,
        seconds=0.0,
        labeled_frames=labeled,
        mean_u=mean_u,
        solved_u=policy_u if record.success and q is None and mean_u is not None else None,
    )


def format_log(log: ActiveEpisodeLog, summary: ActiveSummary, target: int) -> str:
    head = f"[{summary.demos_added}/{target} demos, try {log.try_index}] seed {log.seed}: "
    if log.query_step is None:
        outcome = "solved" if log.success else "failed"
        score = f", mean u {log.mean_u:.4g}" if log.mean_u is not None else ""
        return head + f"no query ({log.length} policy steps, {outcome}{score}; no demo spent)"
    details = []
    if log.query_u is not None:
        details.append(f"u {log.query_u:.4g}")
    if log.threshold is not None:
        details.append(f"gate threshold {log.threshold:.4g}")
    why = f" ({', '.join(details)})" if details else ""
    what = "demo saved" if log.demo_saved else "expert did not finish: no demo"
    if log.pool_of:
        score = f" (mean u {log.query_u:.4g})" if log.query_u is not None else ""
        return head + (
            f"asked for this instance from its start, the least certain of the last {log.pool_of} episodes"
            f"{score}; expert {log.expert_frames} frames, {what}"
        )
    return head + f"asked at step {log.query_step}{why}; expert {log.expert_frames} frames, {what}"


def run_sim_active(
    config: SafariConfig,
    active: ActiveConfig,
    env_cfg,
    repo_id: str,
    root: Path,
    output_dir: Path,
    num_demos: int,
    seed: int = 0,
    task: str = "t",
    pretrained: SafariBundle | None = None,
    resume: bool = False,
    actor: tuple | None = None,
) -> ActiveSummary:
    """The active phase in a sim on the demos already at `root` (the in-process form of
    `safari-record --mode=active`, for experiments and tests): sim robot, scripted expert, durable datasets.
    `resume` continues the phase already in `output_dir` (its demos at `root`); `actor` = (policy,
    preprocessor, postprocessor): that LeRobot policy acts instead of SAFARI (`--actor.path`)."""
    devices = sim_devices(env_cfg, task, recovery_steps=active.recovery_steps)
    demos = DurableRecorder.resume(repo_id, root, env_cfg)
    session = ActiveSession(
        config=config, active=active, demos=demos, repo_id=repo_id, devices=devices, seed=seed,
        num_demos=num_demos, output_dir=output_dir, pretrained=pretrained, resume=resume, actor=actor,
        env_cfg=env_cfg,
    )  # fmt: skip
    try:
        return run_active(session)
    finally:
        demos.close()
        devices.disconnect()
