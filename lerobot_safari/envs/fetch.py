"""Fetch pick-and-place (gymnasium-robotics `FetchPickAndPlace-v4`) with LeRobot's observation keys."""

from typing import Any

import gymnasium as gym
import numpy as np

FETCH_PICK_PLACE_TASK = "Pick up the cube and place it at the goal."
# A close camera: the gymnasium-robotics default is far away from the table.
FETCH_CAMERA = {"distance": 1.2, "azimuth": 150.0, "elevation": -25.0, "lookat": np.array([1.3, 0.75, 0.5])}
# Fetch's flat observation (gymnasium-robotics `_get_obs`), followed by the 3-d desired goal.
GRIP_POS, OBJECT_POS, FINGERS = slice(0, 3), slice(3, 6), slice(9, 11)
FETCH_OBS_DIM, GOAL_DIM = 25, 3


def make_fast_renderer(model) -> None:
    """Switch off shadows and multisampling: 4-30x faster off-screen rendering on a software renderer."""
    model.vis.quality.shadowsize = 0
    model.vis.quality.offsamples = 0


class FetchPickAndPlaceEnv(gym.Env):
    """Fetch robot picks a cube from the table and places it at a goal, possibly in the air.

    ## Description
    gymnasium-robotics' `MujocoFetchPickAndPlaceEnv` (the v4 MuJoCo bindings) with a flat state observation
    in LeRobot's key `agent_pos`, success-terminated episodes of a fixed maximum length and optional perturbed
    starts: `perturb_steps` random actions are executed inside `reset` before the policy takes over, the
    distribution shift used in the SAFARI experiments.

    ## Action Space
    `Box(-1, 1, (4,), float32)`: end-effector displacement in x, y, z (x 0.05 m per unit) and gripper
    opening (+1 open, -1 close).

    ## Observation Space
    `Dict(agent_pos=Box(-inf, inf, (28,), float32))`: the 25-d Fetch observation (gripper position, cube
    position, cube relative to gripper, finger positions, cube rotation, cube and gripper velocities)
    followed by the 3-d desired goal.

    ## Rewards
    Sparse: 0 when the cube is within 5 cm of the goal, -1 otherwise.

    ## Success Criteria
    `info["is_success"]` is True when the cube is within 5 cm of the goal.

    ## Starting State
    Gripper above the table centre; cube uniformly within 15 cm of it on the table; goal uniformly within
    15 cm, in the air for half of the seeds (gymnasium-robotics' sampling). With `perturb_steps=k > 0`, k
    actions with xyz ~ N(0, perturb_std^2) (clipped) and the gripper open are executed first.

    ## Episode Termination
    Terminated on success; truncated after `max_episode_steps` policy steps (perturbation steps not counted).

    ## Arguments
    - `max_episode_steps` (int, default 50): policy steps before truncation.
    - `perturb_steps` (int, default 0) and `perturb_std` (float, default 0.3): the perturbed start.
    - `render_mode` (`"rgb_array"` or None), `render_width`, `render_height` (int, default 128).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        max_episode_steps: int = 50,
        perturb_steps: int = 0,
        perturb_std: float = 0.3,
        render_mode: str | None = None,
        render_width: int = 128,
        render_height: int = 128,
    ):
        from gymnasium_robotics.envs.fetch.pick_and_place import MujocoFetchPickAndPlaceEnv

        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        if perturb_steps < 0 or perturb_std < 0:
            raise ValueError(
                f"perturb_steps and perturb_std must be >= 0, got {perturb_steps}, {perturb_std}"
            )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self._env = MujocoFetchPickAndPlaceEnv(
            render_mode=render_mode,
            width=render_width,
            height=render_height,
            default_camera_config=FETCH_CAMERA,
        )
        make_fast_renderer(self._env.model)
        self._max_episode_steps = max_episode_steps
        self.perturb_steps = perturb_steps
        self.perturb_std = perturb_std
        self.render_mode = render_mode
        self.task = "fetch_pick_place"
        self.task_description = FETCH_PICK_PLACE_TASK
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        dim = FETCH_OBS_DIM + GOAL_DIM
        self.observation_space = gym.spaces.Dict(
            {"agent_pos": gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)}
        )
        self._steps = 0

    def _observation(self, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        state = np.concatenate([raw["observation"], raw["desired_goal"]]).astype(np.float32)
        return {"agent_pos": state}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        raw, info = self._env.reset(seed=seed)
        for _ in range(self.perturb_steps):
            action = np.clip(self.np_random.normal(0.0, self.perturb_std, 4), -1.0, 1.0)
            action[3] = 1.0  # gripper open
            raw, _, _, _, info = self._env.step(action.astype(np.float32))
        self._steps = 0
        return self._observation(raw), {"is_success": bool(info.get("is_success", 0.0))}

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (4,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be a finite array of shape (4,), got {action!r}")
        raw, reward, _, _, info = self._env.step(np.clip(action, -1.0, 1.0))
        self._steps += 1
        success = bool(info["is_success"])
        truncated = self._steps >= self._max_episode_steps and not success
        return self._observation(raw), float(reward), success, truncated, {"is_success": success}

    def render(self) -> np.ndarray | None:
        return self._env.render()

    def close(self) -> None:
        self._env.close()
