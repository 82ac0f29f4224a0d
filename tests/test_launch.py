"""Seeds on a cluster engine: submitit's jobs give the same per-seed results as the process pool."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_safari.experiments.demos import ExperimentConfig
from lerobot_safari.experiments.launch import SubmititConfig

REPO = Path(__file__).resolve().parents[1]

# --quick's sizes with two seeds (--quick itself runs one)
QUICK = (
    "--config_path=configs/table1_pick_place.yaml", "--methods=[pl,zero]", "--n_seeds=2", "--n_test=4",
    "--n_demos=5", "--initial_demos=3", "--n_heldout=1", "--train_steps=100", "--final_train_steps=100",
)  # fmt: skip


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    exe = Path(sys.executable).with_name("safari-experiment")
    return subprocess.run([str(exe), *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=900)


def seed_results(out) -> dict[int, dict]:
    """Each seed's methods as stored, without what timing decides (seconds per phase)."""
    seeds = {}
    for path in sorted(out.glob("seed_*.json")):
        stored = json.loads(path.read_text())
        seeds[stored["seed"]] = {
            name: {k: v for k, v in m.items() if k != "timings"} for name, m in stored["methods"].items()
        }
    return seeds


def test_two_seeds_through_submitits_local_executor_equal_the_process_pool(tmp_path):
    pool_out, jobs_out = tmp_path / "pool", tmp_path / "jobs"
    pool = run_cli(*QUICK, "--workers=2", f"--output_dir={pool_out}", f"--work_dir={tmp_path / 'pool_work'}")
    assert pool.returncode == 0, pool.stderr[-3000:]
    jobs = run_cli(
        *QUICK, "--launcher=submitit", "--submitit.cluster=local", f"--submitit.folder={tmp_path / 'submitit'}",
        "--submitit.poll_s=1", f"--output_dir={jobs_out}", f"--work_dir={tmp_path / 'jobs_work'}",
    )  # fmt: skip
    assert jobs.returncode == 0, jobs.stderr[-3000:]
    by_pool, by_jobs = seed_results(pool_out), seed_results(jobs_out)
    assert sorted(by_jobs) == [0, 1]
    assert by_jobs == by_pool
    # Each seed ran as its own submitit job (its logs are there), and the table is made from both seeds.
    assert len(list((tmp_path / "submitit").rglob("*_result.pkl"))) == 2
    assert json.loads((jobs_out / "summary.json").read_text())["n_seeds"] == 2
    # Resumable per seed under either launcher: a rerun finds both seeds done and submits nothing.
    again = run_cli(*QUICK, "--launcher=submitit", "--submitit.cluster=local",
                    f"--submitit.folder={tmp_path / 'submitit2'}", f"--output_dir={jobs_out}",
                    f"--work_dir={tmp_path / 'jobs_work'}")  # fmt: skip
    assert again.returncode == 0, again.stderr[-3000:]
    assert not (tmp_path / "submitit2").exists()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: ExperimentConfig(launcher="slurm"), "launcher must be one of ['local', 'submitit']"),
        (lambda: SubmititConfig(cluster="pbs"), "submitit.cluster must be 'slurm', 'local' or null"),
        (lambda: SubmititConfig(timeout_min=0), "submitit.timeout_min must be >= 1"),
    ],
)
def test_bad_launcher_settings_name_the_field(make, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        make()


def test_a_killed_study_leaves_no_worker_running():
    import signal
    import time

    # a study's parent with a pool of one worker busy on a long job, killed without a chance to clean up
    script = (
        "import os, time\n"
        "from lerobot_safari.quiet import worker_pool\n"
        "pool = worker_pool(1)\n"
        "print(pool.submit(os.getpid).result(), flush=True)\n"
        "pool.submit(time.sleep, 600)\n"
        "time.sleep(600)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, stdout=subprocess.PIPE, text=True)
    worker = int(parent.stdout.readline())
    os.kill(worker, 0)  # the worker runs
    parent.send_signal(signal.SIGKILL)
    parent.wait(timeout=30)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{worker}/stat") as stat:  # a zombie awaiting its reaper has ended too
                if stat.read().split(") ", 1)[1].startswith("Z"):
                    return
        except FileNotFoundError:
            return
        time.sleep(0.2)
    os.kill(worker, signal.SIGKILL)  # not left running past the test
    pytest.fail(f"worker {worker} still runs 30 s after its parent was killed")
