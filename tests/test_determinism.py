"""The same seed twice gives byte-identical datasets and identical metrics."""

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.record.durable import DurableRecorder
from lerobot_safari.record.loop import record_expert_episodes


def data_digest(root: Path) -> str:
    """SHA-256 over the dataset's frame parquet files (names and bytes)."""
    h = hashlib.sha256()
    for path in sorted((root / "data").rglob("*.parquet")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


@pytest.mark.parametrize("mode", ["passive", "dart"])
def test_expert_recording_is_byte_identical(tmp_path, mode):
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=3)
    digests = []
    for run in ("a", "b"):
        recorder = DurableRecorder.create("local/det", tmp_path / run, env_cfg)
        record_expert_episodes(
            env_cfg, recorder, make_expert(env_cfg.type), 3, range(40, 900), "t", mode, dart_noise_std=0.3
        )
        recorder.close()
        digests.append(data_digest(tmp_path / run))
    assert digests[0] == digests[1]


def run_small_active(trained_cfg, demo_root: Path, out: Path):
    from lerobot_safari.record.active import ActiveConfig, run_sim_active
    from tests.conftest import REPO_ID

    root = out / "demos"
    shutil.copytree(demo_root, root)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    active = ActiveConfig(train_steps=200, retrain_every=1, max_tries=4)
    summary = run_sim_active(
        trained_cfg, active, env_cfg, REPO_ID, root, out / "active", num_demos=2, seed=700
    )
    logs = [
        {k: v for k, v in json.loads(line).items() if k != "seconds"}
        for line in (out / "active" / "episodes.jsonl").read_text().splitlines()
    ]
    return data_digest(root), data_digest(out / "active" / "rollouts"), logs, summary


def test_active_recording_is_byte_identical(trained, demo_root, tmp_path):
    import copy

    from lerobot_safari import SafariConfig

    cfg = SafariConfig(device="cpu")
    a = run_small_active(copy.deepcopy(cfg), demo_root, tmp_path / "a")
    b = run_small_active(copy.deepcopy(cfg), demo_root, tmp_path / "b")
    assert a[3].tries >= 1 and a[2] == b[2]  # the same queries at the same steps with the same u
    assert a[0] == b[0] and a[1] == b[1]  # demos and full episodes, byte for byte


def test_quickstart_metrics_are_identical_in_one_process_or_two_workers(tmp_path):
    from lerobot_safari.experiments.quickstart import QuickstartConfig, run_quickstart

    results = []
    for run, workers in (("a", 1), ("b", 2)):
        cfg = QuickstartConfig(
            output_dir=tmp_path / run,
            n_demos=3,
            n_heldout=1,
            n_seeds=2,
            n_test=3,
            train_steps=60,
            active_round=False,
            workers=workers,
        )
        summary = run_quickstart(cfg)
        results.append([(s["success"], s["episodes"], s["calibration"]) for s in summary["seeds"]])
    assert results[0] == results[1]
