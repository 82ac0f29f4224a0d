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

import torch
from lerobot.configs import FeatureType
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    ObservationProcessorStep,
    PolicyAction,
    PolicyActionProcessorStep,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
)
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines
from torch.nn import functional

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.inputs import check_input
from lerobot_safari.normalization import action_bounds, floored_state_stats  # noqa: F401  (re-exported)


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
            check_input(observation, key, tuple(shape), visual=key in self.visual)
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
