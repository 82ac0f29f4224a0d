"""Subprocess runs of the real CLIs: safari-record -> lerobot-train -> safari-calibrate -> lerobot-eval."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
ENV = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(BIN / args[0]), *args[1:]], cwd=cwd, env=ENV, capture_output=True, text=True)
    assert proc.returncode == 0, (
        f"{args[0]} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    )
    return proc


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    """Record 5 demos, train 30 steps holding out 2 episodes, calibrate: the CLI chain a user runs."""
    tmp = tmp_path_factory.mktemp("cli")
    data = tmp / "demos"
    run(
        "safari-record",
        "--env.type=safari_fetch_pick_place",
        "--dataset.repo_id=local/cli_demos",
        f"--dataset.root={data}",
        "--dataset.num_episodes=5",
        "--seed=100",
        cwd=tmp,
    )
    train_dir = tmp / "train"
    run(
        "lerobot-train",
        "--policy.type=safari",
        "--dataset.repo_id=local/cli_demos",
        f"--dataset.root={data}",
        "--dataset.eval_split=0.4",
        f"--output_dir={train_dir}",
        "--steps=30",
        "--batch_size=16",
        "--save_freq=30",
        "--num_workers=0",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        cwd=tmp,
    )
    model = train_dir / "checkpoints" / "last" / "pretrained_model"
    calib = run("safari-calibrate", f"--policy_path={model}", cwd=tmp)
    return {"tmp": tmp, "data": data, "model": model, "calibrate_stdout": calib.stdout}


@pytest.mark.slow
def test_safari_record_writes_a_v3_dataset(pipeline):
    from lerobot.datasets import LeRobotDataset

    dataset = LeRobotDataset("local/cli_demos", root=pipeline["data"])
    assert dataset.meta.total_episodes == 5
    assert dataset.meta.tasks.index.tolist() == ["Pick up the cube and place it at the goal."]


@pytest.mark.slow
def test_lerobot_train_then_calibrate_uses_lerobots_held_out_split(pipeline):
    from lerobot_safari import SafariPolicy

    policy = SafariPolicy.from_pretrained(pipeline["model"])
    assert policy.is_calibrated
    # eval_split=0.4 of 5 episodes: LeRobot holds out the last 2.
    assert '"heldout_episodes": [\n    3,\n    4\n  ]' in pipeline["calibrate_stdout"]
    assert '"train_episodes": 3' in pipeline["calibrate_stdout"]


@pytest.mark.slow
def test_lerobot_eval_runs_safari_on_the_safari_env(pipeline):
    out = pipeline["tmp"] / "eval"
    run(
        "lerobot-eval",
        f"--policy.path={pipeline['model']}",
        "--env.type=safari_fetch_pick_place",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--policy.device=cpu",
        f"--output_dir={out}",
        cwd=pipeline["tmp"],
    )
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    assert 0.0 <= info["overall"]["pc_success"] <= 100.0
    assert len(list((out / "videos").rglob("*.mp4"))) == 2


@pytest.mark.slow
def test_discover_packages_path_route(pipeline):
    out = pipeline["tmp"] / "train_flag"
    run(
        "lerobot-train",
        "--discover_packages_path=lerobot_safari",
        "--policy.type=safari",
        "--dataset.repo_id=local/cli_demos",
        f"--dataset.root={pipeline['data']}",
        f"--output_dir={out}",
        "--steps=2",
        "--batch_size=4",
        "--num_workers=0",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        cwd=pipeline["tmp"],
    )
    assert (out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()


@pytest.mark.slow
def test_safari_quickstart_smoke(tmp_path):
    out = tmp_path / "qs"
    proc = run(
        "safari-quickstart",
        f"--output_dir={out}",
        "--n_seeds=2",
        "--n_demos=3",
        "--n_heldout=1",
        "--n_test=4",
        "--train_steps=100",
        cwd=tmp_path,
    )
    results = json.loads((out / "results.json").read_text())
    assert len(results["seeds"]) == 2
    assert all(len(s["episodes"]["hybrid"]) == 4 and len(s["episodes"]["bc"]) == 4 for s in results["seeds"])
    assert "| BC (beta=0) |" in proc.stdout and "hybrid - BC" in proc.stdout
    assert (out / "policy_seed0" / "model.safetensors").is_file()
