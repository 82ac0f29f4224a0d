"""The record loop: who acts at each step — the policy, or the expert — and what is saved.

One episode (`run_episode`) on a LeRobot `Robot` with a LeRobot `Teleoperator` as the expert:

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
import torch
from lerobot.configs import FeatureType
from lerobot.datasets import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STR
from lerobot.utils.feature_utils import build_dataset_frame, hw_to_dataset_features
from tqdm import tqdm

from lerobot_safari.envs.configs import TEST_SEEDS
from lerobot_safari.envs.factory import dataset_features, observation_to_frame
from lerobot_safari.record.durable import (  # noqa: F401  (re-exported: the recording API in one place)
    EPISODE_SEED,
    DurableRecorder,
    recover_dataset,
)
from lerobot_safari.record.gates import Gate, StepContext, ZeroGate
from lerobot_safari.record.sim_devices import SIM_ACTION_NAMES, action_dict, action_vector, make_sim_devices

Expert = Callable[[np.ndarray], np.ndarray]
RECORD_MODES = ("passive", "dart")
INTERVENTION = "intervention"  # per-frame bool (1,): the expert acted (LeRobot's DAgger rollout column)
UNCERTAINTY = "uncertainty"  # per-frame float32 (1,): the judge's u(s_t)
# In memory only (never written): the expert's action at a state the policy acted in (`label_prefix`).
EXPERT_LABEL = "expert_label"


def record_features(env_cfg: EnvConfig, use_videos: bool = False) -> dict[str, dict]:
    """The env's dataset features plus the episode seed."""
    return {
        **dataset_features(env_cfg, use_videos),
        EPISODE_SEED: {"dtype": "int64", "shape": (1,), "names": None},
    }


def rollout_features(demo_features: dict[str, dict]) -> dict[str, dict]:
    """Features of the full active episodes: the demos' features plus who acted and u at every frame."""
    return {
        **demo_features,
        INTERVENTION: {"dtype": "bool", "shape": (1,), "names": None},
        UNCERTAINTY: {"dtype": "float32", "shape": (1,), "names": None},
    }


class SimFrames:
    """Dataset frames of a SAFARI sim robot: the raw env keys renamed by the env config's `features_map`."""

    def __init__(self, env_cfg: EnvConfig, use_videos: bool = False):
        self.features = record_features(env_cfg, use_videos)
        self.env_cfg = env_cfg
        self.action_names = SIM_ACTION_NAMES

    def frame(self, observation: dict) -> dict[str, np.ndarray]:
        return observation_to_frame(self.env_cfg, observation)


class RobotFrames:
    """Dataset frames of a LeRobot hardware robot, as lerobot-record writes them (one named float per joint
    in observation.state, one image feature per camera)."""

    def __init__(self, robot, use_videos: bool = True):
        self.features = {
            **hw_to_dataset_features(robot.action_features, ACTION, use_videos),
            **hw_to_dataset_features(robot.observation_features, OBS_STR, use_videos),
        }
        self.action_names = tuple(self.features[ACTION]["names"])

    def frame(self, observation: dict) -> dict[str, np.ndarray]:
        return build_dataset_frame(self.features, observation, prefix=OBS_STR)


def policy_batch(frame: dict[str, np.ndarray], input_features: dict) -> dict[str, torch.Tensor]:
    """The policy inputs of one dataset frame as a batch of one, as LeRobot's dataset would return them:
    vectors float32 (1, D), camera frames float32 (1, 3, H, W) in [0, 1]."""
    batch = {}
    for key, ft in input_features.items():
        if key not in frame:
            raise KeyError(f"the policy needs the input '{key}', the robot's frame has {sorted(frame)}")
        value = torch.as_tensor(np.asarray(frame[key]))
        if ft.type is FeatureType.VISUAL:
            value = value.permute(2, 0, 1).float() / 255.0 if value.dtype == torch.uint8 else value.float()
        batch[key] = value.float().unsqueeze(0)
    return batch


@dataclass
class Actor:
    """A LeRobot policy that acts, with its pre- and post-processor; actions come out in robot units."""

    policy: torch.nn.Module
    preprocessor: Callable
    postprocessor: Callable

    def reset(self) -> None:
        self.policy.reset()

    @torch.no_grad()
    def action(self, frame: dict) -> np.ndarray:
        batch = self.preprocessor(policy_batch(frame, self.policy.config.input_features))
        return self.postprocessor(self.policy.select_action(batch)).numpy()[0]  # (A,)


@dataclass
class Judge:
    """The SAFARI model that scores u(s_t) (and, with an ensemble, the members' disagreement)."""

    policy: torch.nn.Module  # a calibrated SafariPolicy
    preprocessor: Callable
    ensemble: list = field(default_factory=list)  # SafariPolicy members sharing the preprocessor

    def reset(self) -> None:
        self.policy.reset()

    @torch.no_grad()
    def uncertainty(self, frame: dict) -> float:
        batch = self.preprocessor(policy_batch(frame, self.policy.config.input_features))
        return float(self.policy.imagined_uncertainty(batch)[0])

    @torch.no_grad()
    def disagreement(self, frame: dict) -> float:
        if not self.ensemble:
            raise ValueError("the ensemble gate needs a judge with a policy ensemble")
        batch = self.preprocessor(policy_batch(frame, self.policy.config.input_features))
        return float(ensemble_disagreement(self.ensemble, batch)[0])


def ensemble_disagreement(members: list, batch: dict) -> torch.Tensor:
    """Variance of the members' normalized BC actions, averaged over action dims, (B,)."""
    actions = torch.stack([m.model.policy(m.policy_state(batch)) for m in members])  # (M, B, A)
    return actions.var(dim=0, unbiased=False).mean(dim=-1)  # (B,)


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


def run_episode(
    robot,
    teleop,
    episodes,
    gate: Gate,
    frames,
    seed: int,
    task: str,
    actor: Actor | None = None,
    judge: Judge | None = None,
    expert_noise_std: float = 0.0,
    fps: int | None = None,
    on_query: Callable[[Query], None] | None = None,
    live=None,
    stop_at_query: bool = False,
    label_prefix: bool = False,
) -> EpisodeRecord:
    """Run one episode: the actor acts until the gate fires, then the teleoperator (the expert) acts from the
    current state until the episode is over.

    Args:
        robot, teleop: LeRobot `Robot` and `Teleoperator` (sim: `record.sim_devices`).
        episodes: episode control: `start(seed)`, `over(expert_acting)`, `succeeded()`, `max_steps()`.
        frames: `SimFrames` / `RobotFrames`: observation -> dataset frame, action names.
        expert_noise_std: DART: the executed expert action is label + N(0, std^2), clipped to [-1, 1];
            the stored label is the clean one.
        fps: pace the loop (real hardware); None runs as fast as the sim allows.
        live: a `live_view.LiveView` (--display_data): frames, u, thresholds and the query, step by step.
        stop_at_query: end the episode when the gate fires, before the expert acts (the frames are the
            policy's; the demo is recorded separately, e.g. from the episode's start).
        label_prefix: also ask the expert for its action at every state the policy acts in (kept in memory
            as `EXPERT_LABEL`, for `EpisodeRecord.relabeled_demo`); needs an expert that can label states it
            does not control (the sims' scripted experts).
    """
    if actor is None and not isinstance(gate, ZeroGate):
        raise ValueError(f"the {gate.name!r} gate lets a policy act first: pass an actor")
    if gate.needs_judge and judge is None:
        raise ValueError(f"the {gate.name!r} gate needs a judge (a calibrated SAFARI policy)")
    episodes.start(seed)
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

    for step in range(max_steps):
        started = time.perf_counter()
        frame = frames.frame(robot.get_observation())
        u = judge.uncertainty(frame) if judge is not None else float("nan")
        if record.query is None:
            policy_action = actor.action(frame) if actor is not None else None
            if label_prefix:
                frame[EXPERT_LABEL] = np.asarray(expert_action(), dtype=np.float32)
            ctx = StepContext(step, u, policy_action, expert_action)
            if gate.needs_ensemble:
                ctx.disagreement = judge.disagreement(frame)
            if gate(ctx):
                record.query = Query(step, u, gate.threshold)
                if on_query is not None:
                    on_query(record.query)
                if live is not None:
                    live.log_event(
                        step,
                        f"query ({gate.name} gate, u {u:.4g}, threshold {gate.threshold:.4g}): expert takes over",
                    )
                if stop_at_query:  # the hand-over frame: the state where it asked, the action it proposed
                    store(frame, np.asarray(policy_action, dtype=np.float32), u)
                    break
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
        robot.send_action(action_dict(executed, frames.action_names))
        if episodes.over(record.query is not None):
            break
        if fps is not None:
            time.sleep(max(0.0, 1.0 / fps - (time.perf_counter() - started)))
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
) -> RecordSummary:
    """Record `num_episodes` expert episodes (the `zero` gate: the expert acts from step 0), one seed each.

    The stored action is always the clean expert action; with `mode="dart"` the executed one is noisy.
    Failed expert episodes are discarded unless `keep_failures`, and the next seed is tried. Seeds in
    `TEST_SEEDS` are refused.
    """
    if mode not in RECORD_MODES:
        raise ValueError(f"mode must be one of {RECORD_MODES}, got {mode!r}")
    if isinstance(recorder, LeRobotDataset):
        recorder = DurableRecorder(recorder)
    robot, teleop, episodes = make_sim_devices(env_cfg, expert)
    frames = SimFrames(env_cfg)
    keys = [k for k in frames.features if k in recorder.dataset.meta.features]
    summary = RecordSummary()
    seeds = iter(seeds)
    try:
        with tqdm(total=num_episodes, desc=f"recording ({mode})", unit="episode") as bar:
            while summary.saved < num_episodes:
                seed = next(seeds)
                if seed in TEST_SEEDS:
                    raise ValueError(
                        f"seed {seed} is reserved for testing ({TEST_SEEDS}); choose --seed outside it"
                    )
                noise = dart_noise_std if mode == "dart" else 0.0
                episode = run_episode(
                    robot, teleop, episodes, ZeroGate(), frames, seed, task, expert_noise_std=noise, live=live
                )
                keep = episode.success or keep_failures
                if keep:
                    write_episode(recorder, episode.frames, keys)
                    bar.update(1)
                else:
                    logging.info("expert failed on seed %d; episode discarded", seed)
                summary.episodes.append(RecordedEpisode(seed, episode.success, episode.length, keep))
    finally:
        robot.disconnect()
        teleop.disconnect()
    return summary
