"""A LeRobot `Robot` over a sim (any LeRobot env type) and a LeRobot `Teleoperator` over its scripted expert.

The record loop talks to these two interfaces only (`get_observation` / `send_action`, `get_action`), so the
same loop drives a real arm and a human teleoperator (`--robot.type=so101_follower --teleop.type=...`).
What a real robot does not have — a seeded reset to a new task instance, and knowing whether the task
succeeded — lives in `SimEpisodes`, the sim's answer to "reset the scene" and "is the episode over".
"""

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from lerobot.envs.configs import EnvConfig
from lerobot.robots import Robot, RobotConfig
from lerobot.teleoperators import Teleoperator, TeleoperatorConfig

from lerobot_safari.envs.configs import ACTION_NAMES, SafariFetchPickPlaceEnv
from lerobot_safari.envs.factory import action_names, check_observation, env_success, make_env

if TYPE_CHECKING:
    from lerobot_safari.envs.experts import Expert

# The 4-d action of every SAFARI sim, as named motor-like features (LeRobot's action-dict convention); any other
# env type's action is named by `envs.factory.action_names`.
SIM_ACTION_NAMES = tuple(ACTION_NAMES)


@dataclass(kw_only=True)
class SafariSimRobotConfig(RobotConfig):
    """A sim of any LeRobot env type as a LeRobot robot (built from --env.type; not a `--robot.type` choice, so that
    `--robot.*` names real hardware only)."""

    env: EnvConfig = field(default_factory=SafariFetchPickPlaceEnv)


class SafariSimRobot(Robot):
    """A LeRobot `Robot` over the gym env of any LeRobot env type.

    Observations are the env's raw observation dict, checked against its EnvConfig's features (`agent_pos` (D,),
    `pixels` (S, S, 3) uint8 for the camera task, ...); actions are dicts over the env's action names
    (`envs.factory.action_names`). `reset(seed)` starts a new task instance;
    after each `send_action`, `done` and `success` tell whether the episode is over and solved.
    """

    config_class = SafariSimRobotConfig
    name = "safari_sim"

    def __init__(self, config: SafariSimRobotConfig):
        super().__init__(config)
        self.config = config
        self.env = None
        self._observation: dict[str, np.ndarray] | None = None
        self.done, self.success = False, False

    @property
    def observation_features(self) -> dict:
        env_cfg = self.config.env
        return {key: tuple(ft.shape) for key, ft in env_cfg.features.items() if key != "action"}

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(action_names(self.config.env), float)

    @property
    def is_connected(self) -> bool:
        return self.env is not None

    def connect(self, calibrate: bool = True) -> None:
        self.env = make_env(self.config.env)

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """A sim needs no calibration."""

    def configure(self) -> None:
        """A sim needs no configuration."""

    def reset(self, seed: int) -> None:
        """A new task instance (the env's seeded reset, including its perturbed start)."""
        self._require_connected()
        observation, info = self.env.reset(seed=seed)
        self._observation = check_observation(self.config.env, observation)
        self.done, self.success = False, env_success(self.config.env.type, info)

    def get_observation(self) -> dict[str, np.ndarray]:
        self._require_connected()
        if self._observation is None:
            raise RuntimeError("SafariSimRobot.reset(seed) must start an episode before get_observation()")
        return {k: v.copy() for k, v in self._observation.items()}

    def send_action(self, action: dict[str, float]) -> dict[str, float]:
        self._require_connected()
        observation, _, terminated, truncated, info = self.env.step(
            action_vector(action, action_names(self.config.env))
        )
        self._observation = check_observation(self.config.env, observation)
        self.done, self.success = bool(terminated or truncated), env_success(self.config.env.type, info)
        return action

    def expert_state(self) -> np.ndarray:
        """The privileged state a scripted expert reads (the env's `expert_state()`)."""
        self._require_connected()
        return self.env.unwrapped.expert_state()

    def disconnect(self) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None

    def _require_connected(self) -> None:
        if self.env is None:
            raise RuntimeError("SafariSimRobot is not connected: call connect() first")


@dataclass(kw_only=True)
class ScriptedExpertTeleopConfig(TeleoperatorConfig):
    """The registered expert of an env type (`envs.experts.register_expert`), as a LeRobot teleoperator (built from
    --env.type)."""

    env_type: str = "safari_fetch_pick_place"


class ScriptedExpertTeleop(Teleoperator):
    """A LeRobot `Teleoperator` whose "operator" is a scripted expert: each step it sees the sim robot's current
    observation and env (`Expert.act`), and its action must fit the env's action space.

    Args:
        robot: the `SafariSimRobot` whose scene the expert reads (a human reads the scene instead).
        expert: an `envs.experts.Expert`; default: the env type's registered expert (`make_expert`).
    """

    config_class = ScriptedExpertTeleopConfig
    name = "safari_scripted_expert"

    def __init__(
        self,
        config: ScriptedExpertTeleopConfig,
        robot: SafariSimRobot,
        expert: "Expert | None" = None,
    ):
        super().__init__(config)
        from lerobot_safari.envs.experts import make_expert

        self.robot = robot
        self.expert = expert if expert is not None else make_expert(config.env_type)
        self._connected = False

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(action_names(self.robot.config.env), float)

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self, calibrate: bool = True) -> None:
        self._connected = True

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to calibrate."""

    def configure(self) -> None:
        """Nothing to configure."""

    def reset(self) -> None:
        """Clear the expert's per-episode state (the shipped experts are stateless)."""
        self.expert.reset()

    def get_action(self) -> dict[str, float]:
        env = self.robot.env
        action = np.asarray(self.expert.act(self.robot.get_observation(), env.unwrapped), dtype=np.float32)
        shape = env.action_space.shape
        if action.shape != shape:
            raise ValueError(
                f"the expert of env type {self.robot.config.env.type!r} ({type(self.expert).__name__}) returned an action "
                f"of shape {action.shape}; the env's action space is {shape}"
            )
        return action_dict(action, action_names(self.robot.config.env))

    def send_feedback(self, feedback: dict) -> None:
        """A scripted expert takes no feedback."""

    def disconnect(self) -> None:
        self._connected = False


class SimEpisodes:
    """Episode control of a sim: a seeded reset to a new task instance; the env says when it is over.

    With `recovery_steps` > 0 the env runs that many steps past the task's horizon, for the expert only: a
    takeover late in an episode still has time to finish (a person taking over is not bound to the policy's
    clock); the policy alone stops at the horizon (`max_steps`)."""

    interactive = False

    def __init__(self, robot: SafariSimRobot, teleop: ScriptedExpertTeleop, recovery_steps: int = 0):
        self.robot, self.teleop = robot, teleop
        self.recovery_steps = recovery_steps

    def start(self, seed: int) -> None:
        self.robot.reset(seed)
        self.teleop.reset()

    def over(self, expert_acting: bool) -> bool:
        return self.robot.done

    def succeeded(self) -> bool:
        return self.robot.success

    def max_steps(self) -> int:
        """The task's horizon (the env's own limit, less the expert's recovery steps)."""
        return self.robot.env.get_wrapper_attr("_max_episode_steps") - self.recovery_steps


def make_sim_devices(
    env_cfg: EnvConfig, expert: "Expert | None" = None, recovery_steps: int = 0
) -> tuple[SafariSimRobot, ScriptedExpertTeleop, SimEpisodes]:
    """A connected sim robot, its scripted-expert teleoperator and their episode control (`recovery_steps`:
    the expert's steps past the task's horizon after a takeover, `SimEpisodes`)."""
    if recovery_steps < 0:
        raise ValueError(f"recovery_steps must be >= 0, got {recovery_steps}")
    robot_env = env_cfg
    if recovery_steps and not hasattr(env_cfg, "episode_length"):
        raise ValueError(
            f"recovery_steps extends an episode for the expert through the env config's episode_length; env type "
            f"{env_cfg.type!r} has none: leave --active.recovery_steps at 0"
        )
    if recovery_steps:
        robot_env = dataclasses.replace(env_cfg, episode_length=env_cfg.episode_length + recovery_steps)
    robot = SafariSimRobot(SafariSimRobotConfig(env=robot_env))
    teleop = ScriptedExpertTeleop(ScriptedExpertTeleopConfig(env_type=env_cfg.type), robot, expert)
    robot.connect()
    teleop.connect()
    return robot, teleop, SimEpisodes(robot, teleop, recovery_steps)


def action_vector(action: dict[str, float], names) -> np.ndarray:
    """A LeRobot action dict as a vector in the order of `names`; a missing name is a clear error."""
    missing = [n for n in names if n not in action]
    if missing:
        raise ValueError(f"action lacks {missing}; expected the keys {list(names)}, got {sorted(action)}")
    return np.array([action[n] for n in names], dtype=np.float32)


def action_dict(action: np.ndarray, names) -> dict[str, float]:
    """A vector as a LeRobot action dict over `names`."""
    action = np.asarray(action, dtype=np.float32).reshape(-1)
    if action.shape[0] != len(names):
        raise ValueError(f"action has {action.shape[0]} values, expected {len(names)} ({list(names)})")
    return {n: float(v) for n, v in zip(names, action, strict=True)}
