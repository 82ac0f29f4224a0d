"""lerobot_safari: the SAFARI policy (`--policy.type=safari`), the guarded policy (`safari_guard`: any LeRobot
policy acts, SAFARI judges and stops it) and the tasks (`--env.type=safari_*`).

`register()` registers the policy configs, the LeRobot env types, the gymnasium ids and the `safari_sim` robot
type (a sim for `lerobot-rollout`); LeRobot's plugin discovery calls it (`lerobot_policy_safari`), and so does
the first use of a name exported here (`from lerobot_safari import SafariPolicy`). Importing the package itself
loads nothing (no torch), so that a command can set CPU-kernel variables first (`lerobot_safari.kernels`).
"""

import importlib

_EXPORTS = {
    "SafariConfig": "lerobot_safari.configuration_safari",
    "SafariGuardConfig": "lerobot_safari.configuration_safari_guard",
    "SafariJudge": "lerobot_safari.judge",
    "SafariPolicy": "lerobot_safari.modeling_safari",
    "SafariGuardPolicy": "lerobot_safari.modeling_safari_guard",
    "make_safari_pre_post_processors": "lerobot_safari.processor_safari",
}
__all__ = [*_EXPORTS, "register"]


def register() -> None:
    """Register the `safari` and `safari_guard` policy types and their processor steps, the `safari_*` env types
    and gym ids, and the `safari_sim` robot type (idempotent)."""
    for module in (
        "lerobot_safari.configuration_safari",
        "lerobot_safari.configuration_safari_guard",
        "lerobot_safari.processor_safari",  # the processor steps saved pipelines name (safari_input_check, ...)
        "lerobot_safari.processor_safari_guard",
        "lerobot_safari.envs",
        "lerobot_safari.record",
    ):
        importlib.import_module(module)


def __getattr__(name: str):
    if name in _EXPORTS:
        register()
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'lerobot_safari' has no attribute {name!r}")
