"""A user's own task, defined outside lerobot_safari: a MuJoCo point mass that must reach a goal.

It stands for what a LeRobot user brings: an `EnvConfig` plugin (found with
`--env.discover_packages_path=safari_reach_plugin`, the package on PYTHONPATH) whose observation has the robot
state in `agent_pos` and the goal only in `environment_state` (LeRobot maps them to observation.state and
observation.environment_state), and a scripted expert, registered for SAFARI by the contract of
`lerobot_safari.envs.experts` (`reset()`, `act(observation, env)`): safari-record, safari-guard and the studies
find it when the package is imported, as they find the env type.
"""

from dataclasses import dataclass, field

import gymnasium as gym
import mujoco
import numpy as np
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_safari.envs.experts import register_expert

XML = """
<mujoco>
  <option timestep="0.02"/>
  <worldbody>
    <body name="hand">
      <joint name="x" type="slide" axis="1 0 0" damping="0.5"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0.5"/>
      <geom type="sphere" size="0.02" mass="0.2"/>
    </body>
  </worldbody>
  <actuator>
    <velocity joint="x" kv="4"/>
    <velocity joint="y" kv="4"/>
  </actuator>
</mujoco>
"""


class ReachGoalEnv(gym.Env):
    """Point mass in the plane; action = target velocity (2, in [-1, 1] x 0.5 m/s); success within 3 cm."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    task_description = "reach the goal"  # lerobot-eval reads it (and `task`) from the env
    task = task_description

    # `fault` breaks one thing on purpose (the bad-input tests): "observation_shape" returns a 3-d agent_pos,
    # "no_success" reports no info["is_success"], "expert_action" makes the expert answer with 3 values.
    FAULTS = ("", "observation_shape", "no_success", "expert_action")

    def __init__(self, episode_length: int = 40, render_mode: str = "rgb_array", fault: str = ""):
        if fault not in self.FAULTS:
            raise ValueError(f"fault must be one of {self.FAULTS}, got {fault!r}")
        self.fault = fault
        self.model = mujoco.MjModel.from_xml_string(XML)
        self.data = mujoco.MjData(self.model)
        self.episode_length, self.render_mode = episode_length, render_mode
        self._max_episode_steps = episode_length
        self.observation_space = gym.spaces.Dict(
            {
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (4,), np.float64),
                "environment_state": gym.spaces.Box(-1, 1, (2,), np.float64),
            }
        )
        self.action_space = gym.spaces.Box(-1, 1, (2,), np.float32)
        self.goal = np.zeros(2)
        self.steps = 0

    def _obs(self) -> dict:
        agent_pos = np.concatenate([self.data.qpos, self.data.qvel])
        return {
            "agent_pos": agent_pos[:3] if self.fault == "observation_shape" else agent_pos,
            "environment_state": self.goal.copy(),
        }

    def _info(self, success: bool) -> dict:
        return {} if self.fault == "no_success" else {"is_success": success}

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.np_random.uniform(-0.2, 0.2, 2)
        self.goal = self.np_random.uniform(-0.2, 0.2, 2)
        mujoco.mj_forward(self.model, self.data)
        self.steps = 0
        return self._obs(), self._info(False)

    def step(self, action):
        self.data.ctrl[:] = 0.5 * np.clip(action, -1, 1)
        for _ in range(5):
            mujoco.mj_step(self.model, self.data)
        self.steps += 1
        success = bool(np.linalg.norm(self.data.qpos - self.goal) < 0.03)
        return (
            self._obs(),
            float(success),
            success,
            self.steps >= self.episode_length,
            self._info(success),
        )

    def render(self):
        return np.zeros((64, 64, 3), dtype=np.uint8)


def expert_action(observation: dict) -> np.ndarray:
    """Head for the goal: a proportional controller on the position error."""
    error = observation["environment_state"] - observation["agent_pos"][:2]
    return np.clip(8.0 * error, -1, 1).astype(np.float32)


class ReachExpert:
    """The task's expert by SAFARI's contract: it reads only the observation (as a person watching would)."""

    def reset(self) -> None:
        """Stateless."""

    def act(self, observation: dict, env) -> np.ndarray:
        action = expert_action(observation)
        return np.append(action, 0.0) if env.fault == "expert_action" else action


gym.register(id="safari_reach_plugin/ReachGoal-v0", entry_point=ReachGoalEnv)
register_expert("user_reach_goal", ReachExpert)


@EnvConfig.register_subclass("user_reach_goal")
@dataclass
class ReachGoalEnvConfig(EnvConfig):
    task: str | None = "ReachGoal-v0"
    fps: int = 10
    episode_length: int = 40
    fault: str = ""  # ReachGoalEnv.FAULTS
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(2,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(4,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(2,)),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
    )

    @property
    def package_name(self) -> str:
        return "safari_reach_plugin"

    @property
    def gym_kwargs(self) -> dict:
        return {"episode_length": self.episode_length, "fault": self.fault}
