"""Fetch tasks (gymnasium-robotics, MuJoCo bindings) with LeRobot's observation keys.

`FetchPickAndPlaceEnv` wraps `FetchPickAndPlace-v4`; `FetchStackEnv` is a 2-cube stacking task built on
gymnasium-robotics' `MujocoFetchEnv` with a model generated from its pick-and-place XML.
"""

import functools
import os
import tempfile
from typing import Any

import gymnasium as gym
import numpy as np

from lerobot_safari.envs.base import SafariSimEnv
from lerobot_safari.envs.configs import PICK_PLACE_STATE_NAMES, STACK_STATE_NAMES

FETCH_PICK_PLACE_TASK = "Pick up the cube and place it at the goal."
FETCH_STACK_TASK = "Stack the second cube on the first one at the goal."
# A close camera: the gymnasium-robotics default is far away from the table.
FETCH_CAMERA = {"distance": 1.2, "azimuth": 150.0, "elevation": -25.0, "lookat": np.array([1.3, 0.75, 0.5])}
# Fetch's flat pick-and-place observation (gymnasium-robotics `_get_obs`), followed by the 3-d desired goal.
GRIP_POS, OBJECT_POS, FINGERS = slice(0, 3), slice(3, 6), slice(9, 11)
FETCH_OBS_DIM, GOAL_DIM = 25, 3
# The stack observation (FetchStackEnv._get_obs), followed by the 6-d goal (bottom then top cube).
STACK_CUBE0, STACK_CUBE1, STACK_FINGERS = slice(3, 6), slice(6, 9), slice(15, 17)
STACK_OBS_DIM, STACK_GOAL_DIM = 34, 6
CUBE_SIZE = 0.05  # edge length of the Fetch cubes (m)


def mjdata_arrays(data) -> list[tuple[str, np.ndarray]]:
    """The writable numpy arrays of a MuJoCo MjData (its state and what mj_forward derives from it)."""
    out = []
    for name in dir(data):
        if name.startswith("_"):
            continue
        array = getattr(data, name, None)
        if isinstance(array, np.ndarray) and array.flags.writeable and array.size:
            out.append((name, array))
    return out


class FetchSafariEnv(SafariSimEnv):
    """The Fetch tasks: a gymnasium-robotics `MujocoFetchEnv` (built by `make_inner`) with its flat
    observation and goal concatenated in `agent_pos`."""

    state_dim: int
    state_names: list[str]  # one per state dim (envs.configs), for the split layout
    default_episode_steps: int
    gripper_open = 1.0

    def __init__(
        self,
        episode_length: int | None = None,
        perturb_steps: int = 0,
        perturb_std: float = 0.3,
        render_mode: str | None = None,
        render_width: int = 128,
        render_height: int = 128,
        obs_layout: str = "flat",
    ):
        inner = self.make_inner(
            render_mode=render_mode,
            width=render_width,
            height=render_height,
            default_camera_config=FETCH_CAMERA,
        )
        steps = self.default_episode_steps if episode_length is None else episode_length
        super().__init__(inner, steps, perturb_steps, perturb_std, render_mode)
        self.task = self.task_description
        self.observation_space = gym.spaces.Dict(
            {"agent_pos": gym.spaces.Box(-np.inf, np.inf, (self.state_dim,), np.float32)}
        )
        self._last_state: np.ndarray | None = None
        self.set_obs_layout(obs_layout, self.state_names)

    @staticmethod
    def make_inner(**kwargs) -> gym.Env:
        raise NotImplementedError

    def _observation(self, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        self._last_state = np.concatenate([raw["observation"], raw["desired_goal"]]).astype(np.float32)
        return {"agent_pos": self._last_state.copy()}

    def expert_state(self) -> np.ndarray:
        """What the scripted expert reads: the current state (the policy sees the same)."""
        return self._last_state.copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        raw, info = self._env.reset(seed=seed)
        for action in self.perturbation_actions():
            raw, _, _, _, info = self._env.step(action)
        self._steps = 0
        return self.layout(self._observation(raw)), {"is_success": bool(info.get("is_success", 0.0))}

    def _inner_step(self, action: np.ndarray):
        raw, reward, _, _, info = self._env.step(action)
        return self._observation(raw), reward, bool(info["is_success"])

    def render(self) -> np.ndarray | None:
        """A frame of the current state that leaves the simulation as it was: gymnasium-robotics' render runs
        mj_forward, which refreshes the body positions the next step's mocap control reads, so without this a
        filmed episode (lerobot-eval's videos) would not be the episode it films. Every fixed-size array of
        MjData is put back (the constraint arrays, sized per step, are rebuilt by the next mj_step)."""
        inner = self._env.unwrapped
        saved = {name: array.copy() for name, array in mjdata_arrays(inner.data)}
        site_pos = inner.model.site_pos.copy()
        frame = self._env.render()
        for name, array in mjdata_arrays(inner.data):
            if name in saved and saved[name].shape == array.shape:
                array[...] = saved[name]
        inner.model.site_pos[:] = site_pos
        return frame


class FetchPickAndPlaceEnv(FetchSafariEnv):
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
    Terminated on success; truncated after `episode_length` policy steps (perturbation steps not counted).

    ## Arguments
    - `episode_length` (int, default 50): policy steps before truncation.
    - `perturb_steps` (int, default 0) and `perturb_std` (float, default 0.3): the perturbed start.
    - `render_mode` (`"rgb_array"` or None), `render_width`, `render_height` (int, default 128).
    """

    state_dim = FETCH_OBS_DIM + GOAL_DIM
    state_names = PICK_PLACE_STATE_NAMES
    task_description = FETCH_PICK_PLACE_TASK
    default_episode_steps = 50

    @staticmethod
    def make_inner(**kwargs) -> gym.Env:
        from gymnasium_robotics.envs.fetch.pick_and_place import MujocoFetchPickAndPlaceEnv

        return MujocoFetchPickAndPlaceEnv(**kwargs)


class FetchStackEnv(FetchSafariEnv):
    """Fetch robot stacks a second cube on a first one at a goal on the table.

    ## Description
    Built on gymnasium-robotics' `MujocoFetchEnv` with a model generated from its pick-and-place XML plus a
    second free-joint cube (`object1`) and a second target site. The bottom cube must go to a random goal on
    the table and the top cube onto it. Same robot, action scale and control rate as pick-and-place.

    ## Action Space
    `Box(-1, 1, (4,), float32)`: end-effector displacement in x, y, z (x 0.05 m per unit) and gripper
    opening (+1 open, -1 close).

    ## Observation Space
    `Dict(agent_pos=Box(-inf, inf, (40,), float32))`: gripper position (3), cube 0 and cube 1 positions
    (3 + 3), cube 0 and cube 1 relative to the gripper (3 + 3), finger positions (2), cube 0 and cube 1
    rotations (3 + 3), cube 0 and cube 1 linear velocities relative to the gripper (3 + 3), gripper linear
    velocity (3), finger velocities (2), then the goal: bottom target (3) and top target (3).

    ## Rewards
    Sparse: 0 when both cubes are within 5 cm of their targets, -1 otherwise.

    ## Success Criteria
    `info["is_success"]` is True when cube 0 is within 5 cm of the bottom target and cube 1 within 5 cm of
    the top target (5 cm above the bottom one).

    ## Starting State
    Gripper above the table centre; both cubes on the table, uniformly within 15 cm of it, at least 10 cm
    from the gripper and 8 cm from each other; goal on the table within 15 cm and at least 8 cm from
    the top cube. With `perturb_steps=k > 0`,
    k random actions (xyz ~ N(0, perturb_std^2), gripper open) are executed first.

    ## Episode Termination
    Terminated on success; truncated after `episode_length` policy steps (perturbation steps not counted).

    ## Arguments
    - `episode_length` (int, default 100), `perturb_steps` (int, default 0), `perturb_std` (0.3),
      `render_mode` (`"rgb_array"` or None), `render_width`, `render_height` (int, default 128).
    """

    state_dim = STACK_OBS_DIM + STACK_GOAL_DIM
    state_names = STACK_STATE_NAMES
    task_description = FETCH_STACK_TASK
    default_episode_steps = 100

    @staticmethod
    def make_inner(**kwargs) -> gym.Env:
        return make_mujoco_fetch_stack_env(**kwargs)


@functools.cache
def fetch_stack_xml_path() -> str:
    """Write the 2-cube model once per process: pick_and_place.xml with absolute asset paths, a second cube
    and a second target site."""
    import gymnasium_robotics

    fetch_dir = os.path.join(os.path.dirname(gymnasium_robotics.__file__), "envs", "assets", "fetch")
    with open(os.path.join(fetch_dir, "pick_and_place.xml")) as f:
        xml = f.read()
    stls = os.path.abspath(os.path.join(fetch_dir, "..", "stls", "fetch"))
    textures = os.path.abspath(os.path.join(fetch_dir, "..", "textures"))
    xml = xml.replace('meshdir="../stls/fetch"', f'meshdir="{stls}"')
    xml = xml.replace('texturedir="../textures"', f'texturedir="{textures}"')
    for name in ("shared.xml", "robot.xml"):
        xml = xml.replace(f'file="{name}"', f'file="{os.path.join(fetch_dir, name)}"')
    second = (
        '<body name="object1" pos="0.025 0.025 0.025">'
        '<joint name="object1:joint" type="free" damping="0.01"></joint>'
        '<geom size="0.025 0.025 0.025" type="box" condim="3" name="object1" material="block_mat" mass="2" '
        'rgba="0.2 0.4 1 1"></geom>'
        '<site name="object1" pos="0 0 0" size="0.02 0.02 0.02" rgba="0 0 1 1" type="sphere"></site></body>'
    )
    target = '<site name="target1" pos="0 0 0.5" size="0.02 0.02 0.02" rgba="0 0 1 1" type="sphere"></site>'
    xml = xml.replace("<light ", second + "\n\t\t<light ", 1)
    xml = xml.replace(
        'type="sphere"></site>\n\t\t</body>', f'type="sphere"></site>\n\t\t\t{target}\n\t\t</body>', 1
    )
    if "object1" not in xml or "target1" not in xml:
        raise RuntimeError("could not generate the Fetch stack model from pick_and_place.xml")
    fd, path = tempfile.mkstemp(prefix="safari_fetch_stack_", suffix=".xml")
    with os.fdopen(fd, "w") as f:
        f.write(xml)
    return path


def make_mujoco_fetch_stack_env(**kwargs):
    """The 2-cube gymnasium-robotics Fetch env (a `MujocoFetchEnv` subclass)."""
    from gymnasium_robotics.envs.fetch.fetch_env import MujocoFetchEnv
    from gymnasium_robotics.utils import rotations

    class MujocoFetchStackEnv(MujocoFetchEnv):
        def __init__(self, **kw):
            initial_qpos = {
                "robot0:slide0": 0.405,
                "robot0:slide1": 0.48,
                "robot0:slide2": 0.0,
                "object0:joint": [1.25, 0.53, 0.4, 1.0, 0.0, 0.0, 0.0],
                "object1:joint": [1.25, 0.63, 0.4, 1.0, 0.0, 0.0, 0.0],
            }
            super().__init__(
                model_path=fetch_stack_xml_path(),
                has_object=True,
                block_gripper=False,
                n_substeps=20,
                gripper_extra_height=0.2,
                target_in_the_air=False,
                target_offset=0.0,
                obj_range=0.15,
                target_range=0.15,
                distance_threshold=0.05,
                initial_qpos=initial_qpos,
                reward_type="sparse",
                **kw,
            )

        def _reset_sim(self):
            self._mujoco.mj_resetData(self.model, self.data)
            self.data.time = self.initial_time
            self.data.qpos[:] = np.copy(self.initial_qpos)
            self.data.qvel[:] = np.copy(self.initial_qvel)
            grip_xy = self.initial_gripper_xpos[:2]
            placed: list[np.ndarray] = []
            for name in ("object0:joint", "object1:joint"):
                while True:
                    xy = grip_xy + self.np_random.uniform(-self.obj_range, self.obj_range, size=2)
                    if np.linalg.norm(xy - grip_xy) >= 0.1 and all(
                        np.linalg.norm(xy - p) >= 0.08 for p in placed
                    ):
                        break
                placed.append(xy)
                qpos = self._utils.get_joint_qpos(self.model, self.data, name)
                qpos[:2] = xy
                self._utils.set_joint_qpos(self.model, self.data, name, qpos)
            self._mujoco.mj_forward(self.model, self.data)
            return True

        def _sample_goal(self):
            # The stack must not be built where the top cube already lies.
            top_cube_xy = self._utils.get_site_xpos(self.model, self.data, "object1")[:2]
            while True:
                bottom = self.initial_gripper_xpos[:3] + self.np_random.uniform(
                    -self.target_range, self.target_range, size=3
                )
                if np.linalg.norm(bottom[:2] - top_cube_xy) >= 0.08:
                    break
            bottom[2] = self.height_offset
            return np.concatenate([bottom, bottom + np.array([0.0, 0.0, CUBE_SIZE])])

        def _get_obs(self):
            u, m, d = self._utils, self.model, self.data
            dt = self.n_substeps * m.opt.timestep
            grip = u.get_site_xpos(m, d, "robot0:grip")
            grip_velp = u.get_site_xvelp(m, d, "robot0:grip") * dt
            robot_qpos, robot_qvel = u.robot_get_obs(m, d, self._model_names.joint_names)
            pos = [u.get_site_xpos(m, d, f"object{i}") for i in range(2)]
            rot = [rotations.mat2euler(u.get_site_xmat(m, d, f"object{i}")) for i in range(2)]
            velp = [u.get_site_xvelp(m, d, f"object{i}") * dt - grip_velp for i in range(2)]
            obs = np.concatenate(
                [
                    grip,
                    *pos,
                    *(p - grip for p in pos),
                    robot_qpos[-2:],
                    *rot,
                    *velp,
                    grip_velp,
                    robot_qvel[-2:] * dt,
                ]
            )
            achieved = np.concatenate(pos)
            return {
                "observation": obs.copy(),
                "achieved_goal": achieved.copy(),
                "desired_goal": self.goal.copy(),
            }

        def _is_success(self, achieved_goal, desired_goal):
            d0 = np.linalg.norm(achieved_goal[..., :3] - desired_goal[..., :3], axis=-1)
            d1 = np.linalg.norm(achieved_goal[..., 3:] - desired_goal[..., 3:], axis=-1)
            return ((d0 < self.distance_threshold) & (d1 < self.distance_threshold)).astype(np.float32)

        def compute_reward(self, achieved_goal, goal, info):
            return self._is_success(achieved_goal, goal) - 1.0

        def _render_callback(self):
            offset = (self.data.site_xpos - self.model.site_pos).copy()
            for i in range(2):
                site = self._mujoco.mj_name2id(self.model, self._mujoco.mjtObj.mjOBJ_SITE, f"target{i}")
                self.model.site_pos[site] = self.goal[3 * i : 3 * i + 3] - offset[0]
            self._mujoco.mj_forward(self.model, self.data)

    return MujocoFetchStackEnv(**kwargs)
