"""lerobot_safari: the SAFARI policy (`--policy.type=safari`), the guarded policy (`safari_guard`: any LeRobot
policy acts, SAFARI judges and stops it) and the tasks (`--env.type=safari_*`).

Importing this package registers the policy configs, the LeRobot env types, the gymnasium ids and the
`safari_sim` robot type (a sim for `lerobot-rollout`).
"""

from lerobot_safari import (
    envs,  # noqa: F401  (registers env types and gym ids)
    record,  # noqa: F401  (registers the robot type safari_sim for lerobot-rollout)
)
from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.configuration_safari_guard import SafariGuardConfig
from lerobot_safari.modeling_safari import SafariPolicy
from lerobot_safari.processor_safari import make_safari_pre_post_processors

__all__ = ["SafariConfig", "SafariGuardConfig", "SafariPolicy", "make_safari_pre_post_processors"]
