"""Build single envs of any LeRobot env type (ours, LeRobot's own, or a `lerobot_env_*` plugin) for recording,
calibration and our own evaluation, and check what they return against their `EnvConfig`."""

import dataclasses
import importlib

import gymnasium as gym
import numpy as np
from lerobot.configs import FeatureType
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION

from lerobot_safari.envs.configs import SafariEnvConfig


def make_env(env_cfg: EnvConfig, render: bool = False) -> gym.Env:
    """One env of any registered LeRobot env type, built as LeRobot's `EnvConfig.create_envs` builds each of its
    vector envs (`gym.make(env_cfg.gym_id, **env_cfg.gym_kwargs)`, importing `env_cfg.package_name` when the gym
    id is not registered yet). SAFARI's own sims render only when asked (recording state needs none)."""
    kwargs = dict(env_cfg.gym_kwargs)
    if isinstance(env_cfg, SafariEnvConfig) and not render:
        kwargs["render_mode"] = None
    if env_cfg.gym_id not in gym.registry:
        try:
            importlib.import_module(env_cfg.package_name)
        except ModuleNotFoundError as e:
            raise ValueError(
                f"env type {env_cfg.type!r}: its package {env_cfg.package_name!r} is not importable (install it, "
                "or name it with --env.discover_packages_path=...)"
            ) from e
        if env_cfg.gym_id not in gym.registry:
            raise ValueError(
                f"env type {env_cfg.type!r}: gym id {env_cfg.gym_id!r} is not registered after importing "
                f"{env_cfg.package_name!r}"
            )
    return gym.make(env_cfg.gym_id, disable_env_checker=True, **kwargs)


def perturb_steps(env_cfg: EnvConfig) -> int:
    """The random actions before each start (SAFARI's sims' `perturb_steps`; 0 for an env type without it)."""
    return getattr(env_cfg, "perturb_steps", 0)


def nominal_starts(env_cfg: EnvConfig) -> EnvConfig:
    """`env_cfg` with unperturbed starts (itself for an env type that has no `perturb_steps`)."""
    return dataclasses.replace(env_cfg, perturb_steps=0) if perturb_steps(env_cfg) else env_cfg


def env_cli_args(env_cfg: EnvConfig) -> list[str]:
    """The `--env.*` flags that rebuild `env_cfg` in a LeRobot command (lerobot-eval, safari-guard): its type,
    every scalar field that differs from the type's default, and the package that registers a type from outside
    LeRobot and SAFARI (`--env.discover_packages_path`, as a user names it). A config those flags do not
    rebuild (a non-scalar field set by hand) is a clear error naming the field."""
    cls = type(env_cfg)
    default = cls()
    scalars = {
        f.name: getattr(env_cfg, f.name)
        for f in dataclasses.fields(env_cfg)
        if f.init
        and isinstance(getattr(env_cfg, f.name), bool | int | float | str | None)
        and getattr(env_cfg, f.name) != getattr(default, f.name)
    }
    rebuilt = cls(**scalars)
    for f in dataclasses.fields(env_cfg):
        if getattr(rebuilt, f.name) != getattr(env_cfg, f.name):
            raise ValueError(
                f"env type {env_cfg.type!r}: field {f.name!r} = {getattr(env_cfg, f.name)!r} is not what its "
                "scalar fields on a command line give; set it through them"
            )
    args = [f"--env.type={env_cfg.type}"]
    module = cls.__module__.split(".")[0]
    if module not in ("lerobot", "lerobot_safari"):
        args.append(f"--env.discover_packages_path={module}")
    return args + [f"--env.{name}={value}" for name, value in scalars.items()]


def env_success(env_type: str, info: dict) -> bool:
    """Whether the episode is solved, read as lerobot-eval reads it: `info["is_success"]`."""
    if "is_success" not in info:
        raise ValueError(
            f"env type {env_type!r} reports no info['is_success'] (its info keys: {sorted(info)}); SAFARI reads "
            "success as lerobot-eval does: return it from reset() and step()"
        )
    return bool(info["is_success"])


def check_observation(env_cfg: EnvConfig, observation) -> dict:
    """`observation`, if it holds every raw key the env config declares with the declared shape; else a clear
    error naming the key and the shapes (SAFARI reads what `features` says, renamed by `features_map`)."""
    if not isinstance(observation, dict):
        raise ValueError(
            f"env type {env_cfg.type!r} returned a {type(observation).__name__} observation; SAFARI reads a dict "
            f"with the keys its EnvConfig declares ({sorted(k for k in env_cfg.features if k != ACTION)})"
        )
    for key, ft in env_cfg.features.items():
        if key == ACTION:
            continue
        if key not in observation:
            raise ValueError(
                f"env type {env_cfg.type!r}: the observation lacks {key!r} (declared in its EnvConfig features, "
                f"shape {tuple(ft.shape)}); it has {sorted(observation)}"
            )
        shape = np.shape(observation[key])
        if shape != tuple(ft.shape):
            raise ValueError(
                f"env type {env_cfg.type!r}: observation {key!r} has shape {shape}, its EnvConfig declares "
                f"{tuple(ft.shape)}"
            )
    return observation


def action_names(env_cfg: EnvConfig) -> tuple[str, ...]:
    """The names of the env's action dims (the config's `feature_names`, else `action.0`, `action.1`, ...)."""
    if ACTION not in env_cfg.features:
        raise ValueError(f"env type {env_cfg.type!r} declares no {ACTION!r} feature")
    names = getattr(env_cfg, "feature_names", {}).get(ACTION)
    return tuple(names) if names else tuple(f"action.{i}" for i in range(env_cfg.features[ACTION].shape[0]))


def task_description(env_cfg: EnvConfig, env: gym.Env) -> str:
    """The env's task string as lerobot-eval reads it (`task_description`, else `task`), else the env type."""
    for attribute in ("task_description", "task"):
        value = getattr(env.unwrapped, attribute, None)
        if isinstance(value, str) and value:
            return value
    return env_cfg.task or env_cfg.type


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
    """Rename a raw env observation to dataset keys (agent_pos -> observation.state, ...), float vectors as float32
    (the dataset's dtype; an env may return float64)."""
    return {
        env_cfg.features_map[k]: (
            v.astype(np.float32) if np.issubdtype(np.asarray(v).dtype, np.floating) else v
        )
        for k, v in ((k, np.asarray(v)) for k, v in observation.items())
        if k in env_cfg.features_map
    }
