"""lerobot_safari: the SAFARI policy (`--policy.type=safari`) and its tasks (`--env.type=safari_*`).

Importing this package registers the policy config, the LeRobot env types and the gymnasium ids.
"""

from lerobot_safari import envs  # noqa: F401  (registers env types and gym ids)
from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.modeling_safari import SafariPolicy
from lerobot_safari.processor_safari import make_safari_pre_post_processors

__all__ = ["SafariConfig", "SafariPolicy", "make_safari_pre_post_processors"]
