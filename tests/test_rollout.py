"""The sims as LeRobot devices: unpatched `lerobot-rollout` deploys a guarded policy on `--robot.type=safari_sim`."""

import json

import pytest

from tests.test_cli import run


@pytest.fixture(scope="module")
def guard_folder(trained, demo_root, tmp_path_factory):
    """SAFARI's BC head as the actor and SAFARI as its judge (flat layout), through safari-guard."""
    from lerobot_safari.hub import write_policy_folder

    tmp = tmp_path_factory.mktemp("rollout")
    folder = write_policy_folder(trained["policy"], trained["pre"], trained["post"], tmp / "safari")
    out = tmp / "guarded"
    run(
        "safari-guard", f"--actor.path={folder}", f"--judge.path={folder}", f"--output_dir={out}",
        "--env.type=safari_fetch_pick_place", "--validation_episodes=4", "--false_stop_rate=0.5", cwd=tmp,
    )  # fmt: skip
    return tmp, out


def rollout(tmp, folder, log, *extra, duration: int = 8):
    return run(
        "lerobot-rollout", "--robot.type=safari_sim", "--robot.env_type=safari_fetch_pick_place",
        f"--robot.episodes_log={log}", "--robot.first_seed=600", f"--policy.path={folder}",
        "--strategy.type=base", f"--duration={duration}", "--fps=100", "--return_to_initial_position=false",
        "--play_sounds=false", *extra, cwd=tmp,
    )  # fmt: skip


def test_unpatched_lerobot_rollout_runs_the_guarded_policy_in_sim_and_its_stop(guard_folder):
    tmp, folder = guard_folder
    acting, stopped = tmp / "acting.jsonl", tmp / "stopped.jsonl"
    # the judge never stops it: the actor acts, for long enough (wall time) to meet instances it solves under load
    rollout(tmp, folder, acting, "--policy.stop_threshold=1e30", duration=24)
    rollout(tmp, folder, stopped, "--policy.stop_threshold=0.0")  # every state predicts a failure
    runs = {name: [json.loads(line) for line in path.read_text().splitlines()] for name, path in
            (("acting", acting), ("stopped", stopped))}  # fmt: skip
    # Whole episodes ran inside LeRobot's deploy loop, each a new task instance of the sim.
    for episodes in runs.values():
        assert len(episodes) >= 2 and [e["seed"] for e in episodes] == list(range(600, 600 + len(episodes)))
        assert all(e["steps"] == 50 or e["success"] for e in episodes)
    # The actor's own actions move the arm and solve some instances; the guard's stop sends zero actions
    # from the first step on, so nothing moves and nothing is solved.
    assert any(e["success"] for e in runs["acting"]) and all(e["zero_actions"] == 0 for e in runs["acting"])
    assert all(e["zero_actions"] == e["steps"] and not e["success"] for e in runs["stopped"])


def test_the_rollout_robot_names_a_bad_task_and_refuses_the_camera_task():
    from lerobot_safari.record.rollout_robot import SafariRolloutRobotConfig

    with pytest.raises(ValueError, match="robot.env_type must be one of"):
        SafariRolloutRobotConfig(env_type="pusht")
    with pytest.raises(ValueError, match="is a camera task"):
        SafariRolloutRobotConfig(env_type="safari_sawyer_push_vision")


def test_the_guards_u_levels_and_stop_reach_lerobots_viewer_under_unpatched_lerobot_rollout(guard_folder):
    import os
    import subprocess
    from collections import defaultdict

    from rerun.experimental import RrdReader

    from tests.test_cli import BIN, ENV

    tmp, folder = guard_folder
    rrd = tmp / "viewer.rrd"
    # rerun's own switch for a headless machine: LeRobot's viewer (rr.spawn) writes this file instead of a window
    env = {**ENV, "_RERUN_TEST_FORCE_SAVE": str(rrd)}
    args = ["--robot.type=safari_sim", "--robot.env_type=safari_fetch_pick_place", f"--robot.episodes_log={tmp / 'v.jsonl'}",
            "--robot.first_seed=600", f"--policy.path={folder}", "--strategy.type=base", "--duration=3", "--fps=100",
            "--return_to_initial_position=false", "--play_sounds=false", "--display_data=true"]  # fmt: skip
    proc = subprocess.run(
        [str(BIN / "lerobot-rollout"), *args], cwd=tmp, env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    rows, u = defaultdict(int), []
    for chunk in RrdReader(str(rrd)).store().stream():
        rows[chunk.entity_path] += chunk.num_rows
        if chunk.entity_path == "/safari/u":
            u += [v for row in chunk.to_record_batch().to_pylist() for v in row["Scalars:scalars"]]
    steps = rows["/action.dx.pos"]  # LeRobot's own stream: one row per control step
    assert steps > 10 and os.path.getsize(rrd) > 0
    for entity in ("/safari/u", "/safari/stop", "/safari/stop_level", "/safari/query_level"):
        assert rows[entity] == steps, (entity, rows[entity], steps)
    assert len(u) == steps and all(v > 0 for v in u)
