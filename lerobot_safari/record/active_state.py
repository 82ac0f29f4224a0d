"""What the active phase writes and reads back: the per-episode log, the summary, the resumable state file, and
the line each episode prints."""

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_safari.record.durable import DurableRecorder
from lerobot_safari.record.features import INTERVENTION

STATE_FILE = "active_state.json"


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

    def report(self) -> dict:
        """What `summary.json` holds: the counts, the timings and the steps the robot asked at."""
        return {
            "demos_added": self.demos_added, "active_episodes": self.tries, "no_query_episodes": self.no_query,
            "failed_takeovers": self.failed_takeovers, "expert_frames": self.expert_frames,
            "labeled_frames": self.labeled_frames, "timings_s": self.timings,
            "query_steps": [e.query_step for e in self.episodes if e.query_step is not None],
        }  # fmt: skip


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
