"""Discovery shim: LeRobot imports installed distributions named `lerobot_policy_*` as modules.

Importing this module imports `lerobot_safari`, which registers the `safari` policy and its env types.
"""

import lerobot_safari  # noqa: F401
