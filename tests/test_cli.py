"""Subprocess runs of the real CLIs: safari-record -> lerobot-train -> safari-calibrate -> lerobot-eval."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_safari.record.durable import committed_episodes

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
    card = (pipeline["data"] / "README.md").read_text()  # the card push_to_hub uploads
    assert (
        "safari-record --mode=passive" in card and "- episodes: 5" in card and "expert success: 100%" in card
    )


@pytest.mark.slow
def test_model_card_states_data_calibration_and_measured_results(pipeline, tmp_path):
    from lerobot_safari import SafariPolicy

    card = (pipeline["model"] / "README.md").read_text()
    assert "- Dataset: `local/cli_demos`" in card and "held-out (calibration) episodes: [3, 4]" in card
    assert (
        "Reference: `heldout_quantile` (q90 of u on held-out episodes)" in card
        and "Ask for help (query) when u >" in card
    )
    assert "Not stated here" in card  # no measured results given yet
    info = tmp_path / "eval_info.json"
    info.write_text(json.dumps({"overall": {"pc_success": 42.0, "n_episodes": 50, "avg_sum_reward": 21.0}}))
    out = tmp_path / "with_results"
    run(
        "safari-calibrate",
        f"--policy_path={pipeline['model']}",
        f"--results_path={info}",
        f"--output_dir={out}",
        cwd=tmp_path,
    )
    assert "- lerobot-eval, 50 episodes: 42.0 % success" in (out / "README.md").read_text()
    assert SafariPolicy.from_pretrained(
        out
    ).is_calibrated  # the exact folder that would be uploaded loads back


@pytest.mark.slow
def test_safari_calibrate_with_validation_rollouts_writes_the_conformal_stop(pipeline, tmp_path):
    from lerobot_safari import SafariPolicy

    out = tmp_path / "conformal"
    proc = run(
        "safari-calibrate",
        f"--policy_path={pipeline['model']}",
        "--env.type=safari_fetch_pick_place",
        "--validation_episodes=6",
        "--false_stop_rate=0.1",
        f"--output_dir={out}",
        cwd=tmp_path,
    )
    summary = json.loads(proc.stdout[proc.stdout.index("{") : proc.stdout.rindex("}") + 1])
    assert summary["validation_seeds"] == [3000, 3005] and summary["false_stop_rate"] == 0.1
    policy = SafariPolicy.from_pretrained(out)  # the folder that would be uploaded
    assert policy.judge.failure_rule == "conformal"
    assert policy.failure_threshold == pytest.approx(summary["conformal_stop_u"])
    # 6 episodes cannot bound false stops at 10 % (it needs >= 9 successes): the stop never fires, and says so.
    assert summary["conformal_stop_u"] == float("inf") and "too few" in proc.stderr
    card = (out / "README.md").read_text()
    assert "conformal stop: u > inf" in card and "(the conformal stop from validation rollouts)" in card


@pytest.mark.slow
def test_lerobot_train_then_calibrate_uses_lerobots_held_out_split(pipeline):
    from lerobot_safari import SafariPolicy
    from lerobot_safari.envs.configs import PICK_PLACE_STATE_NAMES

    policy = SafariPolicy.from_pretrained(pipeline["model"])
    assert policy.is_calibrated
    # LeRobot's make_policy handed the dataset's feature names to the config (what the axis floor reads).
    assert policy.config.state_names == {"observation.state": PICK_PLACE_STATE_NAMES}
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
def test_lerobot_eval_with_stop_on_failure_holds_and_reports_the_stops(pipeline):
    out = pipeline["tmp"] / "eval_stop"
    proc = run(
        "lerobot-eval",
        f"--policy.path={pipeline['model']}",
        "--env.type=safari_fetch_pick_place",
        "--env.perturb_steps=5",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--policy.device=cpu",
        "--policy.beta=0",
        "--policy.stop_on_failure=true",
        "--policy.failure_factor=0.000001",  # every state predicts failure: both episodes stop at step 0
        f"--output_dir={out}",
        cwd=pipeline["tmp"],
    )
    stops = [line for line in (proc.stdout + proc.stderr).splitlines() if "SAFARI stopped episode(s)" in line]
    assert len(stops) == 1 and "[0, 1] of the batch at step 0" in stops[0]
    info = json.loads((out / "eval_info.json").read_text())
    assert (
        info["overall"]["n_episodes"] == 2 and info["overall"]["pc_success"] == 0.0
    )  # held still: no success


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
        "--n_demos=5",
        "--n_heldout=1",
        "--n_test=4",
        "--train_steps=100",
        "--active_train_steps=100",
        "--active_final_train_steps=100",
        "--active_retrain_every=1",
        cwd=tmp_path,
    )
    results = json.loads((out / "results.json").read_text())
    assert len(results["seeds"]) == 2
    # The active round: pl, zero and al on the same test starts, and where the robot asked.
    assert set(results["active_round"]["al_vs"]) == {"pl", "zero"}
    assert "Active round" in proc.stdout and (out / "active_round" / "query_steps.png").stat().st_size > 0
    assert all(len(s["episodes"]["hybrid"]) == 4 and len(s["episodes"]["bc"]) == 4 for s in results["seeds"])
    assert "| BC (beta=0) |" in proc.stdout and "hybrid - BC" in proc.stdout
    assert (out / "policy_seed0" / "model.safetensors").is_file()
    assert (out / "uncertainty.png").stat().st_size > 0
    assert "Map" not in proc.stdout + proc.stderr  # no per-episode progress bars of the datasets library
    import torch

    if torch.backends.cpu.get_cpu_capability() in ("AVX2", "AVX512"):  # the kernels were pinned for the run
        assert results["cpu_kernels"] == {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2", "torch": "AVX2"}


@pytest.mark.slow
def test_sigkill_mid_recording_loses_only_that_episode_then_resume(tmp_path):
    import signal
    import time

    from lerobot.datasets import LeRobotDataset

    from lerobot_safari.record.loop import EPISODE_SEED, recover_dataset

    root = tmp_path / "killed"
    args = ["--env.type=safari_fetch_pick_place", "--dataset.repo_id=local/killed", f"--dataset.root={root}"]
    proc = subprocess.Popen(
        [str(BIN / "safari-record"), *args, "--dataset.num_episodes=200"],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 180
    while committed_episodes(root) < 3 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    recover_dataset(root)
    kept = committed_episodes(root)
    assert 3 <= kept < 200
    dataset = LeRobotDataset("local/killed", root=root)
    assert dataset.meta.total_episodes == kept
    assert len(dataset) == dataset.meta.total_frames and dataset[len(dataset) - 1] is not None

    run("safari-record", *args, "--dataset.num_episodes=2", "--resume=true", cwd=tmp_path)
    dataset = LeRobotDataset("local/killed", root=root)
    assert dataset.meta.total_episodes == kept + 2
    seeds = np.asarray(dataset.hf_dataset[EPISODE_SEED]).ravel()
    episodes = np.asarray(dataset.hf_dataset["episode_index"])
    per_episode = [int(seeds[episodes == e][0]) for e in range(kept + 2)]
    assert per_episode == sorted(set(per_episode))  # resumed with new seeds, no duplicate demos


CRASH_IN_COMMIT = """
import os, signal, sys
from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.record import loop
env_cfg = SafariFetchPickPlaceEnv()
recorder = loop.DurableRecorder.create("local/crash", sys.argv[1], env_cfg)
loop.record_expert_episodes(env_cfg, recorder, make_expert(env_cfg.type), 2, range(0, 900), task="t")
def crash():  # SIGKILL after the episode's files and info.json are written, before the writers close
    os.kill(os.getpid(), signal.SIGKILL)
recorder.dataset.finalize = crash
loop.record_expert_episodes(env_cfg, recorder, make_expert(env_cfg.type), 1, range(10, 900), task="t")
"""


@pytest.mark.slow
def test_crash_while_committing_an_episode_rolls_back_to_the_last_commit(tmp_path):
    from lerobot.datasets import LeRobotDataset

    from lerobot_safari.record.loop import recover_dataset

    root = tmp_path / "crash"
    proc = subprocess.run([sys.executable, "-c", CRASH_IN_COMMIT, str(root)], env=ENV, capture_output=True)
    assert proc.returncode == -9, proc.stderr.decode()[-2000:]
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 3  # the half-committed third episode is announced but not readable
    assert recover_dataset(root)
    dataset = LeRobotDataset("local/crash", root=root)
    assert dataset.meta.total_episodes == 2
    assert len(dataset) == dataset.meta.total_frames


def run_fails(*args: str, cwd: Path) -> str:
    """Run a CLI that must fail; return its last stderr line (the one-line reason)."""
    proc = subprocess.run([str(BIN / args[0]), *args[1:]], cwd=cwd, env=ENV, capture_output=True, text=True)
    assert proc.returncode != 0, f"{args} should have failed:\n{proc.stdout[-2000:]}"
    return proc.stderr.strip().splitlines()[-1]


@pytest.mark.slow
def test_cli_misuse_is_a_one_line_reason(tmp_path):
    line = run_fails("safari-record", "--env.type=no_such_env", "--dataset.root=x", cwd=tmp_path)
    assert "no_such_env" in line
    line = run_fails("safari-record", "--seed=1000", f"--dataset.root={tmp_path / 'd'}", cwd=tmp_path)
    assert line.startswith("safari-record: error: seed 1000 is reserved for testing")
    line = run_fails("safari-record", "--resume=true", f"--dataset.root={tmp_path / 'missing'}", cwd=tmp_path)
    assert line.startswith("safari-record: error: --resume=true needs an existing --dataset.root")
    line = run_fails("safari-calibrate", f"--policy_path={tmp_path / 'nope'}", cwd=tmp_path)
    assert line.startswith("safari-calibrate: error:") and "nope" in line
    line = run_fails("safari-record", "--mode=active", "--dataset.repo_id=local/a", cwd=tmp_path)
    assert line == "safari-record: error: --mode=active needs --dataset.root (the demos folder to append to)"


@pytest.mark.slow
def test_ctrl_c_stops_recording_cleanly_and_keeps_the_episodes(tmp_path):
    import signal
    import time

    from lerobot.datasets import LeRobotDataset

    root = tmp_path / "interrupted"
    proc = subprocess.Popen(
        [str(BIN / "safari-record"), "--dataset.repo_id=local/int", f"--dataset.root={root}",
         "--dataset.num_episodes=500"],
        env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.time() + 180
    while committed_episodes(root) < 3 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-2000:]
    assert (
        err.strip().splitlines()[-1].startswith("safari-record: stopped; every committed episode is on disk")
    )
    dataset = LeRobotDataset(
        "local/int", root=root
    )  # loads as is: the interrupted episode was dropped cleanly
    assert dataset.meta.total_episodes >= 3 and len(dataset) == dataset.meta.total_frames
