"""Camera frames from random interaction: the data the paper's frozen vision autoencoder is trained on."""

import numpy as np
from lerobot.envs.configs import EnvConfig
from tqdm import tqdm

from lerobot_safari.envs.configs import TEST_SEEDS
from lerobot_safari.envs.factory import make_env


def collect_random_frames(
    env_cfg: EnvConfig, num_frames: int, seed: int, episode_steps: int = 50, action_std: float = 0.5
) -> np.ndarray:
    """Camera frames (num_frames, 3, S, S) float32 in [0, 1] from random interaction: temporally smoothed
    Gaussian actions from fresh starts (the data the paper's frozen vision autoencoder was trained on)."""
    env = make_env(env_cfg)
    rng = np.random.default_rng(seed)
    frames: list[np.ndarray] = []
    try:
        with tqdm(total=num_frames, desc="random interaction", unit="frame") as bar:
            while len(frames) < num_frames:
                observation, _ = env.reset(seed=int(rng.integers(2 * TEST_SEEDS.stop, 2**31 - 1)))
                action = np.zeros(4)
                for _ in range(episode_steps):
                    if "pixels" not in observation:
                        raise ValueError(f"env type {env_cfg.type!r} has no camera ('pixels') observation")
                    frames.append(observation["pixels"])
                    bar.update(1)
                    if len(frames) >= num_frames:
                        break
                    action = 0.7 * action + 0.3 * rng.normal(0.0, action_std * 2, 4)
                    observation, _, terminated, truncated, _ = env.step(
                        np.clip(action, -1, 1).astype(np.float32)
                    )
                    if terminated or truncated:
                        break
    finally:
        env.close()
    return np.stack(frames).transpose(0, 3, 1, 2).astype(np.float32) / 255.0
