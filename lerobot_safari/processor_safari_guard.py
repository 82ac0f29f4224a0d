"""The guarded policy's own processors: batch, rename and device only (the steps lerobot-eval and
lerobot-rollout override by name). The actor and the judge normalize inside the guard with their own."""

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines

from lerobot_safari.configuration_safari_guard import SafariGuardConfig


def make_safari_guard_pre_post_processors(
    config: SafariGuardConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """rename -> add batch dim -> device -> normalize (identity), and unnormalize (identity) -> CPU: raw
    units both ways, with every step name that LeRobot's commands override present."""
    s = make_default_policy_processor_steps(config, None)
    return make_policy_processor_pipelines(
        input_steps=[s.rename_observations, s.add_batch_dim, s.to_device, s.normalize],
        output_steps=[s.unnormalize, s.to_cpu],
    )
