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
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE
from tqdm import tqdm

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.factory import nominal_starts
from lerobot_safari.quiet import say
from lerobot_safari.record.active_config import ACTORS, DEMO_FROM, PREFIXES, ActiveConfig  # noqa: F401
from lerobot_safari.record.active_gate import make_gate, solved_threshold, threshold_scale
from lerobot_safari.record.active_state import (  # noqa: F401  (re-exported: the active phase's API in one place)
    STATE_FILE,
    ActiveEpisodeLog,
    ActiveSummary,
    count_rollouts,
    format_log,
    read_state,
    resumed_summary,
    write_state,
)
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
    ZeroGate,
)
from lerobot_safari.record.loop import Devices, EpisodeRecord, run_episode, sim_devices, write_episode
from lerobot_safari.record.roles import BCHeadActor, make_roles  # noqa: F401  (BCHeadActor: re-exported)

# The policy's own reference episodes (active.step_reference_episodes) start at seed + REFERENCE_SEED_OFFSET: far
# from the demo, active and test starts of every experiment seed.
from lerobot_safari.seeds import REFERENCE_SEED_OFFSET, SECOND_TEST_SEEDS, TEST_SEEDS, is_test_seed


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
                say(format_log(log, summary, target))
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
        seed = (
            SECOND_TEST_SEEDS.stop
            if seed in SECOND_TEST_SEEDS
            else TEST_SEEDS.stop
            if seed in TEST_SEEDS
            else seed
        )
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
    """The policy trained on the first `n_demos` demo episodes: given (--judge.path) for the initial ones,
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
    say(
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
            say(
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
    if any(is_test_seed(s) for s in seeds):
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


def open_demos(
    repo_id: str,
    root: Path,
    env_cfg,
    video: bool,
    features: dict,
    output_dir: Path,
    initial_demos: int,
    seed: int,
    task: str,
) -> DurableRecorder:
    """The demos dataset the active phase appends to. When `root` is new, `initial_demos` passive expert demos
    from nominal starts (the active episodes start as `env_cfg` says) first; their number is written down
    before they are recorded, so that a run killed while recording them completes them on resume."""
    from lerobot_safari.envs.experts import make_expert
    from lerobot_safari.record.loop import record_expert_episodes

    marker = output_dir / "initial_demos.json"
    if not root.exists():
        output_dir.mkdir(parents=True, exist_ok=True)
        marker.write_text(json.dumps({"initial_demos": initial_demos}))
    demos = DurableRecorder.open(repo_id, root, env_cfg, video, features=features)
    missing = json.loads(marker.read_text())["initial_demos"] - demos.num_episodes if marker.exists() else 0
    if missing > 0 and not (output_dir / STATE_FILE).exists():
        nominal = nominal_starts(env_cfg)
        seeds = range(max([seed - 1, *demos.recorded_seeds()]) + 1, TEST_SEEDS.start)
        record_expert_episodes(nominal, demos, make_expert(env_cfg.type), missing, seeds, task)
    return demos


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
