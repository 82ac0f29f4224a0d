"""SAFARI in a user's own env with the user's own expert: a task and its scripted expert defined outside
lerobot_safari (tests/user_task, found with LeRobot's `--env.discover_packages_path`) go through
`safari-record` (passive and active), `safari-guard` with validation in that env and unpatched `lerobot-eval`;
bad input from such an env or expert is a clear error that leaves the dataset readable."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

BIN = Path(sys.executable).parent
PLUGIN_DIR = Path(__file__).parent / "user_task"
ENV = {
    **os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1",
    "PYTHONPATH": os.pathsep.join([str(PLUGIN_DIR), os.environ.get("PYTHONPATH", "")]),
}  # fmt: skip
USER_ENV = ("--env.type=user_reach_goal", "--env.discover_packages_path=safari_reach_plugin")


def run(*args: str, cwd: Path, ok: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(BIN / args[0]), *args[1:]], cwd=cwd, env=ENV, capture_output=True, text=True)
    if ok:
        assert proc.returncode == 0, (
            f"{args[0]} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
        )
    return proc


def episodes(root: Path) -> int:
    return LeRobotDataset("local/reach", root=root).meta.total_episodes


@pytest.mark.slow
def test_active_record_guard_validation_and_lerobot_eval_in_a_user_env_with_its_expert(tmp_path):
    run("safari-record", *USER_ENV, "--mode=active", "--dataset.repo_id=local/reach", "--dataset.root=demos",
        "--dataset.num_episodes=2", "--active.initial_demos=6", "--active.train_steps=300", cwd=tmp_path)  # fmt: skip
    dataset = LeRobotDataset("local/reach", root=tmp_path / "demos")
    summary = json.loads((tmp_path / "demos_active" / "summary.json").read_text())
    assert dataset.meta.total_episodes == 6 + summary["demos_added"] and summary["demos_added"] == 2
    # the user's 2-d action and 4 + 2 state dims, as the env config declares them
    assert dataset.meta.features["action"]["shape"] in ((2,), [2])
    assert dataset.meta.features["observation.environment_state"]["shape"] in ((2,), [2])
    rollouts = LeRobotDataset("local/reach", root=tmp_path / "demos_active" / "rollouts")
    assert rollouts.meta.total_episodes == summary["active_episodes"]
    judge = sorted((tmp_path / "demos_active" / "checkpoints").glob("demos_*"))[-1] / "pretrained_model"

    proc = run("safari-guard", f"--actor.path={judge}", f"--judge.path={judge}", "--output_dir=guarded", *USER_ENV,
               "--validation_episodes=12", "--stop_rule=band", cwd=tmp_path)  # fmt: skip
    config = json.loads((tmp_path / "guarded" / "config.json").read_text())
    calibration = config["calibration"]
    assert calibration["env"] == "user_reach_goal" and calibration["validation_seeds"] == [3000, 3011]
    assert '"stop_threshold"' in proc.stdout
    # the stop follows a per-step band where at least 9 of the 12 validation episodes succeed (the 0.1
    # conformal level's minimum), else the one level; lerobot-eval below runs whichever the guard holds
    solved = round(12 * calibration["validation_success"])
    assert calibration["stop_rule"] == ("band" if solved >= 9 else "level")
    assert (config["stop_band"] is not None) == (solved >= 9)
    assert config["stop_band"] is None or all(np.isfinite(config["stop_band"]))

    run("lerobot-eval", "--policy.path=guarded", *USER_ENV, "--eval.n_episodes=4", "--eval.batch_size=4",
        "--output_dir=eval", "--policy.device=cpu", cwd=tmp_path)  # fmt: skip
    overall = json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 4 and 0 <= overall["pc_success"] <= 100


@pytest.fixture(scope="module")
def two_demos(tmp_path_factory) -> Path:
    """Two passive expert demos of the user's task, recorded by safari-record with the user's expert."""
    cwd = tmp_path_factory.mktemp("user_env")
    run("safari-record", *USER_ENV, "--dataset.repo_id=local/reach", "--dataset.root=demos",
        "--dataset.num_episodes=2", cwd=cwd)  # fmt: skip
    return cwd / "demos"


@pytest.mark.slow
@pytest.mark.parametrize(
    "fault, says",
    [
        ("observation_shape", ["'agent_pos'", "(3,)", "(4,)"]),
        ("no_success", ["user_reach_goal", "is_success"]),
        ("expert_action", ["user_reach_goal", "(3,)", "(2,)"]),
    ],
)
def test_a_broken_user_env_or_expert_is_a_clear_error_that_keeps_the_dataset(
    two_demos, tmp_path, fault, says
):
    shutil.copytree(two_demos, tmp_path / "demos")
    record = ("safari-record", *USER_ENV, "--dataset.repo_id=local/reach", "--dataset.root=demos")
    proc = run(
        *record, "--dataset.num_episodes=2", "--resume=true", f"--env.fault={fault}", cwd=tmp_path, ok=False
    )
    assert proc.returncode == 1, proc.stderr[-3000:]
    error = proc.stderr.strip().splitlines()[-1]
    assert error.startswith("safari-record: error:"), proc.stderr[-3000:]
    for word in says:
        assert word in error, error
    assert episodes(tmp_path / "demos") == 2  # the episodes recorded before the fault stay readable
