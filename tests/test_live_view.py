"""--display_data: rerun logging of frames, u, thresholds and events, checked by reading the recording file back."""

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
ENV = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}


def read_recording(path: Path) -> tuple[dict[str, int], list[str]]:
    """Rows per entity path and every event text of a rerun recording file."""
    from rerun.experimental import RrdReader

    rows, events = defaultdict(int), []
    for chunk in RrdReader(str(path)).store().stream():
        rows[chunk.entity_path] += chunk.num_rows
        if chunk.entity_path == "/safari/events":
            events += [t for row in chunk.to_record_batch().to_pylist() for t in row["TextLog:text"]]
    return dict(rows), events


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(BIN / args[0]), *args[1:]], cwd=cwd, env=ENV, capture_output=True, text=True)
    assert proc.returncode == 0, f"{args[0]} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    return proc


@pytest.mark.slow
def test_active_recording_logs_u_thresholds_and_queries_to_a_rerun_file(tmp_path):
    rrd = tmp_path / "active.rrd"
    run(
        "safari-record", "--env.type=safari_fetch_pick_place", "--env.perturb_steps=10", "--mode=active",
        "--dataset.repo_id=local/live", f"--dataset.root={tmp_path / 'demos'}", "--active.initial_demos=4",
        "--active.n_heldout=1", "--active.train_steps=100", "--dataset.num_episodes=2",
        f"--display_save_path={rrd}", cwd=tmp_path,
    )  # fmt: skip
    rows, events = read_recording(rrd)
    # Every step of every active episode has u and the query threshold; the queries and outcomes are events.
    assert rows["/safari/u"] == rows["/safari/query_threshold"] == rows["/safari/expert_acting"] > 0
    assert rows["/safari/failure_threshold"] == rows["/safari/u"]
    queries = [e for e in events if "query (uncertainty gate" in e]
    assert len(queries) >= 2 and any("solved" in e for e in events)


@pytest.mark.slow
def test_camera_frames_reach_the_recording(tmp_path):
    rrd = tmp_path / "passive.rrd"
    run(
        "safari-record", "--env.type=safari_sawyer_push_vision", "--dataset.repo_id=local/live_cam",
        f"--dataset.root={tmp_path / 'cam'}", "--dataset.num_episodes=1", f"--display_save_path={rrd}", cwd=tmp_path,
    )  # fmt: skip
    rows, events = read_recording(rrd)
    assert rows["/cameras/observation.image"] == rows["/safari/expert_acting"] > 10
    assert events[0].startswith("episode 0 (seed 0): query (zero gate") and events[-1].endswith("solved")


def test_rollout_logs_u_and_failure_events(tmp_path, trained):
    from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
    from lerobot_safari.evaluation import rollout_policy
    from lerobot_safari.live_view import LiveView

    live = LiveView("test", save_path=tmp_path / "eval.rrd")
    policy = trained["policy"]
    results = rollout_policy(
        policy, trained["pre"], trained["post"], SafariFetchPickPlaceEnv(), [1000, 1001], live=live
    )
    live.close()
    rows, events = read_recording(tmp_path / "eval.rrd")
    assert rows["/safari/u"] == sum(len(r.uncertainty) for r in results)
    predicted = [r for r in results if r.failure_step is not None]
    assert len([e for e in events if "failure predicted" in e]) == len(predicted)


def test_log_verdict_logs_the_guards_score_under_its_own_name(tmp_path):
    import rerun as rr
    import torch

    from lerobot_safari.viewer import log_verdict

    path = tmp_path / "verdict.rrd"
    recording = rr.RecordingStream(
        "verdict_test"
    )  # this thread's, for this block only: no global left behind
    recording.save(str(path))
    flags, pair = torch.tensor([False]), torch.tensor([False, False])
    with recording:
        assert log_verdict(torch.tensor([-1.5]), float("inf"), -0.4, flags, score="learned")
        assert log_verdict(torch.tensor([0.2]), 0.3, 0.5, flags)  # a u guard: safari/u, as before
        assert not log_verdict(torch.tensor([0.1, 0.2]), 0.3, 0.5, pair)  # a batch of episodes: no viewer
    recording.flush()
    recording.disconnect()
    assert not log_verdict(torch.tensor([0.2]), 0.3, 0.5, flags)  # no recording: nothing logged
    rows, _ = read_recording(path)
    # the learned judge's log-odds never go to safari/u; an infinite query level is left out
    assert rows["/safari/learned"] == 1 and rows["/safari/u"] == 1
    assert rows["/safari/stop_level"] == 2 and rows["/safari/query_level"] == 1 and rows["/safari/stop"] == 2
