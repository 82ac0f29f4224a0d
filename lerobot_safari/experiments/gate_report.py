"""Is the active gate's threshold right? A report read back from an active phase's folder."""

import json
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset

from lerobot_safari.experiments.stats import auroc
from lerobot_safari.record.features import UNCERTAINTY


def gate_report(output_dir: Path, repo_id: str) -> dict:
    """Is the gate's threshold right? From an active phase's folder (`episodes.jsonl` and the full episodes in
    `rollouts/`): for the episodes in which the gate never fired, the episode-max u (policy part) relative to
    the threshold, split by outcome, and its AUROC for failure. Failures far below the threshold that are
    well separated from successes (high AUROC) mean the gate asks too rarely: its threshold is too high."""
    output_dir = Path(output_dir)
    logs = [json.loads(line) for line in (output_dir / "episodes.jsonl").read_text().splitlines()]
    data = LeRobotDataset(f"{repo_id}_rollouts", root=output_dir / "rollouts").hf_dataset
    data = data.select_columns(["episode_index", UNCERTAINTY]).with_format("numpy")
    episodes, u = np.asarray(data["episode_index"]), np.asarray(data[UNCERTAINTY]).reshape(-1)
    thresholds = [log["threshold"] for log in logs if log["threshold"] is not None]
    threshold = float(np.median(thresholds)) if thresholds else float("nan")
    # The log line is written after its episode is committed: the first len(logs) rollouts have one each.
    quiet = [(float(u[episodes == e].max()) / threshold, log["success"]) for e, log in enumerate(logs)
             if log["query_step"] is None and (episodes == e).any()]  # fmt: skip
    ratio = {
        outcome: np.percentile([r for r, s in quiet if s == ok], [10, 50, 90]).round(3).tolist()
        for outcome, ok in (("solved", True), ("failed", False))
        if any(s == ok for _, s in quiet)
    }
    queried = [log for log in logs if log["query_step"] is not None]
    # What a lower threshold (c x today's) would do on these episodes: the share of the failures it would
    # have caught, of the solved ones it would have interrupted, and the median step of its first warning.
    failed_u = [u[episodes == e] for e, log in enumerate(logs)
                if log["query_step"] is None and not log["success"] and (episodes == e).any()]  # fmt: skip
    scales = {}
    for c in (0.9, 0.8, 0.7, 0.6, 0.5, 0.4):
        first = [int(np.argmax(x >= c * threshold)) for x in failed_u if (x >= c * threshold).any()]
        scales[f"{c:g}"] = {
            "failed_caught": float(np.mean([r >= c for r, s in quiet if not s])) if failed_u else None,
            "solved_asked": float(np.mean([r >= c for r, s in quiet if s]))
            if any(s for _, s in quiet)
            else None,
            "median_first_warning_step_of_failed": float(np.median(first)) if first else None,
        }
    return {
        "episodes": len(logs),
        "no_query": len(quiet),
        "no_query_failed": sum(not s for _, s in quiet),
        "queries": len(queried),
        "demos_saved": sum(log["demo_saved"] for log in queried),
        "query_step_median": float(np.median([log["query_step"] for log in queried])) if queried else None,
        "median_threshold": threshold,
        "no_query_max_u_over_threshold_q10_q50_q90": ratio,
        "no_query_auroc_max_u_for_failure": auroc([r for r, _ in quiet], [not s for _, s in quiet])
        if len({s for _, s in quiet}) == 2
        else float("nan"),
        "query_steps_of_saved_and_failed_takeovers": {
            "saved": sorted(log["query_step"] for log in queried if log["demo_saved"]),
            "failed": sorted(log["query_step"] for log in queried if not log["demo_saved"]),
        },
        "threshold_scale_c": scales,
    }
