"""Batched evaluation of a SAFARI policy on a SAFARI sim, with per-step uncertainty and failure prediction.

lerobot-eval reports success; this loop also records u(s_t) at every step and the first step at which the
policy predicted a failure, and can stop an episode there (the paper's safety stop).
"""

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import preprocess_observation
from lerobot.utils.constants import OBS_IMAGE
from tqdm import trange

from lerobot_safari.calibration import conformal_threshold
from lerobot_safari.envs.factory import check_observation, env_success, make_env
from lerobot_safari.modeling_safari import SafariPolicy
from lerobot_safari.quiet import in_worker


@dataclass
class EpisodeResult:
    seed: int
    success: bool
    length: int
    # First step at which u crossed the failure threshold (None: never, or the policy is uncalibrated).
    failure_step: int | None
    stopped: bool
    uncertainty: list[float] = field(default_factory=list)
    # SAFARI states s_t (normalized) of every step, kept only with `rollout_policy(record_states=True)`.
    states: list[list[float]] | None = None
    # Every score of every step, where the policy exposes them (`last_scores`: a guard of score "learned").
    scores: dict[str, list[float]] | None = None

    def to_dict(self) -> dict:
        out = asdict(self)
        for key in ("states", "scores"):
            if out[key] is None:
                out.pop(key)
        return out


def record_scores(result: EpisodeResult, scores: dict | None, row: int) -> None:
    """Append row `row` of a policy's `last_scores` (name -> (B,)) to the episode's score traces."""
    if scores is None:
        return
    if result.scores is None:
        result.scores = {name: [] for name in scores}
    for name, value in scores.items():
        result.scores[name].append(float(value[row]))


@dataclass
class Outcome:
    """How one episode of a rollout ended: solved (at its last step) and steps taken."""

    success: bool = False
    length: int = 0


class GymEpisode:
    """A gym env as a rollout's episode: `reset(seed)` -> observation, `step(action)` -> (observation, over,
    solved), success read as lerobot-eval reads it (`info["is_success"]`, `envs.factory.env_success`), each
    observation checked against the env config's features (`envs.factory.check_observation`)."""

    def __init__(self, env, env_cfg: EnvConfig):
        self.env, self.env_cfg = env, env_cfg
        self.max_steps = env.get_wrapper_attr("_max_episode_steps")  # what lerobot-eval reads

    def reset(self, seed: int) -> dict:
        observation, info = self.env.reset(seed=seed)
        env_success(self.env_cfg.type, info)
        return check_observation(self.env_cfg, observation)

    def step(self, action: np.ndarray) -> tuple[dict, bool, bool]:
        observation, _, terminated, truncated, info = self.env.step(action)
        check_observation(self.env_cfg, observation)
        return observation, bool(terminated or truncated), env_success(self.env_cfg.type, info)


def lerobot_batch(observations: list[dict]) -> dict:
    """Raw gym observations of lock-step envs as LeRobot's batch (`preprocess_observation`: agent_pos ->
    observation.state, pixels -> observation.image, ...), as lerobot-eval feeds a policy."""
    return preprocess_observation({k: np.stack([obs[k] for obs in observations]) for k in observations[0]})


def lockstep_rollouts(
    episodes: list,
    seeds: list[int],
    act: Callable[[list, int, np.ndarray], tuple[np.ndarray, np.ndarray | None]],
    progress: bool = False,
    max_steps: int | None = None,
) -> list[Outcome]:
    """The one rollout loop: evaluation, calibration, recording and the studies run their episodes through it.

    One episode per seed, all in lock-step. `episodes`: `GymEpisode`s (a batch of sims) or one
    `record.loop.DevicesEpisode` (a LeRobot Robot and Teleoperator, sim or hardware). Each step
    `act(observations, step, running)` gets every episode's current observation, the step and which episodes
    still run (B,) bool, and returns the actions (B, A) to send and, optionally, (B,) bool: the episodes to end
    now, before acting (a stop, a hand-over that ends the episode). Each running episode then steps; it ends
    when it reports itself over, or after `max_steps` (default: the first episode's `max_steps`).
    """
    observations = [episode.reset(seed) for episode, seed in zip(episodes, seeds, strict=True)]
    outcomes = [Outcome() for _ in seeds]
    running = np.ones(len(seeds), dtype=bool)
    max_steps = episodes[0].max_steps if max_steps is None else max_steps
    for step in trange(max_steps, desc="evaluating", leave=False, disable=not progress or in_worker()):
        action, halted = act(observations, step, running.copy())
        for i in np.flatnonzero(running):
            if halted is not None and halted[i]:
                running[i] = False
                continue
            if not np.all(np.isfinite(action[i])):
                raise FloatingPointError(
                    f"refusing to send a non-finite action {action[i]} (step {step}, seed {seeds[i]})"
                )
            observation, over, outcomes[i].success = episodes[i].step(action[i])
            observations[i] = observation if observation is not None else observations[i]
            outcomes[i].length = step + 1
            if over:
                running[i] = False
        if not running.any():
            break
    return outcomes


@torch.no_grad()
def rollout_policy(
    policy: SafariPolicy,
    preprocessor,
    postprocessor,
    env_cfg: EnvConfig,
    seeds: list[int],
    stop_on_failure: bool = False,
    progress: bool = True,
    env_wrapper=None,
    record_states: bool = False,
    live=None,
    beta: float | None = None,
) -> list[EpisodeResult]:
    """Run one episode per seed of a SAFARI policy or a guard (`lockstep_rollouts`), recording u every step and
    the first step a failure was predicted.

    Args:
        stop_on_failure: end an episode (as a failure) at the first step where a failure is predicted.
            Needs a calibrated policy.
        env_wrapper: optional callable env -> wrapped env (e.g. `envs.faults.FaultInjection`).
        record_states: keep the normalized SAFARI state of every step (to recompute u offline, e.g. for
            other imagination horizons).
        live: a `live_view.LiveView`: per episode (timeline `episode` = index in `seeds`) the camera frames,
            u, the thresholds and failure / stop events.
        beta: a SAFARI policy's eq. (1) weight for these rollouts (0 = its BC head); None: its config's.
    """
    acting = {"stop": stop_on_failure} if beta is None else {"stop": stop_on_failure, "beta": beta}
    if stop_on_failure:
        policy.require_calibration("stop on predicted failures")
    results = [
        EpisodeResult(seed, False, 0, None, False, states=[] if record_states else None) for seed in seeds
    ]

    def act(observations: list[dict], step: int, running: np.ndarray):
        observation = lerobot_batch(observations)
        batch = preprocessor(observation)
        action = postprocessor(policy.select_action(batch, **acting)).numpy()  # (B, A)
        uncertainty = policy.last_uncertainty.cpu().numpy()  # (B,)
        scores = getattr(policy, "last_scores", None)
        states = policy.policy_state(batch).cpu().numpy() if record_states else None  # (B, state_dim)
        failed = policy.failure_predicted.cpu().numpy() if policy.is_calibrated else np.zeros_like(running)
        for i in np.flatnonzero(running):
            result = results[i]
            result.uncertainty.append(float(uncertainty[i]))
            record_scores(result, scores, i)
            if live is not None:
                log_live(live, policy, i, seeds[i], step, float(uncertainty[i]), observation, i)
            if record_states:
                result.states.append(states[i].tolist())
            if failed[i] and result.failure_step is None:
                result.failure_step = step
                if live is not None:
                    live.log_event(
                        step, "failure predicted" + (": stop (safe action)" if stop_on_failure else "")
                    )
            result.stopped = bool(stop_on_failure and failed[i])
        return action, (failed.astype(bool) if stop_on_failure else None)

    envs = [make_env(env_cfg) for _ in seeds]
    if env_wrapper is not None:
        envs = [env_wrapper(env) for env in envs]
    policy.reset()
    try:
        outcomes = lockstep_rollouts([GymEpisode(env, env_cfg) for env in envs], seeds, act, progress)
    finally:
        for env in envs:
            env.close()
    for result, outcome in zip(results, outcomes, strict=True):
        result.success, result.length = outcome.success, outcome.length
    return results


def validation_rollouts(
    policy, preprocessor, postprocessor, env_cfg: EnvConfig, seeds: list[int], beta: float | None = None
) -> list[EpisodeResult]:
    """The policy's (a SAFARI policy or a guard) rollouts on validation `seeds`, run to their end with no stop, the
    planner and any stochastic actor seeded by the first seed: what a stop level is calibrated on."""
    torch.manual_seed(seeds[0])
    return rollout_policy(policy, preprocessor, postprocessor, env_cfg, seeds, progress=False, beta=beta)


def validation_stop_threshold(results: list[EpisodeResult], alpha: float) -> tuple[float, int]:
    """(conformal stop threshold, successful episodes) of validation rollouts: `calibration.conformal_threshold`
    of the successes' episode-max u (inf when they are too few)."""
    solved = [max(r.uncertainty) for r in results if r.success and r.uncertainty]
    return conformal_threshold(solved, alpha), len(solved)


def log_live(
    live, policy: SafariPolicy, index: int, seed: int, step: int, u: float, observation: dict, row: int
) -> None:
    """One step of episode `index` in the live view: its camera frame (row `row` of the LeRobot-mapped batch),
    u and the levels."""
    live.episode, live.seed = index, seed
    query = policy.query_threshold if policy.is_calibrated else None
    failure = policy.failure_threshold if policy.is_calibrated else None
    frame = observation.get(OBS_IMAGE)
    images = {"pixels": frame[row].cpu().numpy()} if frame is not None else {}
    live.log_step(step, u, query, failure, images)


def failure_prediction_scores(results: list[EpisodeResult]) -> dict[str, float]:
    """Precision, recall and F1 of "a failure was predicted" against "the episode failed"."""
    predicted = np.array([r.failure_step is not None for r in results])
    failed = np.array([not r.success for r in results])
    tp = float(np.sum(predicted & failed))
    precision = tp / predicted.sum() if predicted.any() else float("nan")
    recall = tp / failed.sum() if failed.any() else float("nan")
    f1 = 2 * tp / (predicted.sum() + failed.sum()) if (predicted.any() or failed.any()) else float("nan")
    steps = [r.failure_step for r in results if r.failure_step is not None and not r.success]
    return {
        "predicted_failures": int(predicted.sum()),
        "failures": int(failed.sum()),
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "median_steps_to_predict": float(np.median(steps)) if steps else float("nan"),
    }
