"""SIGKILL at random moments (passive, DART, active incl. training): no finished episode is lost, no file
blocks loading, and the resumed runs continue the seeds and counts. `safari-experiment --config_path=configs/crash.yaml` runs the same
study with 20 kills per mode."""

import pytest

from lerobot_safari.experiments.crash_study import CrashStudyConfig, check_dataset, run_crash_study


def test_check_dataset_of_a_run_killed_before_its_first_episode(tmp_path):
    """A kill between creating the dataset and committing its first episode leaves an empty dataset, which
    LeRobot cannot open for reading: the check reads its metadata instead (it used to go to the Hub)."""
    from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
    from lerobot_safari.record.durable import DurableRecorder

    root = tmp_path / "demos"
    DurableRecorder.create("local/crash", root, SafariFetchPickPlaceEnv()).close()
    assert check_dataset(root) == {"episodes": 0, "frames": 0, "readable": True, "seeds_unique": True}


@pytest.mark.slow
def test_random_sigkills_lose_no_finished_episode(tmp_path):
    cfg = CrashStudyConfig(
        kills=3,
        max_delay_s=6.0,
        max_delay_active_s=14.0,
        active_demos=3,
        active_train_steps=200,
        work_dir=tmp_path / "work",
        output=tmp_path / "crash.json",
        seed=1,
    )
    results = run_crash_study(cfg)
    for mode, r in results["modes"].items():
        assert r["finished_episodes_lost"] == 0, mode
        assert r["failed_kills"] == [], (mode, r["failed_kills"])
        assert r["final_run_returncode"] == 0, (mode, r["final_run_error"])
        assert r["final"]["readable"] and r["final"]["seeds_unique"]
        if mode == "active":
            assert r["final"]["episodes"] == 5 + 3  # initial demos + the active phase's target
        else:
            assert r["final"]["episodes"] >= max(k["committed_before"] for k in r["kills"]) + 2


@pytest.mark.slow
def test_full_disk_during_recording_is_a_clear_error_and_keeps_earlier_episodes(tmp_path):
    import subprocess

    from lerobot.datasets import LeRobotDataset

    from lerobot_safari.record.durable import committed_episodes, recover_dataset
    from tests.test_cli import BIN, ENV

    disk = tmp_path / "disk"
    disk.mkdir()
    # A 1.5 MB filesystem of its own (root is needed to mount; this machine kind runs tests as root).
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1500k", "tmpfs", str(disk)], check=True)
    try:
        root = disk / "demos"
        proc = subprocess.run(
            [str(BIN / "safari-record"), "--dataset.repo_id=local/full", f"--dataset.root={root}",
             "--dataset.num_episodes=10000"],
            env=ENV, capture_output=True, text=True,
        )  # fmt: skip
        assert proc.returncode == 1, proc.stderr[-3000:]
        last = proc.stderr.strip().splitlines()[-1]
        assert last.startswith("safari-record: error: the disk is full"), last
        committed = committed_episodes(root)
        assert committed >= 3
        recover_dataset(root)
        dataset = LeRobotDataset("local/full", root=root)
        assert dataset.meta.total_episodes == committed  # every episode committed before the full disk
        assert len(dataset) == dataset.meta.total_frames and dataset[len(dataset) - 1] is not None
    finally:
        subprocess.run(["umount", str(disk)], check=True)
