"""SAFARI's simulated tasks: gymnasium ids `lerobot_safari/<Task>-v0` and LeRobot env types `safari_*`."""

import gymnasium as gym

from lerobot_safari.envs.configs import (
    TEST_SEEDS,
    SafariEnvConfig,
    SafariFetchPickPlaceEnv,
    SafariFetchStackEnv,
    SafariSawyerNutPegEnv,
    SafariSawyerPushVisionEnv,
)

GYM_IDS = {
    "lerobot_safari/FetchPickAndPlace-v0": "lerobot_safari.envs.fetch:FetchPickAndPlaceEnv",
    "lerobot_safari/FetchStack-v0": "lerobot_safari.envs.fetch:FetchStackEnv",
    "lerobot_safari/SawyerNutPeg-v0": "lerobot_safari.envs.metaworld:SawyerNutPegEnv",
    "lerobot_safari/SawyerPushVision-v0": "lerobot_safari.envs.metaworld:SawyerPushVisionEnv",
}
ENV_CONFIGS = [SafariFetchPickPlaceEnv, SafariFetchStackEnv, SafariSawyerNutPegEnv, SafariSawyerPushVisionEnv]


def register_gym_envs() -> None:
    for env_id, entry_point in GYM_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


register_gym_envs()

__all__ = [
    "ENV_CONFIGS",
    "GYM_IDS",
    "TEST_SEEDS",
    "SafariEnvConfig",
    "SafariFetchPickPlaceEnv",
    "SafariFetchStackEnv",
    "SafariSawyerNutPegEnv",
    "SafariSawyerPushVisionEnv",
    "register_gym_envs",
]
