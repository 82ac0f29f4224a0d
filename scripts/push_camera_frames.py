"""Save sample 32x32 camera frames of the Sawyer push task (the expert pushing, 4 seeds x 5 moments).

MUJOCO_GL=egl python scripts/push_camera_frames.py [--out docs/results/push_vision_frames.png]
"""

import argparse
from pathlib import Path

import imageio.v2 as imageio
import numpy as np

from lerobot_safari.envs.configs import SafariSawyerPushVisionEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import make_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("docs/results/push_vision_frames.png"))
    parser.add_argument("--scale", type=int, default=4)
    args = parser.parse_args()
    cfg = SafariSawyerPushVisionEnv()
    env, expert = make_env(cfg), make_expert(cfg.type)
    rows = []
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        frames = [obs["pixels"]]
        for step in range(60):
            obs, _, terminated, truncated, _ = env.step(expert(env.unwrapped.expert_state()))
            if step % 15 == 14:
                frames.append(obs["pixels"])
            if terminated or truncated:
                break
        frames += [frames[-1]] * (5 - len(frames))
        rows.append(np.concatenate(frames[:5], axis=1))
    env.close()
    grid = np.kron(np.concatenate(rows, axis=0), np.ones((args.scale, args.scale, 1), dtype=np.uint8))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    imageio.imwrite(args.out, grid)
    print(f"wrote {args.out}: rows = seeds 0-3, columns = steps 0, 15, 30, 45, 60 (or the last step)")


if __name__ == "__main__":
    main()
