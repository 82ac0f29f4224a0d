"""The record loop: who acts at each step — the policy, or the expert — and what is saved.

One episode (`run_episode`) on a LeRobot `Robot` with a LeRobot `Teleoperator` as the expert, stepped by the one
rollout loop (`evaluation.lockstep_rollouts`, its episode a `DevicesEpisode`):

    observe -> u(s_t) from the judge -> [policy acting] the actor's action; ask the gate whether the expert
    takes over now -> [expert acting] the teleoperator's action -> send the action -> until the episode ends

Every recording method is a gate (`record/gates.py`): passive and DART recording use the `zero` gate (the
expert acts from step 0; DART executes the expert's action plus noise and stores the clean one), active
learning the `uncertainty` gate and its controls. The actor (the policy that acts) and the judge (the SAFARI
model that scores u) are separate arguments, so any LeRobot policy can act while SAFARI decides when to ask.
"""

import logging
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
from lerobot.datasets import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION
from tqdm import tqdm

from lerobot_safari.evaluation import lockstep_rollouts
from lerobot_safari.record.durable import DurableRecorder, recover_dataset  # noqa: F401  (the recording API)
from lerobot_safari.record.features import (  # noqa: F401  (re-exported: the recording API in one place)
    EPISODE_SEED,
    EXPERT_LABEL,
    INTERVENTION,
    UNCERTAINTY,
    RobotFrames,
    SimFrames,
    policy_batch,
    record_features,
    rollout_features,
)
from lerobot_safari.record.gates import Gate, StepContext, ZeroGate
from lerobot_safari.record.roles import Actor, BCHeadActor, Judge  # noqa: F401
from lerobot_safari.record.sim_devices import action_dict, action_vector, make_sim_devices
from lerobot_safari.seeds import SECOND_TEST_SEEDS, TEST_SEEDS, is_test_seed

Expert = Callable[[np.ndarray], np.ndarray]
RECORD_MODES = ("passive", "dart")


@dataclass
class Query:
    step: int
    uncertainty: float
    threshold: float


@dataclass
class EpisodeRecord:
    """One recorded episode: its frames (dataset keys, plus `intervention` and `uncertainty`) and outcome."""

    seed: int
    frames: list[dict]
    success: bool
    query: Query | None

    @property
    def length(self) -> int:
        return len(self.frames)

    @property
    def expert_frames(self) -> list[dict]:
        return [f for f in self.frames if bool(f[INTERVENTION][0])]

    def relabeled_demo(self) -> list[dict]:
        """The frames before the query with the expert's label as their action (DAgger's relabelling),
        then the expert's frames: the whole episode as a demo. Needs `run_episode(..., label_prefix=True)`."""
        prefix = [f for f in self.frames if not bool(f[INTERVENTION][0])]
        if any(EXPERT_LABEL not in f for f in prefix):
            raise ValueError(
                "the episode's policy frames carry no expert label: run it with label_prefix=True"
            )
        return [{**f, ACTION: f[EXPERT_LABEL]} for f in prefix] + self.expert_frames


@dataclass
class Devices:
    """What an episode runs on: a LeRobot `Robot` and `Teleoperator` (the expert; sim: `record.sim_devices`),
    episode control (`start(seed)`, `over(expert_acting)`, `succeeded()`, `max_steps()`), the frame layout
    (`SimFrames` / `RobotFrames`), the task string, the pace and the live view."""

    robot: object
    teleop: object
    episodes: object
    frames: object
    task: str
    fps: int | None = None  # pace the loop (real hardware); None runs as fast as the sim allows
    live: object = None  # a `live_view.LiveView` (--display_data): frames, u, thresholds and the query

    def disconnect(self) -> None:
        self.robot.disconnect()
        self.teleop.disconnect()


def sim_devices(
    env_cfg: EnvConfig, task: str, expert: Expert | None = None, live=None, recovery_steps: int = 0
) -> Devices:
    """A SAFARI sim as a robot, its scripted expert as the teleoperator (who may act `recovery_steps` past
    the task's horizon after a takeover)."""
    robot, teleop, episodes = make_sim_devices(env_cfg, expert, recovery_steps)
    return Devices(robot, teleop, episodes, SimFrames(env_cfg), task, live=live)


class DevicesEpisode:
    """A LeRobot Robot (a sim or hardware) and its episode control as an episode of `lockstep_rollouts`: its
    observations are dataset frames (`frames.frame`), an action goes out as the robot's action dict, paced at
    `fps`, and the episode is over when its control says so (a takeover may run `recovery_steps` past the
    horizon)."""

    def __init__(self, devices: "Devices"):
        self.devices = devices
        self.expert_acting = False
        self._started = 0.0

    @property
    def max_steps(self) -> int:
        episodes = self.devices.episodes
        return episodes.max_steps() + getattr(episodes, "recovery_steps", 0)

    def observe(self) -> dict:
        self._started = time.perf_counter()
        return self.devices.frames.frame(self.devices.robot.get_observation())

    def reset(self, seed: int) -> dict:
        self.devices.episodes.start(seed)
        self.expert_acting = False
        return self.observe()

    def step(self, action: np.ndarray) -> tuple[dict | None, bool, bool]:
        d = self.devices
        d.robot.send_action(action_dict(action, d.frames.action_names))
        if d.episodes.over(self.expert_acting):
            return None, True, d.episodes.succeeded()
        if d.fps is not None:
            time.sleep(max(0.0, 1.0 / d.fps - (time.perf_counter() - self._started)))
        return self.observe(), False, False


def run_episode(
    devices: Devices,
    gate: Gate,
    seed: int,
    actor: Actor | None = None,
    judge: Judge | None = None,
    expert_noise_std: float = 0.0,
    on_query: Callable[[Query], None] | None = None,
    stop_at_query: bool = False,
    label_prefix: bool = False,
) -> EpisodeRecord:
    """Run one episode: the actor acts until the gate fires, then the teleoperator (the expert) acts from the
    current state until the episode is over.

    Args:
        devices: robot, expert, episode control, frame layout, task, pace and live view (`Devices`).
        expert_noise_std: DART: the executed expert action is label + N(0, std^2), clipped to [-1, 1];
            the stored label is the clean one.
        stop_at_query: end the episode when the gate fires, before the expert acts (the frames are the
            policy's; the demo is recorded separately, e.g. from the episode's start).
        label_prefix: also ask the expert for its action at every state the policy acts in (kept in memory
            as `EXPERT_LABEL`, for `EpisodeRecord.relabeled_demo`); needs an expert that can label states it
            does not control (the sims' scripted experts).
    """
    teleop, episodes, frames, task, live = (
        devices.teleop,
        devices.episodes,
        devices.frames,
        devices.task,
        devices.live,
    )
    if actor is None and not isinstance(gate, ZeroGate):
        raise ValueError(f"the {gate.name!r} gate lets a policy act first: pass an actor")
    if gate.needs_judge and judge is None:
        raise ValueError(f"the {gate.name!r} gate needs a judge (a calibrated SAFARI policy)")
    max_steps = episodes.max_steps()
    gate.reset(np.random.default_rng([seed, 1]), max_steps)
    noise_rng = np.random.default_rng(seed)
    for part in (actor, judge):
        if part is not None:
            part.reset()
    with_seed = EPISODE_SEED in frames.features
    record = EpisodeRecord(seed, [], False, None)
    cameras = [k for k, ft in frames.features.items() if ft.get("dtype") in ("image", "video")]
    failure_threshold = (
        judge.policy.failure_threshold if judge is not None and judge.policy.is_calibrated else None
    )
    if live is not None:
        live.start_episode(seed)

    def expert_action() -> np.ndarray:
        return action_vector(teleop.get_action(), frames.action_names)

    def store(frame: dict, label: np.ndarray, u: float) -> None:
        frame[ACTION] = label
        frame[INTERVENTION] = np.array([record.query is not None], dtype=bool)
        frame[UNCERTAINTY] = np.array([u], dtype=np.float32)
        if with_seed:
            frame[EPISODE_SEED] = np.array([seed], dtype=np.int64)
        frame["task"] = task
        record.frames.append(frame)

    episode = DevicesEpisode(devices)

    def act(observations: list[dict], step: int, running: np.ndarray):
        """One step of the record loop: the actor, the judge's u, the gate; the expert once it has taken over."""
        frame = observations[0]
        if step >= max_steps and record.query is None:
            return None, np.array([True])  # the policy alone ran to the task's horizon
        # The actor first: a judge sharing its policy reuses the frame's state (and the hybrid action's u).
        policy_action = actor.action(frame) if actor is not None and record.query is None else None
        u = judge.uncertainty(frame) if judge is not None else float("nan")
        if record.query is None:
            if label_prefix:
                frame[EXPERT_LABEL] = np.asarray(expert_action(), dtype=np.float32)
            ctx = StepContext(step, u, policy_action, expert_action)
            if gate.needs_ensemble:
                ctx.disagreement = judge.disagreement(frame)
            if gate(ctx):
                record.query = Query(step, u, gate.threshold)
                episode.expert_acting = True
                if on_query is not None:
                    on_query(record.query)
                if live is not None:
                    live.log_event(
                        step,
                        f"query ({gate.name} gate, u {u:.4g}, threshold {gate.threshold:.4g}): expert takes over",
                    )
                if stop_at_query:  # the hand-over frame: the state where it asked, the action it proposed
                    store(frame, np.asarray(policy_action, dtype=np.float32), u)
                    return None, np.array([True])
        if record.query is not None:
            label = expert_action()
            executed = label
            if expert_noise_std > 0:
                noisy = label + noise_rng.normal(0.0, expert_noise_std, label.shape)
                executed = np.clip(noisy, -1.0, 1.0).astype(np.float32)
        else:
            label = executed = np.asarray(policy_action, dtype=np.float32)
        if not np.all(np.isfinite(executed)):
            raise FloatingPointError(
                f"refusing to send a non-finite action {executed} (step {step}, seed {seed})"
            )
        store(frame, label, u)
        if live is not None:
            live.log_step(
                step,
                u,
                gate.threshold,
                failure_threshold,
                {k: frame[k] for k in cameras},
                record.query is not None,
            )
        return np.asarray(executed)[None], None

    # after a takeover the expert may act past the horizon (the sims' recovery_steps; 0 elsewhere)
    lockstep_rollouts([episode], [seed], act, max_steps=episode.max_steps)
    record.success = episodes.succeeded()
    if live is not None:
        live.log_event(record.length - 1, "solved" if record.success else "not solved")
    return record


def write_episode(recorder: DurableRecorder, frames: Iterable[dict], keys: Iterable[str]) -> None:
    """Add the frames (only the recorder's features and the task) and commit them as one episode."""
    keys = [*keys, "task"]
    for frame in frames:
        recorder.add_frame({k: frame[k] for k in keys})
    recorder.save_episode()


@dataclass
class RecordedEpisode:
    seed: int
    success: bool
    length: int
    saved: bool


@dataclass
class RecordSummary:
    episodes: list[RecordedEpisode] = field(default_factory=list)

    @property
    def saved(self) -> int:
        return sum(e.saved for e in self.episodes)

    @property
    def expert_success_rate(self) -> float:
        return float(np.mean([e.success for e in self.episodes])) if self.episodes else float("nan")


def record_expert_episodes(
    env_cfg: EnvConfig,
    recorder: DurableRecorder | LeRobotDataset,
    expert: Expert,
    num_episodes: int,
    seeds: Iterable[int],
    task: str,
    mode: str = "passive",
    dart_noise_std: float = 0.1,
    keep_failures: bool = False,
    live=None,
    durable: bool = True,
) -> RecordSummary:
    """Record `num_episodes` expert episodes (the `zero` gate: the expert acts from step 0), one seed each.

    The stored action is always the clean expert action; with `mode="dart"` the executed one is noisy.
    Failed expert episodes are discarded unless `keep_failures`, and the next seed is tried. Seeds in
    `TEST_SEEDS` and `SECOND_TEST_SEEDS` are refused. A LeRobotDataset is committed episode by episode (`DurableRecorder`) unless
    `durable=False`: then its episodes are saved as LeRobot saves them, for the caller to `finalize()` once
    (throw-away datasets, e.g. the quickstart's: a commit costs ~0.8 s, mostly reloading the metadata).
    """
    if mode not in RECORD_MODES:
        raise ValueError(f"mode must be one of {RECORD_MODES}, got {mode!r}")
    if isinstance(recorder, LeRobotDataset) and durable:
        recorder = DurableRecorder(recorder)
    devices = sim_devices(env_cfg, task, expert, live)
    meta = recorder.dataset.meta if isinstance(recorder, DurableRecorder) else recorder.meta
    keys = [k for k in devices.frames.features if k in meta.features]
    summary = RecordSummary()
    seeds = iter(seeds)
    try:
        with tqdm(total=num_episodes, desc=f"recording ({mode})", unit="episode") as bar:
            while summary.saved < num_episodes:
                seed = next(seeds)
                if is_test_seed(seed):
                    raise ValueError(
                        f"seed {seed} is reserved for testing ({TEST_SEEDS}, {SECOND_TEST_SEEDS}); choose --seed "
                        "outside them"
                    )
                noise = dart_noise_std if mode == "dart" else 0.0
                episode = run_episode(devices, ZeroGate(), seed, expert_noise_std=noise)
                keep = episode.success or keep_failures
                if keep:
                    write_episode(recorder, episode.frames, keys)
                    bar.update(1)
                else:
                    logging.info("expert failed on seed %d; episode discarded", seed)
                summary.episodes.append(RecordedEpisode(seed, episode.success, episode.length, keep))
    finally:
        devices.disconnect()
    return summary
