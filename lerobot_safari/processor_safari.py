"""Pre- and post-processing of the SAFARI policy, built only from LeRobot's registered processor steps."""

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_safari.configuration_safari import SafariConfig


def make_safari_pre_post_processors(
    config: SafariConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """LeRobot's default pipelines: rename -> add batch dim -> device -> normalize (mean/std), and
    unnormalize -> cpu. The step names (`rename_observations_processor`, `device_processor`,
    `normalizer_processor`, `unnormalizer_processor`) are those lerobot-eval and fine-tuning override.
    """
    return make_default_pre_post_processors(config, dataset_stats)
