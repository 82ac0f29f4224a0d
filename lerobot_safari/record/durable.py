"""Durable recording: every saved episode is complete on disk at once, and a crash rolls back cleanly.

LeRobot v3 keeps its parquet writers open until `finalize()`, so a killed process would leave the files of
the whole session unreadable. `DurableRecorder` therefore commits every saved episode: it finalizes (each
episode lands in files of its own), records the committed file list in `meta/safari_commit.json`, and
resumes the dataset for the next episode. A crash, Ctrl-C or SIGKILL loses only the episode in progress; if
it struck while an episode was being committed, `recover_dataset` (run by `--resume`) rolls the dataset back
to the last commit.
"""

import contextlib
import json
import logging
import os
import shutil
import signal
import threading
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset

from lerobot_safari.record.features import EPISODE_SEED, record_features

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


PENDING_TARGET = "target.json"  # in PENDING_DIR: the episode count the commit in progress will reach
CREATING_SUFFIX = ".creating"  # a dataset being created lives here until it is complete


def write_commit(root: Path, total_episodes: int | None = None) -> None:
    """Atomically record the dataset's current (complete) files, and their episode count, as the last commit."""
    tmp = root / (COMMIT_FILE + ".tmp")
    tmp.write_text(json.dumps({"files": dataset_files(root), "total_episodes": total_episodes}))
    os.replace(tmp, root / COMMIT_FILE)


def committed_episodes(root) -> int:
    """Episodes in a dataset's last commit (0 before the first), read without opening the dataset."""
    commit = Path(root) / COMMIT_FILE
    if not commit.exists():
        return 0
    return sum(f.startswith("meta/episodes/") for f in json.loads(commit.read_text())["files"])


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
    commit = json.loads((root / COMMIT_FILE).read_text())
    target = pending / PENDING_TARGET
    if not target.exists():
        shutil.rmtree(pending)  # killed while preparing the commit: nothing of the episode was written yet
        return True
    if commit.get("total_episodes") == json.loads(target.read_text())["total_episodes"]:
        shutil.rmtree(pending)  # killed after the commit was written: the episode is complete, keep it
        return True
    committed = set(commit["files"])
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


@contextlib.contextmanager
def deferred_sigint():
    """Hold SIGINT (Ctrl-C) until the block ends, then raise KeyboardInterrupt; main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


class DurableRecorder:
    """A writable LeRobotDataset whose finished episodes are on disk, complete, as soon as they are saved."""

    def __init__(self, dataset: LeRobotDataset):
        self.dataset = dataset
        self.repo_id, self.root = dataset.repo_id, Path(dataset.root)
        if not (self.root / COMMIT_FILE).exists():
            write_commit(self.root, self.num_episodes)

    @classmethod
    def create(
        cls,
        repo_id: str,
        root,
        env_cfg=None,
        use_videos: bool = False,
        *,
        features: dict | None = None,
        fps: int | None = None,
        robot_type: str | None = None,
    ) -> "DurableRecorder":
        """A new dataset at `root` with the features of a SAFARI sim (`env_cfg`) or explicit `features`."""
        if features is None:
            features = record_features(env_cfg, use_videos)
        # Created under a temporary name and renamed when complete: a crash during creation leaves no
        # half-made dataset at `root` (which --resume could not open), only a stale temporary folder.
        root = Path(root)
        if root.exists():
            raise FileExistsError(f"{root} already exists: resume it or choose another root")
        tmp = root.with_name(root.name + CREATING_SUFFIX)
        if tmp.exists():
            shutil.rmtree(tmp)
        dataset = LeRobotDataset.create(
            repo_id=repo_id,
            fps=fps or env_cfg.fps,
            features=features,
            root=tmp,
            robot_type=robot_type or env_cfg.type,
            use_videos=use_videos,
        )
        write_commit(tmp, 0)
        dataset.finalize()
        os.replace(tmp, root)
        return cls(LeRobotDataset.resume(repo_id, root=root))

    @classmethod
    def resume(cls, repo_id: str, root, env_cfg=None, *, features: dict | None = None) -> "DurableRecorder":
        """Reopen a dataset for appending, after rolling back an interrupted commit; its features must have
        the shapes of `features` (default: those of the sim `env_cfg`)."""
        recover_dataset(root)
        dataset = LeRobotDataset.resume(repo_id, root=root)
        if features is None:
            features = record_features(env_cfg, use_videos=False)
        for key, spec in features.items():
            have = dataset.meta.features.get(key)
            if have is None or tuple(have["shape"]) != tuple(spec["shape"]):
                dataset.finalize()
                what = f"env type {env_cfg.type!r}" if env_cfg is not None else "this recording"
                raise ValueError(
                    f"cannot resume {root}: feature '{key}' is {have} in the dataset, expected shape "
                    f"{spec['shape']} for {what}"
                )
        return cls(dataset)

    @classmethod
    def open(cls, repo_id: str, root, env_cfg=None, use_videos: bool = False, **create) -> "DurableRecorder":
        """The dataset at `root` reopened for appending when it exists (`resume`), else a new one (`create`,
        with its keyword arguments: features, fps, robot_type)."""
        if Path(root).exists():
            return cls.resume(repo_id, root, env_cfg, features=create.get("features"))
        return cls.create(repo_id, root, env_cfg, use_videos, **create)

    @property
    def num_episodes(self) -> int:
        return self.dataset.meta.total_episodes

    def recorded_seeds(self) -> list[int]:
        """Seeds of the episodes already in the dataset (read back from disk)."""
        if self.num_episodes == 0 or EPISODE_SEED not in self.dataset.meta.features:
            return []
        reader = LeRobotDataset(self.repo_id, root=self.root)
        return sorted({int(s) for s in np.asarray(reader.hf_dataset[EPISODE_SEED]).ravel()})

    def add_frame(self, frame: dict) -> None:
        self.dataset.add_frame(frame)

    def discard_episode(self) -> None:
        self.dataset.clear_episode_buffer()

    def save_episode(self) -> None:
        """Save the buffered episode and commit it (finalize, record the files, reopen for the next one).
        Ctrl-C during the commit is deferred until it is complete (an interrupt inside LeRobot's writers
        or the datasets cache locks could otherwise leave them unusable for the clean-up)."""
        with deferred_sigint():
            self._save_and_commit()

    def _save_and_commit(self) -> None:
        pending = self.root / PENDING_DIR
        if pending.exists():
            shutil.rmtree(pending)
        pending.mkdir()
        for rel in ROLLBACK_FILES:
            if (self.root / rel).exists():
                shutil.copyfile(self.root / rel, pending / Path(rel).name)
        target = self.num_episodes + 1
        tmp = pending / (
            PENDING_TARGET + ".tmp"
        )  # written last and atomically: the rollback copy is complete
        tmp.write_text(json.dumps({"total_episodes": target}))
        os.replace(tmp, pending / PENDING_TARGET)
        self.dataset.save_episode()
        self.dataset.finalize()
        write_commit(self.root, target)
        shutil.rmtree(pending)
        self.dataset = LeRobotDataset.resume(self.repo_id, root=self.root)

    def close(self) -> None:
        """Drop an unfinished episode and close the files. Also after an interrupt inside LeRobot's
        save_episode, which leaves the episode buffer half-emptied (no "size"): that episode was not
        committed, so it is dropped too (a later resume rolls back any of its files)."""
        writer = self.dataset.writer
        buffer = writer.episode_buffer if writer is not None else None
        if buffer is not None and buffer.get("size", 1) > 0:
            self.dataset.clear_episode_buffer()
        self.dataset.finalize()
