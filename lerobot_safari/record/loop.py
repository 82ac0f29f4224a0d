"""The record loop: expert episodes from a SAFARI sim written to a LeRobotDataset v3.

Modes are policies of *how the expert acts*: `passive` executes the expert's action; `dart` (Laskey et al.
2017) executes the expert's action plus Gaussian noise and stores the clean expert action as the label.

Durability: LeRobot v3 keeps its parquet writers open until `finalize()`, so a killed process would leave
the files of the whole session unreadable. `DurableRecorder` therefore commits every saved episode: it
finalizes (each episode lands in files of its own), records the committed file list in
`meta/safari_commit.json`, and resumes the dataset for the next episode. A crash, Ctrl-C or SIGKILL loses only
the episode in progress; if it struck while an episode was being committed, `recover_dataset` (run by
`--resume`) rolls the dataset back to the last commit.
"""

import json
import logging
import os
import shutil
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION
from tqdm import tqdm

from lerobot_safari.envs.configs import TEST_SEEDS
from lerobot_safari.envs.factory import dataset_features, make_safari_env, observation_to_frame

Expert = Callable[[np.ndarray], np.ndarray]
EPISODE_SEED = "episode_seed"  # per-frame int64: the env seed of the episode (not a policy input)
RECORD_MODES = ("passive", "dart")


def record_features(env_cfg: EnvConfig, use_videos: bool = False) -> dict[str, dict]:
    """The env's dataset features plus the episode seed."""
    return {
        **dataset_features(env_cfg, use_videos),
        EPISODE_SEED: {"dtype": "int64", "shape": (1,), "names": None},
    }


COMMIT_FILE = "meta/safari_commit.json"
PENDING_DIR = ".safari_pending"  # info.json and stats.json of the last commit while the next one is written
ROLLBACK_FILES = ("meta/info.json", "meta/stats.json", "meta/tasks.parquet")


def dataset_files(root: Path) -> list[str]:
    """Parquet and video files of a dataset, relative to its root."""
    return sorted(
        str(p.relative_to(root))
        for sub in ("data", "meta/episodes", "videos")
        for p in (root / sub).rglob("*")
        if p.is_file()
    )


def write_commit(root: Path) -> None:
    """Atomically record the dataset's current (complete) files as the last commit."""
    tmp = root / (COMMIT_FILE + ".tmp")
    tmp.write_text(json.dumps({"files": dataset_files(root)}))
    os.replace(tmp, root / COMMIT_FILE)


def recover_dataset(root) -> bool:
    """Roll a dataset back to its last commit after a crash during a commit; True if anything was undone.

    Removes files written after the commit and restores info.json / stats.json; also drops the image
    files of an episode that was never saved.
    """
    root = Path(root)
    changed = False
    if (root / "images").exists():
        shutil.rmtree(root / "images")
        changed = True
    pending = root / PENDING_DIR
    if not pending.exists():
        return changed
    committed = set(json.loads((root / COMMIT_FILE).read_text())["files"])
    for rel in dataset_files(root):
        if rel not in committed:
            (root / rel).unlink()
    for rel in ROLLBACK_FILES:
        saved = pending / Path(rel).name
        if saved.exists():
            shutil.copyfile(saved, root / rel)
        elif (root / rel).exists():
            (root / rel).unlink()
    shutil.rmtree(pending)
    logging.warning("rolled %s back to its last committed episode", root)
    return True


class DurableRecorder:
    """A writable LeRobotDataset whose finished episodes are on disk, complete, as soon as they are saved."""

    def __init__(self, dataset: LeRobotDataset):
        self.dataset = dataset
        self.repo_id, self.root = dataset.repo_id, Path(dataset.root)
        if not (self.root / COMMIT_FILE).exists():
            write_commit(self.root)

    @classmethod
    def create(cls, repo_id: str, root, env_cfg: EnvConfig, use_videos: bool = False) -> "DurableRecorder":
        dataset = LeRobotDataset.create(
            repo_id=repo_id,
            fps=env_cfg.fps,
            features=record_features(env_cfg, use_videos),
            root=root,
            robot_type=env_cfg.type,
            use_videos=use_videos,
        )
        return cls(dataset)

    @classmethod
    def resume(cls, repo_id: str, root, env_cfg: EnvConfig) -> "DurableRecorder":
        recover_dataset(root)
        dataset = LeRobotDataset.resume(repo_id, root=root)
        expected = record_features(env_cfg, use_videos=False)
        for key, spec in expected.items():
            have = dataset.meta.features.get(key)
            if have is None or tuple(have["shape"]) != tuple(spec["shape"]):
                dataset.finalize()
                raise ValueError(
                    f"cannot resume {root}: feature '{key}' is {have} in the dataset, expected shape "
                    f"{spec['shape']} for env type {env_cfg.type!r}"
                )
        return cls(dataset)

    @property
    def num_episodes(self) -> int:
        return self.dataset.meta.total_episodes

    def recorded_seeds(self) -> list[int]:
        """Seeds of the episodes already in the dataset (read back from disk)."""
        if self.num_episodes == 0:
            return []
        reader = LeRobotDataset(self.repo_id, root=self.root)
        return sorted({int(s) for s in np.asarray(reader.hf_dataset[EPISODE_SEED]).ravel()})

    def add_frame(self, frame: dict) -> None:
        self.dataset.add_frame(frame)

    def discard_episode(self) -> None:
        self.dataset.clear_episode_buffer()

    def save_episode(self) -> None:
        """Save the buffered episode and commit it (finalize, record the files, reopen for the next one)."""
        pending = self.root / PENDING_DIR
        pending.mkdir(exist_ok=True)
        for rel in ROLLBACK_FILES:
            if (self.root / rel).exists():
                shutil.copyfile(self.root / rel, pending / Path(rel).name)
        self.dataset.save_episode()
        self.dataset.finalize()
        write_commit(self.root)
        shutil.rmtree(pending)
        self.dataset = LeRobotDataset.resume(self.repo_id, root=self.root)

    def close(self) -> None:
        """Drop an unfinished episode and close the files."""
        if self.dataset.has_pending_frames():
            self.dataset.clear_episode_buffer()
        self.dataset.finalize()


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


def executed_action(expert_action: np.ndarray, mode: str, noise_std: float, rng: np.random.Generator):
    """The action sent to the robot: the expert's (passive) or the expert's plus N(0, noise_std^2) (DART)."""
    if mode == "passive":
        return expert_action
    if mode == "dart":
        noisy = expert_action + rng.normal(0.0, noise_std, expert_action.shape)
        return np.clip(noisy, -1.0, 1.0).astype(np.float32)
    raise ValueError(f"mode must be one of {RECORD_MODES}, got {mode!r}")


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
) -> RecordSummary:
    """Record `num_episodes` expert episodes, one seed each, into an open recorder (or writable dataset).

    The stored action is always the clean expert action; with `mode="dart"` the executed one is noisy.
    Failed expert episodes are discarded unless `keep_failures`, and the next seed is tried. Seeds in
    `TEST_SEEDS` are refused.
    """
    if mode not in RECORD_MODES:
        raise ValueError(f"mode must be one of {RECORD_MODES}, got {mode!r}")
    if isinstance(recorder, LeRobotDataset):
        recorder = DurableRecorder(recorder)
    env = make_safari_env(env_cfg)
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
                observation, info = env.reset(seed=seed)
                rng = np.random.default_rng(seed)
                expert.reset()
                done, length = False, 0
                while not done:
                    label = np.asarray(expert(env.unwrapped.expert_state()), dtype=np.float32)
                    frame = observation_to_frame(env_cfg, observation)
                    frame[ACTION] = label
                    frame[EPISODE_SEED] = np.array([seed], dtype=np.int64)
                    frame["task"] = task
                    recorder.add_frame(frame)
                    observation, _, terminated, truncated, info = env.step(
                        executed_action(label, mode, dart_noise_std, rng)
                    )
                    length += 1
                    done = terminated or truncated
                success = bool(info["is_success"])
                keep = success or keep_failures
                if keep:
                    recorder.save_episode()
                    bar.update(1)
                else:
                    recorder.discard_episode()
                    logging.info("expert failed on seed %d; episode discarded", seed)
                summary.episodes.append(RecordedEpisode(seed, success, length, keep))
    finally:
        env.close()
    return summary


def collect_random_frames(
    env_cfg: EnvConfig, num_frames: int, seed: int, episode_steps: int = 50, action_std: float = 0.5
) -> np.ndarray:
    """Camera frames (num_frames, 3, S, S) float32 in [0, 1] from random interaction: temporally smoothed
    Gaussian actions from fresh starts (the data the paper's frozen vision autoencoder was trained on)."""
    env = make_safari_env(env_cfg)
    rng = np.random.default_rng(seed)
    frames: list[np.ndarray] = []
    try:
        with tqdm(total=num_frames, desc="random interaction", unit="frame") as bar:
            while len(frames) < num_frames:
                observation, _ = env.reset(seed=int(rng.integers(2 * TEST_SEEDS.stop, 2**31 - 1)))
                action = np.zeros(4)
                for _ in range(episode_steps):
                    if "pixels" not in observation:
                        raise ValueError(f"env type {env_cfg.type!r} has no camera ('pixels') observation")
                    frames.append(observation["pixels"])
                    bar.update(1)
                    if len(frames) >= num_frames:
                        break
                    action = 0.7 * action + 0.3 * rng.normal(0.0, action_std * 2, 4)
                    observation, _, terminated, truncated, _ = env.step(
                        np.clip(action, -1, 1).astype(np.float32)
                    )
                    if terminated or truncated:
                        break
    finally:
        env.close()
    return np.stack(frames).transpose(0, 3, 1, 2).astype(np.float32) / 255.0
