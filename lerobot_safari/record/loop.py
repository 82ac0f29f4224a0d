"""The record loop: expert episodes from a SAFARI sim written to a LeRobotDataset v3.

Each finished episode is saved (`save_episode`) before the next one starts, so an interruption loses only
the episode in progress; `finalize()` runs on every exit path.
"""

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
from lerobot.datasets import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION
from tqdm import tqdm

from lerobot_safari.envs.configs import TEST_SEEDS
from lerobot_safari.envs.factory import make_safari_env, observation_to_frame

Expert = Callable[[np.ndarray], np.ndarray]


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


def expert_state_key(env_cfg: EnvConfig) -> str:
    """The raw env key the scripted expert reads (the state vector)."""
    return "agent_pos" if "agent_pos" in env_cfg.features else next(iter(env_cfg.features))


def record_expert_episodes(
    env_cfg: EnvConfig,
    dataset: LeRobotDataset,
    expert: Expert,
    num_episodes: int,
    seeds: Iterable[int],
    task: str,
    keep_failures: bool = False,
) -> RecordSummary:
    """Record `num_episodes` expert episodes, one seed each, into an open (writable) dataset.

    Failed expert episodes are discarded unless `keep_failures`, and the next seed is tried. Seeds in
    `TEST_SEEDS` are refused.
    """
    env = make_safari_env(env_cfg)
    state_key = expert_state_key(env_cfg)
    summary = RecordSummary()
    seeds = iter(seeds)
    try:
        with tqdm(total=num_episodes, desc="recording", unit="episode") as bar:
            while summary.saved < num_episodes:
                seed = next(seeds)
                if seed in TEST_SEEDS:
                    raise ValueError(
                        f"seed {seed} is reserved for testing ({TEST_SEEDS}); choose --seed outside it"
                    )
                observation, info = env.reset(seed=seed)
                if hasattr(expert, "reset"):
                    expert.reset()
                done, length = False, 0
                while not done:
                    action = expert(observation[state_key])
                    frame = observation_to_frame(env_cfg, observation)
                    frame[ACTION] = np.asarray(action, dtype=np.float32)
                    frame["task"] = task
                    dataset.add_frame(frame)
                    observation, _, terminated, truncated, info = env.step(action)
                    length += 1
                    done = terminated or truncated
                success = bool(info["is_success"])
                keep = success or keep_failures
                if keep:
                    dataset.save_episode()
                    bar.update(1)
                else:
                    dataset.clear_episode_buffer()
                    logging.info("expert failed on seed %d; episode discarded", seed)
                summary.episodes.append(RecordedEpisode(seed, success, length, keep))
    finally:
        env.close()
    return summary
