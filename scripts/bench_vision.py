"""Vision cost per control step on the push task: render (32x32), encode (batch 1), the whole env step.

MUJOCO_GL=egl OMP_NUM_THREADS=1 python scripts/bench_vision.py [--steps 300] [--output docs/results/speed/vision.json]
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from lerobot_safari.envs.configs import SafariSawyerPushVisionEnv
from lerobot_safari.envs.factory import make_env
from lerobot_safari.processor_safari import resize_frames
from lerobot_safari.vision import SafariConvAutoencoder


def median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return 1000 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--output", type=Path, default=Path("docs/results/speed/vision.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    env = make_env(SafariSawyerPushVisionEnv())
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    step_ms = median_ms(lambda: env.step(rng.uniform(-1, 1, 4).astype(np.float32)), args.steps)
    render_ms = median_ms(env.unwrapped.camera_frame, args.steps)
    env.close()
    encoder = SafariConvAutoencoder(32, 16, 32).eval()
    frame = torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        encode_ms = median_ms(lambda: encoder.encode(frame), args.steps)
        two_cams_ms = median_ms(lambda: encoder.encode(torch.rand(1, 2, 3, 32, 32)), args.steps)
        big = torch.rand(1, 2, 3, 480, 640)
        resize_ms = median_ms(lambda: resize_frames(big, 32), 50)
    result = {
        "env_step_ms (incl. 32x32 render)": step_ms,
        "render_32x32_ms": render_ms,
        "encode_ms_per_frame (batch 1)": encode_ms,
        "encode_two_cameras_ms (one call)": two_cams_ms,
        "resize_two_480x640_to_32_ms": resize_ms,
        "threads": 1,
        "command": " ".join(["python scripts/bench_vision.py", *sys.argv[1:]]),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
