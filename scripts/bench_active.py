"""Active-recording speed: episodes and frames per second of the active loop (`run_sim_active`), per task
and actor, on one CPU thread, with a fixed trained judge (no retraining) and the uncertainty gate.

    python scripts/bench_active.py [--tries 30] [--output docs/results/speed/active.json]

The same demos, judge and episode seeds for every run, so two versions of the code run the same episodes (the
query steps are printed with the figures: equal steps mean equal behaviour). Wall time includes committing
each episode to disk, as a user's recording does; the loop alone (`loop_ms_per_frame`: run_episode without
commits, the policy acting to the end, thread CPU time) shows what the actor and the judge cost.
"""

import argparse
import json
import logging
import shutil
import sys
import tempfile
import time
from pathlib import Path

import datasets
import torch

from lerobot_safari import SafariConfig
from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv, SafariFetchStackEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.record.active import ActiveConfig, SafariBundle, run_sim_active
from lerobot_safari.record.durable import DurableRecorder
from lerobot_safari.record.loop import record_expert_episodes
from lerobot_safari.training import train_and_calibrate

TASKS = {"pick_place": SafariFetchPickPlaceEnv, "stack": SafariFetchStackEnv}
REPO_ID = "local/bench_active"


def bench(task: str, actor: str, tries: int, work: Path) -> dict:
    env_cls = TASKS[task]
    root = work / f"{task}_demos"
    if not root.exists():
        recorder = DurableRecorder.create(REPO_ID, root, env_cls())
        try:
            record_expert_episodes(env_cls(), recorder, make_expert(env_cls().type), 12, range(0, 900), "t")
        finally:
            recorder.close()
    torch.manual_seed(0)
    trained = train_and_calibrate(
        SafariConfig(device="cpu"), REPO_ID, root, list(range(10)), [10, 11], 1500, seed=0, progress=False
    )
    bundle = SafariBundle(trained.policy, trained.preprocessor, trained.postprocessor)
    run_root = work / f"{task}_{actor}_run"
    shutil.copytree(root, run_root)
    active = ActiveConfig(retrain_every=0, max_tries=tries, actor=actor, initial_demos=0)
    torch.manual_seed(0)
    started = time.perf_counter()
    summary = run_sim_active(
        SafariConfig(device="cpu"), active, env_cls(perturb_steps=10), REPO_ID, run_root,
        work / f"{task}_{actor}_active", num_demos=10 * tries, seed=5000, pretrained=bundle,
    )  # fmt: skip
    wall = time.perf_counter() - started
    frames = sum(e.length for e in summary.episodes) + sum(
        e.expert_frames for e in summary.episodes if e.pool_of
    )
    return {
        "task": task,
        "actor": actor,
        "episodes": summary.tries,
        "frames": frames,
        "wall_s": round(wall, 2),
        "episodes_per_s": round(summary.tries / wall, 3),
        "frames_per_s": round(frames / wall, 1),
        "query_steps": [e.query_step for e in summary.episodes],
    }


def bench_loop(task: str, actor: str, episodes: int, work: Path) -> dict:
    """The record loop alone (no dataset commits): seconds per frame of run_episode with the actor and the
    judge of one SAFARI bundle, on one thread (CPU time of this thread)."""
    from lerobot_safari.record.gates import NeverGate
    from lerobot_safari.record.loop import run_episode, sim_devices
    from lerobot_safari.record.roles import make_roles

    torch.manual_seed(0)
    trained = train_and_calibrate(
        SafariConfig(device="cpu"), REPO_ID, work / f"{task}_demos", list(range(10)), [10, 11], 1500, seed=0,
        progress=False,
    )  # fmt: skip
    bundle = SafariBundle(trained.policy, trained.preprocessor, trained.postprocessor)
    devices = sim_devices(TASKS[task](perturb_steps=10), "t")
    actor_role, judge = make_roles(bundle, actor)
    frames, started = 0, time.thread_time()
    for seed in range(5000, 5000 + episodes):
        frames += run_episode(devices, NeverGate(), seed, actor_role, judge).length
    seconds = time.thread_time() - started
    devices.disconnect()
    return {
        "task": task,
        "actor": actor,
        "loop_frames": frames,
        "loop_ms_per_frame": round(1000 * seconds / frames, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--tries", type=int, default=30)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--actors", nargs="+", default=["bc", "hybrid"])
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)  # the torchcodec fallback notice
    datasets.disable_progress_bars()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for task in args.tasks:
            for actor in args.actors:
                rows.append(bench(task, actor, args.tries, Path(tmp)))
                rows[-1].update(bench_loop(task, actor, args.tries, Path(tmp)))
                print(json.dumps({k: v for k, v in rows[-1].items() if k != "query_steps"}), flush=True)
    out = {"command": " ".join(["python scripts/bench_active.py", *sys.argv[1:]]), "runs": rows}
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
