"""Per task: scripted-expert success over N seeds, env steps/s (expert acting) and camera renders/s.

MUJOCO_GL=egl python scripts/bench_envs.py [--seeds 100]
"""

import argparse
import time

import numpy as np

from lerobot_safari.envs import ENV_CONFIGS
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import make_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=100)
    args = parser.parse_args()
    print(f"{'env type':28s} {'expert success':>15s} {'mean length':>12s} {'steps/s':>9s} {'renders/s':>10s}")
    print("(renders/s: the 32x32 camera for the vision task, 128x128 video frames otherwise)")
    for cls in ENV_CONFIGS:
        cfg = cls()
        env, expert = make_env(cfg), make_expert(cfg.type)
        successes, lengths, steps, start = [], [], 0, time.perf_counter()
        for seed in range(args.seeds):
            _, info = env.reset(seed=seed)
            done, length = False, 0
            while not done:
                _, _, terminated, truncated, info = env.step(expert(env.unwrapped.expert_state()))
                done, length = terminated or truncated, length + 1
            successes.append(info["is_success"])
            lengths.append(length)
            steps += length
        steps_per_s = steps / (time.perf_counter() - start)
        env.close()
        # Render speed: the 32x32 camera observation for the vision task, else the frames lerobot-eval writes.
        env = make_env(cfg, render=True)
        env.reset(seed=0)
        render = getattr(env.unwrapped, "camera_frame", env.render)
        start = time.perf_counter()
        for _ in range(50):
            render()
        renders = 50 / (time.perf_counter() - start)
        env.close()
        print(
            f"{cfg.type:28s} {100 * np.mean(successes):14.0f}% {np.mean(lengths):12.1f} {steps_per_s:9.0f} "
            f"{renders:10.0f}"
        )


if __name__ == "__main__":
    main()
