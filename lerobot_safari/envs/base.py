"""Episode logic shared by every SAFARI sim: fixed maximum length, success termination, perturbed starts."""

from collections.abc import Iterator

import gymnasium as gym
import numpy as np


def make_fast_renderer(model) -> None:
    """Switch off shadows and multisampling: 4-30x faster off-screen rendering on a software renderer."""
    model.vis.quality.shadowsize = 0
    model.vis.quality.offsamples = 0


OBS_LAYOUTS = ("flat", "split")
# The state dims that are the robot's own (proprioception), by name: everything else is the world (objects,
# goal), which the split layout puts in `environment_state` (LeRobot's observation.environment_state).
PROPRIO_PREFIXES = (
    "gripper_pos.", "gripper_velp.", "finger_", "hand_pos.", "hand_vel.", "gripper_opening", "prev_hand_pos.",
    "prev_gripper_opening",
)  # fmt: skip


def proprio_mask(state_names: list[str]) -> np.ndarray:
    """(D,) bool: which state dims, by name, are the robot's proprioception."""
    return np.array([name.startswith(PROPRIO_PREFIXES) for name in state_names], dtype=bool)


class SafariSimEnv(gym.Env):
    """Base of the SAFARI tasks. Subclasses wrap a MuJoCo env in `self._env` and implement `_inner_step`
    (execute one clipped action, return observation, reward and success) and `reset`, drawing the perturbed
    start from `perturbation_actions()`.

    Every task: 4-d actions in [-1, 1] (x, y, z displacement and gripper), `info["is_success"]`, terminated on
    success, truncated after `episode_length` policy steps (perturbation steps not counted).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}
    task_description: str
    gripper_open: float  # the gripper command that opens the fingers (+1 Fetch, -1 Sawyer)

    def __init__(self, inner, episode_length: int, perturb_steps: int, perturb_std: float, render_mode):
        if episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        if perturb_steps < 0 or perturb_std < 0:
            raise ValueError(
                f"perturb_steps and perturb_std must be >= 0, got {perturb_steps}, {perturb_std}"
            )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self._env = inner
        make_fast_renderer(inner.model)
        self._max_episode_steps = episode_length  # lerobot-eval reads this attribute
        self.perturb_steps = perturb_steps
        self.perturb_std = perturb_std
        self.render_mode = render_mode
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        self._steps = 0

    def set_obs_layout(self, obs_layout: str, state_names: list[str]) -> None:
        """ "flat": the whole state in `agent_pos` (the stored results' layout); "split": the robot's
        proprioception in `agent_pos` and the objects and goal in `environment_state` (what ACT and diffusion
        need besides a camera). A task whose state is all proprioception (the camera task) is the same in both."""
        if obs_layout not in OBS_LAYOUTS:
            raise ValueError(f"obs_layout must be one of {OBS_LAYOUTS}, got {obs_layout!r}")
        mask = proprio_mask(state_names)
        self._proprio = mask if obs_layout == "split" and not mask.all() else None
        if self._proprio is not None:
            box = self.observation_space["agent_pos"]
            spaces = dict(self.observation_space.spaces)
            spaces["agent_pos"] = gym.spaces.Box(-np.inf, np.inf, (int(mask.sum()),), box.dtype)
            spaces["environment_state"] = gym.spaces.Box(-np.inf, np.inf, (int((~mask).sum()),), box.dtype)
            self.observation_space = gym.spaces.Dict(spaces)

    def layout(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The observation in this env's layout (`set_obs_layout`)."""
        mask = getattr(self, "_proprio", None)
        if mask is None:
            return observation
        state = observation["agent_pos"]
        return {**observation, "agent_pos": state[mask], "environment_state": state[~mask]}

    def perturbation_actions(self) -> Iterator[np.ndarray]:
        """The `perturb_steps` random actions of a perturbed start: xyz ~ N(0, perturb_std^2) clipped,
        gripper open, drawn from the episode's seeded `np_random`."""
        for _ in range(self.perturb_steps):
            action = np.clip(self.np_random.normal(0.0, self.perturb_std, 4), -1.0, 1.0)
            action[3] = self.gripper_open
            yield action.astype(np.float32)

    def _inner_step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool]:
        raise NotImplementedError

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (4,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be a finite array of shape (4,), got {action!r}")
        observation, reward, success = self._inner_step(np.clip(action, -1.0, 1.0))
        observation = self.layout(observation)
        self._steps += 1
        truncated = self._steps >= self._max_episode_steps and not success
        return observation, float(reward), success, truncated, {"is_success": success}

    def close(self) -> None:
        self._env.close()
