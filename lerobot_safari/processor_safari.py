"""Pre- and post-processing of the SAFARI policy: LeRobot's registered steps plus two guards.

preprocessor:  rename -> add batch dim -> safari_input_check -> safari_resize_images -> device -> normalize
postprocessor: unnormalize -> safari_action_bounds -> cpu

`safari_input_check` turns a bad observation (a missing key, a wrong shape or dtype, NaN/inf, an empty
batch) into a ValueError that names the key and what was expected, before anything is computed on it.
`safari_resize_images` brings every camera frame, whatever its size, to the square size of the vision encoder
(area-averaged bilinear, antialiased). `safari_action_bounds` guarantees what leaves the policy: a finite action inside the range of the training
actions (per dimension, from the dataset statistics), never NaN, never beyond what the expert ever sent.
"""

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from lerobot.configs import FeatureType, NormalizationMode
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    ObservationProcessorStep,
    PolicyAction,
    PolicyActionProcessorStep,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
)
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines
from lerobot.utils.constants import ACTION
from torch.nn import functional

from lerobot_safari.configuration_safari import SafariConfig


@dataclass
@ProcessorStepRegistry.register(name="safari_input_check")
class SafariInputCheckStep(ObservationProcessorStep):
    """Refuse an observation the policy cannot act on, naming the key and what was expected.

    Attributes:
        shapes: each policy input and its shape without batch/time dims, e.g. {"observation.state": [28]}.
        visual: the camera keys (uint8 frames are accepted there, floats everywhere).
    """

    shapes: dict[str, list[int]] = field(default_factory=dict)
    visual: list[str] = field(default_factory=list)

    def observation(self, observation: dict) -> dict:
        for key, shape in self.shapes.items():
            if key not in observation:
                raise ValueError(
                    f"observation lacks '{key}' (expected a tensor of shape (B, {', '.join(map(str, shape))})); "
                    f"it has {sorted(k for k in observation if isinstance(k, str))}"
                )
            value = observation[key]
            expected = f"(B, {', '.join(map(str, shape))})"
            if not isinstance(value, torch.Tensor):
                raise ValueError(
                    f"'{key}' must be a torch.Tensor of shape {expected}, got {type(value).__name__}"
                )
            floating = value.is_floating_point() or (key in self.visual and value.dtype == torch.uint8)
            if not floating:
                raise ValueError(
                    f"'{key}' must be a floating-point tensor {expected}, got dtype {value.dtype}"
                )
            if key in self.visual:  # any frame size: safari_resize_images brings it to the encoder's
                if value.dim() < 4 or value.shape[-3] != 3:
                    raise ValueError(
                        f"'{key}' must be RGB frames of shape (B, 3, H, W), got {tuple(value.shape)}"
                    )
            elif value.dim() < len(shape) + 1 or list(value.shape[-len(shape) :]) != list(shape):
                raise ValueError(f"'{key}' must have shape {expected}, got {tuple(value.shape)}")
            if value.shape[0] == 0:
                raise ValueError(f"'{key}' is an empty batch (shape {tuple(value.shape)}); need B >= 1")
            if value.is_floating_point() and not torch.isfinite(value).all():
                bad = (
                    (~torch.isfinite(value))
                    .reshape(value.shape[0], -1)
                    .any(dim=1)
                    .nonzero()
                    .flatten()
                    .tolist()
                )
                raise ValueError(f"'{key}' contains NaN or inf (batch rows {bad}); refusing to act on it")
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"shapes": self.shapes, "visual": self.visual}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


def resize_frames(frames: torch.Tensor, size: int) -> torch.Tensor:
    """Camera frames (..., 3, H, W) (floats in [0, 1], or uint8) as floats (..., 3, size, size) in [0, 1]."""
    if frames.dtype == torch.uint8:
        frames = frames.float() / 255.0
    if tuple(frames.shape[-2:]) == (size, size):
        return frames
    lead = frames.shape[:-3]
    flat = frames.reshape(-1, *frames.shape[-3:]).float()
    out = functional.interpolate(
        flat, size=(size, size), mode="bilinear", antialias=True, align_corners=False
    )
    return out.clamp(0.0, 1.0).reshape(*lead, 3, size, size)


@dataclass
@ProcessorStepRegistry.register(name="safari_resize_images")
class SafariResizeImagesStep(ObservationProcessorStep):
    """Resize the camera frames to the vision encoder's input size (any camera resolution works).

    Attributes:
        keys: the camera keys; size: the square side the encoder expects (SafariConfig.vision_image_size).
    """

    keys: list[str] = field(default_factory=list)
    size: int = 32

    def observation(self, observation: dict) -> dict:
        out = dict(observation)
        for key in self.keys:
            if key in out:
                out[key] = resize_frames(out[key], self.size)
        return out

    def get_config(self) -> dict[str, Any]:
        return {"keys": self.keys, "size": self.size}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        obs = features.get(PipelineFeatureType.OBSERVATION, {})
        for key in self.keys:
            if key in obs:
                obs[key] = PolicyFeature(obs[key].type, (3, self.size, self.size))
        return features


@dataclass
@ProcessorStepRegistry.register(name="safari_action_bounds")
class SafariActionBoundsStep(PolicyActionProcessorStep):
    """Clamp (unnormalized) actions to [low, high] per dimension; a non-finite action is an error.

    Attributes:
        low, high: per-dimension bounds (the min and max of the training actions); None: no clamping.
    """

    low: list[float] | None = None
    high: list[float] | None = None

    def action(self, action: PolicyAction) -> PolicyAction:
        if not torch.isfinite(action).all():
            raise FloatingPointError(f"refusing to output a non-finite action {action.tolist()}")
        if self.low is None or self.high is None:
            return action
        low = torch.as_tensor(self.low, dtype=action.dtype, device=action.device)
        high = torch.as_tensor(self.high, dtype=action.dtype, device=action.device)
        if action.shape[-1] != low.shape[0]:
            raise ValueError(f"action has {action.shape[-1]} dimensions, the bounds have {low.shape[0]}")
        return torch.maximum(torch.minimum(action, high), low)

    def get_config(self) -> dict[str, Any]:
        return {"low": self.low, "high": self.high}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


def action_bounds(dataset_stats: dict | None) -> tuple[list[float] | None, list[float] | None]:
    """The min and max of the training actions, from the dataset statistics (None without them)."""
    stats = (dataset_stats or {}).get(ACTION)
    if not stats or "min" not in stats or "max" not in stats:
        return None, None
    low = torch.as_tensor(stats["min"], dtype=torch.float32).flatten().tolist()
    high = torch.as_tensor(stats["max"], dtype=torch.float32).flatten().tolist()
    return low, high


def floored_state_stats(config: SafariConfig, dataset_stats: dict | None) -> dict | None:
    """The statistics with every state dim that barely varied in training (std below `config.state_std_floor`
    x the median std of its feature's varying dims; constant dims included) scaled by that median instead
    (observation.state, observation.environment_state; mean/std normalization only).

    The policy and its processors both normalize with the result, so they agree. Idempotent: a saved policy's
    statistics come back unchanged.
    """
    if not dataset_stats or config.state_std_floor == 0:
        return dataset_stats
    out = dict(dataset_stats)
    for key, ft in (config.input_features or {}).items():
        mode = config.normalization_mapping.get(ft.type.value)
        if ft.type not in (FeatureType.STATE, FeatureType.ENV) or mode is not NormalizationMode.MEAN_STD:
            continue
        if "std" not in dataset_stats.get(key, {}):
            continue
        std = torch.as_tensor(dataset_stats[key]["std"], dtype=torch.float64)
        if not (std > 0).any():
            continue
        typical = std[std > 0].median()
        floored = torch.where(std < config.state_std_floor * typical, typical, std)
        original = dataset_stats[key]["std"]
        if isinstance(original, torch.Tensor):
            floored = floored.to(original.dtype)
        else:
            floored = floored.numpy().astype(np.asarray(original).dtype)
        out[key] = {**dataset_stats[key], "std": floored}
    return out


def make_safari_pre_post_processors(
    config: SafariConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """LeRobot's default steps (whose names lerobot-eval and fine-tuning override: `device_processor`,
    `rename_observations_processor`, `normalizer_processor`, `unnormalizer_processor`) plus the input check
    and the action bounds."""
    dataset_stats = floored_state_stats(config, dataset_stats)
    s = make_default_policy_processor_steps(config, dataset_stats)
    check = SafariInputCheckStep(
        shapes={k: list(ft.shape) for k, ft in config.input_features.items()},
        visual=[k for k, ft in config.input_features.items() if ft.type is FeatureType.VISUAL],
    )
    resize = SafariResizeImagesStep(keys=config.image_keys, size=config.vision_image_size)
    low, high = action_bounds(dataset_stats)
    return make_policy_processor_pipelines(
        input_steps=[s.rename_observations, s.add_batch_dim, check, resize, s.to_device, s.normalize],
        output_steps=[s.unnormalize, SafariActionBoundsStep(low, high), s.to_cpu],
    )
