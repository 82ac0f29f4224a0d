"""Discovery shim: LeRobot imports installed distributions named `lerobot_policy_*` as modules.

Importing this module registers the `safari` and `safari_guard` policies, the env types and the sim robot.
"""

import lerobot_safari

lerobot_safari.register()
