"""SAFARI's simulated tasks: gymnasium ids `lerobot_safari/<Task>-v0` and LeRobot env types `safari_*`."""

import gymnasium as gym

from lerobot_safari.envs.configs import TEST_SEEDS, SafariEnvConfig, SafariFetchPickPlaceEnv

GYM_IDS = {"lerobot_safari/FetchPickAndPlace-v0": "lerobot_safari.envs.fetch:FetchPickAndPlaceEnv"}


def register_gym_envs() -> None:
    for env_id, entry_point in GYM_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


register_gym_envs()

__all__ = ["GYM_IDS", "TEST_SEEDS", "SafariEnvConfig", "SafariFetchPickPlaceEnv", "register_gym_envs"]
