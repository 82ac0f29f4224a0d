"""The policy's normalization as LeRobot computes it, in one place for the policy and its processors.

`floored_state_stats` mends the statistics of state dims that barely varied in training; `affine_normalization`
turns statistics into LeRobot's raw -> normalized map (the safe action of a stop is defined in raw units);
`action_bounds` is the range of the training actions that the postprocessor clamps to.
"""

import numpy as np
import torch
from lerobot.configs import FeatureType, NormalizationMode
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_safari.configuration_safari import SafariConfig


def floored_state_stats(config: SafariConfig, dataset_stats: dict | None) -> dict | None:
    """The statistics with every state dim that barely varied in training (std below `config.state_std_floor`
    x the median std of its feature's varying dims; constant dims included) scaled by that median instead
    (observation.state, observation.environment_state; mean/std normalization only); with
    `config.state_std_floor_axes`, a named axis first by its siblings (`axis_floored_stats`).

    The policy and its processors both normalize with the result, so they agree. Idempotent: a saved policy's
    statistics come back unchanged.
    """
    if not dataset_stats or config.state_std_floor == 0:
        return dataset_stats
    out = axis_floored_stats(config, dict(dataset_stats), config.state_names)
    for key, ft in (config.input_features or {}).items():
        mode = config.normalization_mapping.get(ft.type.value)
        if ft.type not in (FeatureType.STATE, FeatureType.ENV) or mode is not NormalizationMode.MEAN_STD:
            continue
        if "std" not in out.get(key, {}):
            continue
        std = torch.as_tensor(out[key]["std"], dtype=torch.float64)
        if not (std > 0).any():
            continue
        typical, barely = barely_varied(std, config.state_std_floor)
        floored = torch.where(barely, typical, std)
        out[key] = {**out[key], "std": like_original(floored, out[key]["std"])}
    return out


def barely_varied(std: Tensor, floor: float) -> tuple[Tensor, Tensor]:
    """(the median std of the varying dims, the mask of dims whose std is below `floor` x that median)."""
    typical = std[std > 0].median() if (std > 0).any() else torch.zeros((), dtype=std.dtype)
    return typical, std < floor * typical


AXES = ("x", "y", "z")


def axis_floored_stats(
    config: SafariConfig, dataset_stats: dict | None, names: dict[str, list[str]]
) -> dict | None:
    """The statistics with every state dim that barely varied (as `barely_varied` finds it) and is named
    `<vector>.<axis>` (axis x, y or z) scaled by the median std of its sibling axes that varied: a goal height
    that 4 demos left at the table, or a cube never lifted in them, then reads on the scale of the same
    vector's horizontal spread. Dims without such siblings are left to `floored_state_stats` (feature median).
    `names`: per state feature, one name per dim (the dataset's feature names). Off with
    `config.state_std_floor_axes=False` or `state_std_floor=0`; idempotent."""
    if not dataset_stats or config.state_std_floor == 0 or not config.state_std_floor_axes:
        return dataset_stats
    out = dict(dataset_stats)
    for key, dim_names in names.items():
        if key not in dataset_stats or "std" not in dataset_stats[key] or not dim_names:
            continue
        original = dataset_stats[key]["std"]
        std = torch.as_tensor(original, dtype=torch.float64).flatten()
        if len(dim_names) != std.numel() or not (std > 0).any():
            continue
        _, barely = barely_varied(std, config.state_std_floor)
        vectors: dict[str, list[int]] = {}
        for i, name in enumerate(dim_names):
            vector, _, axis = str(name).rpartition(".")
            if vector and axis in AXES:
                vectors.setdefault(vector, []).append(i)
        floored = std.clone()
        for dims in vectors.values():
            varied = [i for i in dims if not barely[i]]
            if not varied:
                continue
            sibling = torch.quantile(std[varied], 0.5)
            for i in dims:
                if barely[i]:
                    floored[i] = sibling
        out[key] = {**dataset_stats[key], "std": like_original(floored, original)}
    return out


def like_original(std: Tensor, original) -> Tensor | np.ndarray:
    """`std` (float64, any shape of the same size) in the shape, dtype and array type of `original`."""
    shape = np.asarray(original).shape
    if isinstance(original, torch.Tensor):
        return std.reshape(shape).to(original.dtype)
    return std.reshape(shape).numpy().astype(np.asarray(original).dtype)


INSTANCE_SCALE_DIMS = ("barely_varied", "all")


def instance_floored_stats(
    config: SafariConfig, dataset_stats: dict, instance_std: dict | None, dims: str = "barely_varied"
) -> dict:
    """The statistics with state dims scaled at least by their spread over task instances: `instance_std`, per
    state feature, the std of each dim over the initial states of several task instances (what the robot sees
    at each instance's start, before anyone acts, so no demo is needed). A between-instance difference (another
    goal, another object position) then reads as about one std, however few demos were trained on, where the
    training std of one or two demos makes it tens to 10^15 stds.

    dims="barely_varied": only the dims `floored_state_stats` would floor (std below `state_std_floor` x the
    feature's median), scaled by the larger of the two floors; "all": every dim's std at least its spread."""
    if dims not in INSTANCE_SCALE_DIMS:
        raise ValueError(f"instance scale dims must be one of {INSTANCE_SCALE_DIMS}, got {dims!r}")
    if not dataset_stats or not instance_std:
        return dataset_stats
    out = dict(dataset_stats)
    for key, spread in instance_std.items():
        if key not in dataset_stats or "std" not in dataset_stats[key]:
            continue
        original = dataset_stats[key]["std"]
        std = torch.as_tensor(original, dtype=torch.float64).flatten()
        spread = torch.as_tensor(spread, dtype=torch.float64).flatten()
        if spread.shape != std.shape:
            raise ValueError(f"instance_std[{key!r}] has {spread.numel()} dims, the dataset's {std.numel()}")
        if dims == "all":
            scaled = torch.maximum(std, spread)
        else:
            typical, barely = barely_varied(std, config.state_std_floor)
            scaled = torch.where(barely, torch.maximum(spread, typical), std)
        out[key] = {**dataset_stats[key], "std": like_original(scaled, original)}
    return out


def affine_normalization(stats: dict, mode, like: Tensor) -> tuple[Tensor, Tensor]:
    """(shift, scale) with normalized = (raw - shift) / scale, as LeRobot's NormalizerProcessorStep computes
    for MEAN_STD, MIN_MAX and IDENTITY (eps 1e-8); NaN (the "not set yet" marker) where statistics are missing."""
    nan = torch.full_like(like, float("nan"))

    def get(name):
        return torch.as_tensor(stats[name], dtype=like.dtype).flatten() if name in stats else nan

    name = getattr(mode, "value", mode)
    if name == "MEAN_STD":
        return get("mean"), get("std") + 1e-8
    if name == "MIN_MAX":
        low, high = get("min"), get("max")
        half = (high - low) / 2
        return (high + low) / 2, torch.where(half == 0, torch.full_like(half, 1e-8), half)
    if name == "IDENTITY":
        return torch.zeros_like(like), torch.ones_like(like)
    return nan, nan


def action_bounds(dataset_stats: dict | None) -> tuple[list[float] | None, list[float] | None]:
    """The min and max of the training actions, from the dataset statistics (None without them)."""
    stats = (dataset_stats or {}).get(ACTION)
    if not stats or "min" not in stats or "max" not in stats:
        return None, None
    low = torch.as_tensor(stats["min"], dtype=torch.float32).flatten().tolist()
    high = torch.as_tensor(stats["max"], dtype=torch.float32).flatten().tolist()
    return low, high
