"""Recording: who acts when (the policy, the judge, the expert), durable LeRobotDatasets, the sims as devices.

`SafariRolloutRobot` is exported here because LeRobot finds a registered robot's class next to its config's
module (`make_device_from_device_class`): `lerobot-rollout --robot.type=safari_sim`.
"""

from lerobot_safari.record.rollout_robot import SafariRolloutRobot, SafariRolloutRobotConfig

__all__ = ["SafariRolloutRobot", "SafariRolloutRobotConfig"]
