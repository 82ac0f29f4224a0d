"""Training throughput: `lerobot-train --policy.type=safari` (LeRobot's per-item loader, 0 and 2 workers) against
`safari-train` (the same flags and output folder, frames read once into memory), side by side: samples/s, data and
update seconds per step.

    python scripts/bench_train.py [--demos 50 --steps 400 --batch_size 64] [--output docs/results/speed/train.json]

Demos: `--demos` Fetch pick-and-place expert episodes (safari-record). lerobot-train's figures are its own log lines
(`updt_s`, `data_s`, `smp/s`, the mean over its log windows after the first); safari-train's come from its summary
line (the loop's samples/s, and the same counting the one-off reading of the frames).
"""

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
LOG = re.compile(r"updt_s:([\d.]+) data_s:([\d.]+) smp/s:([\d.]+)")
SUMMARY = re.compile(
    r"([\d.]+) samples/s \(([\d.]+) ms data, ([\d.]+) ms update per step; ([\d.]+) s reading (\d+) frames once\)"
)


def run(*args: str, cwd: Path) -> str:
    proc = subprocess.run([str(BIN / args[0]), *args[1:]], cwd=cwd, env=ENV, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{args[0]} failed:\n{proc.stderr[-3000:]}")
    return proc.stdout + proc.stderr


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--demos", type=int, default=50)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--batch_size", type=int, default=64)
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run("safari-record", "--env.type=safari_fetch_pick_place", "--dataset.repo_id=local/bench",
            "--dataset.root=demos", f"--dataset.num_episodes={args.demos}", cwd=tmp)  # fmt: skip
        flags = ["--policy.type=safari", "--dataset.repo_id=local/bench", "--dataset.root=demos",
                 f"--steps={args.steps}", f"--batch_size={args.batch_size}", f"--save_freq={args.steps}",
                 "--log_freq=50", "--seed=0", "--policy.device=cpu", "--policy.push_to_hub=false"]  # fmt: skip
        results = {}
        for workers in (0, 2):
            text = run(
                "lerobot-train", *flags, f"--num_workers={workers}", f"--output_dir=lt{workers}", cwd=tmp
            )
            windows = [tuple(map(float, m)) for m in LOG.findall(text)]
            windows = windows[1:]  # the first window holds the start-up
            results[f"lerobot-train, {workers} workers"] = {
                "samples_per_s": statistics.mean(w[2] for w in windows),
                "data_ms_per_step": 1e3 * statistics.mean(w[1] for w in windows),
                "update_ms_per_step": 1e3 * statistics.mean(w[0] for w in windows),
            }
        text = run("safari-train", *flags, "--num_workers=0", "--output_dir=st", cwd=tmp)
        rate, data_ms, update_ms, read_s, frames = SUMMARY.search(text).groups()
        reading = float(read_s)
        results["safari-train"] = {
            "samples_per_s": float(rate), "data_ms_per_step": float(data_ms), "update_ms_per_step": float(update_ms),
            "read_frames_s": reading, "frames": int(frames),
            "samples_per_s_with_reading": args.steps * args.batch_size
            / (args.steps * args.batch_size / float(rate) + reading),
        }  # fmt: skip
    base = results["lerobot-train, 2 workers"]["samples_per_s"]
    out = {
        "command": " ".join(["python scripts/bench_train.py", *sys.argv[1:]]),
        "demos": args.demos, "steps": args.steps, "batch_size": args.batch_size, "results": results,
        "speedup_vs_lerobot_train_2_workers": results["safari-train"]["samples_per_s"] / base,
        "speedup_with_reading_vs_lerobot_train_2_workers": results["safari-train"]["samples_per_s_with_reading"] / base,
    }  # fmt: skip
    print(json.dumps(out, indent=2))
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
