"""Build single SAFARI envs (for recording and our own evaluation) from their LeRobot `EnvConfig`."""

import gymnasium as gym
from lerobot.configs import FeatureType
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION

from lerobot_safari.envs.configs import SafariEnvConfig


def make_safari_env(env_cfg: EnvConfig, render: bool = False) -> gym.Env:
    """One env of a `safari_*` env type; rendering only when asked (recording state needs none)."""
    if not isinstance(env_cfg, SafariEnvConfig):
        raise TypeError(f"Expected a safari_* env config, got env type {env_cfg.type!r}")
    kwargs = dict(env_cfg.gym_kwargs)
    if not render:
        kwargs["render_mode"] = None
    return gym.make(env_cfg.gym_id, disable_env_checker=True, **kwargs)


def dataset_features(env_cfg: EnvConfig, use_videos: bool = False) -> dict[str, dict]:
    """LeRobotDataset feature spec of an env: its raw keys renamed by `features_map` (agent_pos ->
    observation.state, pixels -> observation.image), float32 vectors for state and action, camera frames
    as `image` (PNG in parquet, lossless) or, with `use_videos`, `video` (MP4). Vectors name every dimension
    (`feature_names` of the env config: `gripper_pos.x`, `object0_pos.z`, `goal.y`, ...)."""
    features = {}
    names = getattr(env_cfg, "feature_names", {})
    for key, ft in env_cfg.features.items():
        name = env_cfg.features_map[key]
        if ft.type in (FeatureType.STATE, FeatureType.ENV, FeatureType.ACTION):
            dims = names.get(key)
            if dims is not None and len(dims) != ft.shape[0]:
                raise ValueError(
                    f"env type {env_cfg.type!r} names {len(dims)} dims of {key!r}, its shape is {ft.shape}"
                )
            features[name] = {
                "dtype": "float32",
                "shape": tuple(ft.shape),
                "names": list(dims) if dims else None,
            }
        elif ft.type is FeatureType.VISUAL:
            features[name] = {
                "dtype": "image",
                "shape": tuple(ft.shape),
                "names": ["height", "width", "channels"],
            }
        else:
            raise ValueError(f"Unsupported feature type {ft.type} for env key {key!r}")
    if ACTION not in features:
        raise ValueError(f"Env type {env_cfg.type!r} declares no '{ACTION}' feature")
    return features


def observation_to_frame(env_cfg: EnvConfig, observation: dict) -> dict:
    """Rename a raw env observation to dataset keys (agent_pos -> observation.state, ...)."""
    return {env_cfg.features_map[k]: v for k, v in observation.items() if k in env_cfg.features_map}
