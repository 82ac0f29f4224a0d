"""What a recorded frame holds: the dataset features of a sim or a hardware robot, and a frame as a policy batch.

Sims write their env keys renamed by the env config's `features_map`; hardware robots write what lerobot-record
writes (one named float per joint, one image feature per camera). Active episodes add who acted
(`intervention`, as LeRobot's DAgger rollouts write it) and the judge's u (`uncertainty`).
"""

import numpy as np
import torch
from lerobot.configs import FeatureType
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STR
from lerobot.utils.feature_utils import build_dataset_frame, hw_to_dataset_features

from lerobot_safari.envs.factory import action_names, dataset_features, observation_to_frame

EPISODE_SEED = "episode_seed"  # per-frame int64: the env seed of the episode (not a policy input)
INTERVENTION = "intervention"  # per-frame bool (1,): the expert acted (LeRobot's DAgger rollout column)
UNCERTAINTY = "uncertainty"  # per-frame float32 (1,): the judge's u(s_t)
# In memory only (never written): the expert's action at a state the policy acted in (`label_prefix`).
EXPERT_LABEL = "expert_label"


def record_features(env_cfg: EnvConfig, use_videos: bool = False) -> dict[str, dict]:
    """The env's dataset features plus the episode seed."""
    return {
        **dataset_features(env_cfg, use_videos),
        EPISODE_SEED: {"dtype": "int64", "shape": (1,), "names": None},
    }


def rollout_features(demo_features: dict[str, dict]) -> dict[str, dict]:
    """Features of the full active episodes: the demos' features plus who acted and u at every frame."""
    return {
        **demo_features,
        INTERVENTION: {"dtype": "bool", "shape": (1,), "names": None},
        UNCERTAINTY: {"dtype": "float32", "shape": (1,), "names": None},
    }


class SimFrames:
    """Dataset frames of a sim robot (any env type): the raw env keys renamed by the env config's `features_map`."""

    def __init__(self, env_cfg: EnvConfig, use_videos: bool = False):
        self.features = record_features(env_cfg, use_videos)
        self.env_cfg = env_cfg
        self.action_names = action_names(env_cfg)

    def frame(self, observation: dict) -> dict[str, np.ndarray]:
        return observation_to_frame(self.env_cfg, observation)


class RobotFrames:
    """Dataset frames of a LeRobot hardware robot, as lerobot-record writes them (one named float per joint
    in observation.state, one image feature per camera)."""

    def __init__(self, robot, use_videos: bool = True):
        self.features = {
            **hw_to_dataset_features(robot.action_features, ACTION, use_videos),
            **hw_to_dataset_features(robot.observation_features, OBS_STR, use_videos),
        }
        self.action_names = tuple(self.features[ACTION]["names"])

    def frame(self, observation: dict) -> dict[str, np.ndarray]:
        return build_dataset_frame(self.features, observation, prefix=OBS_STR)


def policy_batch(frame: dict[str, np.ndarray], input_features: dict) -> dict[str, torch.Tensor]:
    """The policy inputs of one dataset frame as a batch of one, as LeRobot's dataset would return them:
    vectors float32 (1, D), camera frames float32 (1, 3, H, W) in [0, 1]."""
    batch = {}
    for key, ft in input_features.items():
        if key not in frame:
            raise KeyError(f"the policy needs the input '{key}', the robot's frame has {sorted(frame)}")
        value = torch.as_tensor(np.asarray(frame[key]))
        if ft.type is FeatureType.VISUAL:
            value = value.permute(2, 0, 1).float() / 255.0 if value.dtype == torch.uint8 else value.float()
        batch[key] = value.float().unsqueeze(0)
    return batch
