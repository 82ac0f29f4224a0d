"""Crash study: SIGKILL `safari-record` at random moments, check that no finished episode is lost, resume.

For each mode (passive, dart, active): start the real CLI, kill it with SIGKILL after a random delay (for
the active mode the delays reach into training and calibration), then check the dataset on disk: it loads
(after `recover_dataset`, which `--resume=true` runs), every episode committed before the kill is still
there and readable, seeds are never reused; then resume and go on. Finally let the last run finish and
check the counts. Results (per kill: delay, what was running, episodes before and after) go to JSON.
"""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import trange

from lerobot_safari.experiments.made_by import made_by
from lerobot_safari.record.durable import COMMIT_FILE, EPISODE_SEED, committed_episodes, recover_dataset


@dataclass
class CrashStudyConfig:
    study: str = "crash"  # the study this config runs (`safari-experiment --config_path=...`)
    modes: list[str] = field(default_factory=lambda: ["passive", "dart", "active"])
    kills: int = 20  # per mode
    # Random delay before each SIGKILL, seconds (uniform); the active mode's upper bound covers training.
    min_delay_s: float = 1.0
    max_delay_s: float = 8.0
    max_delay_active_s: float = 20.0
    active_demos: int = 6
    active_train_steps: int = 300
    work_dir: Path = Path("outputs/crash_study")
    output: Path = Path("docs/results/crash/results.json")
    seed: int = 0


def command(mode: str, root: Path, cfg: CrashStudyConfig, resume: bool) -> list[str]:
    exe = str(Path(sys.executable).parent / "safari-record")
    args = [
        exe,
        "--env.type=safari_fetch_pick_place",
        "--dataset.repo_id=local/crash",
        f"--dataset.root={root}",
    ]
    if mode == "active":
        args += [
            "--mode=active",
            "--env.perturb_steps=10",
            "--active.initial_demos=5",
            "--active.n_heldout=1",
            f"--active.train_steps={cfg.active_train_steps}",
            f"--dataset.num_episodes={cfg.active_demos}",
        ]
    else:
        args += [f"--mode={mode}", "--dataset.num_episodes=1000"]
    if resume:
        args.append("--resume=true")
    return args


def check_dataset(root: Path) -> dict:
    """Load the dataset as a user would after a crash; every episode readable, seeds unique."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

    recover_dataset(root)
    if committed_episodes(root) == 0:
        # Killed after the dataset was created, before its first episode: LeRobot cannot open a dataset
        # without data for reading (it would go to the Hub), so check its metadata and that no data is left.
        meta = LeRobotDatasetMetadata("local/crash", root=root)
        no_data = not any((root / "data").rglob("*.parquet"))
        return {"episodes": meta.total_episodes, "frames": meta.total_frames,
                "readable": meta.total_episodes == 0 and no_data, "seeds_unique": True}  # fmt: skip
    dataset = LeRobotDataset("local/crash", root=root)
    data = dataset.hf_dataset.with_format("numpy")
    episodes = np.asarray(data["episode_index"])
    seeds = np.asarray(data[EPISODE_SEED]).ravel()
    per_episode = [int(seeds[episodes == e][0]) for e in range(dataset.meta.total_episodes)]
    readable = len(dataset) == dataset.meta.total_frames and (len(dataset) == 0 or dataset[len(dataset) - 1])
    return {
        "episodes": dataset.meta.total_episodes,
        "frames": dataset.meta.total_frames,
        "readable": bool(readable),
        "seeds_unique": len(per_episode) == len(set(per_episode)),
    }


def phase(root: Path) -> str:
    """What the active run was doing (best effort, from the files it leaves)."""
    out = root.parent / f"{root.name}_active"
    if any(out.glob("checkpoints/*.tmp")):
        return "writing a checkpoint"
    if not (out / "active_state.json").exists():
        return "initial demos"
    return "active episodes or training"


def crash_mode(mode: str, cfg: CrashStudyConfig, rng: np.random.Generator) -> dict:
    root = cfg.work_dir / mode / "demos"
    for path in (root, root.parent / f"{root.name}_active"):
        if path.exists():
            import shutil

            shutil.rmtree(path)
    root.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "HF_HUB_OFFLINE": "1"}
    kills, lost = [], 0
    high = cfg.max_delay_active_s if mode == "active" else cfg.max_delay_s
    for k in trange(cfg.kills, desc=f"SIGKILL {mode}"):
        resume = root.exists() and (root / COMMIT_FILE).exists()
        proc = subprocess.Popen(
            command(mode, root, cfg, resume), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        delay = float(rng.uniform(cfg.min_delay_s, high))
        deadline = time.time() + delay
        before = committed_episodes(root)
        while time.time() < deadline and proc.poll() is None:
            before = committed_episodes(root)
            time.sleep(0.01)
        doing = phase(root) if mode == "active" else "recording"
        finished_early = proc.poll() is not None
        if not finished_early:
            proc.send_signal(signal.SIGKILL)
        proc.wait()
        error = proc.stderr.read().decode()[-500:] if finished_early and proc.returncode != 0 else ""
        state = check_dataset(root) if (root / COMMIT_FILE).exists() else {"episodes": 0, "readable": True}
        lost += max(0, before - state["episodes"])
        kills.append({"kill": k, "delay_s": delay, "phase": doing, "committed_before": before, **state,
                      "exited_by_itself": finished_early, "returncode": proc.returncode, "error": error})  # fmt: skip
    # Let the last resumed run finish (the active phase to its target; passive/dart: 2 more episodes).
    # (Every kill may have come before the dataset existed, on a slow machine: then the last run starts it.)
    final_cmd = command(mode, root, cfg, resume=root.exists() and (root / COMMIT_FILE).exists())
    if mode != "active":
        final_cmd = [
            a if not a.startswith("--dataset.num_episodes") else "--dataset.num_episodes=2" for a in final_cmd
        ]
    done = subprocess.run(final_cmd, env=env, capture_output=True, text=True)
    final = check_dataset(root)
    return {
        "mode": mode,
        "kills": kills,
        "finished_episodes_lost": lost,
        "final_run_returncode": done.returncode,
        "final_run_error": done.stderr[-800:] if done.returncode else "",
        "final": final,
        "failed_kills": [
            k for k in kills if not k["readable"] or not k.get("seeds_unique", True) or k["error"]
        ],
    }


def run_crash_study(cfg: CrashStudyConfig) -> dict:
    rng = np.random.default_rng(cfg.seed)
    results = {"command": made_by(), "modes": {}}
    for mode in cfg.modes:
        results["modes"][mode] = crash_mode(mode, cfg, rng)
        r = results["modes"][mode]
        print(
            f"{mode}: {len(r['kills'])} kills, {r['finished_episodes_lost']} finished episodes lost, "
            f"{len(r['failed_kills'])} bad states; final run rc={r['final_run_returncode']}, final {r['final']}"
        )
    cfg.output.parent.mkdir(parents=True, exist_ok=True)
    cfg.output.write_text(json.dumps(results, indent=2))
    return results
