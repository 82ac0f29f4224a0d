"""Sawyer tasks from Meta-World 3.1.1 with the full state (nut onto peg) or a 32x32 camera (push)."""

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from lerobot_safari.envs.base import SafariSimEnv
from lerobot_safari.envs.configs import NUT_PEG_STATE_NAMES, PUSH_VISION_STATE_NAMES

SAWYER_NUT_PEG_TASK = "Pick up the nut and place it onto the peg."
SAWYER_PUSH_TASK = "Push the blue puck to the goal."
METAWORLD_STATE_DIM = (
    39  # hand (3), gripper (1), object pos+quat (7), padding (7), previous frame (18), goal (3)
)
HAND_POS = slice(0, 3)
# The push camera: in front of the table, facing the robot, framed on the region where the puck starts and the
# goal lies, so that at 32x32 both show as ~4x4-pixel blobs (they were 1-3 pixels with the whole table in view);
# the gripper enters the view as it reaches for the puck (its position is in agent_pos anyway).
PUSH_CAMERA_POS = np.array([0.0, 1.05, 0.45])
PUSH_CAMERA_TARGET = np.array([0.0, 0.74, 0.0])
PUSH_CAMERA_FOVY = 34.0
PUSH_CAMERA = "topview"  # the scene camera that is re-posed to PUSH_CAMERA_*
PUCK_RGBA = np.array(
    [0.2, 0.6, 1.0, 1.0]
)  # blue, as in the paper's real task (metaworld's is red like the arm)


def make_metaworld_env(env_name: str, **kwargs):
    """A Meta-World v3 env with its goal observable, randomized afresh from `np_random` at every reset."""
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    env = ALL_V3_ENVIRONMENTS[env_name](**kwargs)
    env._partially_observable = False  # goal in the observation
    del env.sawyer_observation_space  # cached property: recompute for the observable goal
    env._set_task_called = True
    env._freeze_rand_vec = False
    env.seeded_rand_vec = True  # object and goal positions from env.np_random, i.e. from the seed
    return env


def look_at_quat(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """MuJoCo camera quaternion (w, x, y, z) looking from `pos` at `target` with world z up."""
    forward = (target - pos) / np.linalg.norm(target - pos)
    z = -forward  # a MuJoCo camera looks along its -z axis
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.stack([x, y, z], axis=1).flatten())
    return quat


class MetaWorldSafariEnv(SafariSimEnv):
    """The Meta-World tasks: seeded randomization, success from `info["success"]`, the full 39-d state kept
    for the expert."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 80}
    env_name: str
    gripper_open = -1.0

    def __init__(self, inner, episode_length: int, perturb_steps: int, perturb_std: float, render_mode):
        if episode_length + perturb_steps > inner.max_path_length:
            raise ValueError(
                f"episode_length + perturb_steps must be <= {inner.max_path_length} (Meta-World's path "
                f"length), got {episode_length} + {perturb_steps}"
            )
        super().__init__(inner, episode_length, perturb_steps, perturb_std, render_mode)
        self.task = self.env_name
        self._raw: np.ndarray | None = None
        self.metadata = {**self.metadata, "render_fps": round(1.0 / inner.dt)}

    def expert_state(self) -> np.ndarray:
        """The full 39-d Meta-World state the scripted expert reads (privileged for the vision task)."""
        return self._raw.copy()

    def _observation(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.seed(seed)
        raw, _ = self._env.reset()
        info = {"success": 0.0}
        for action in self.perturbation_actions():
            raw, _, _, _, info = self._env.step(action)
        # Meta-World moves the goal site on reset without recomputing derived positions: without this, frames
        # rendered before the first step show the previous episode's goal.
        mujoco.mj_forward(self._env.model, self._env.data)
        self._raw = raw
        self._steps = 0
        return self.layout(self._observation()), {"is_success": bool(info["success"])}

    def _inner_step(self, action: np.ndarray):
        self._raw, reward, _, _, info = self._env.step(action)
        return self._observation(), reward, bool(info["success"])


class SawyerNutPegEnv(MetaWorldSafariEnv):
    """Sawyer arm picks up a nut (a ring with a handle) and places it onto a peg.

    ## Description
    Meta-World 3.1.1 `assembly-v3` with the goal observable and the object and peg positions sampled
    from the episode seed. The policy sees the full state (not LeRobot's pixels-only Meta-World wrapper).

    ## Action Space
    `Box(-1, 1, (4,), float32)`: end-effector displacement x, y, z (mocap, 1/100 m per unit) and gripper
    effort (-1 open, +1 close).

    ## Observation Space
    `Dict(agent_pos=Box(-inf, inf, (39,), float32))`: hand position (3), gripper opening (1), nut position
    and quaternion (7), zero padding (7), the same 18 values of the previous step, goal (3).

    ## Rewards
    Meta-World's v2 shaped reward for assembly (0-10).

    ## Success Criteria
    `info["is_success"]` is Meta-World's `info["success"]`: the nut is on the peg.

    ## Starting State
    Hand at Meta-World's home pose; nut and peg positions uniform in Meta-World's ranges, drawn from the
    seed. With `perturb_steps=k > 0`, k random actions (xyz ~ N(0, perturb_std^2), gripper open) run first.

    ## Episode Termination
    Terminated on success; truncated after `episode_length` policy steps.

    ## Arguments
    - `episode_length` (int, default 150), `perturb_steps` (int, default 0), `perturb_std` (0.3),
      `render_mode` (`"rgb_array"` or None), `render_width`, `render_height` (default 128; "corner" camera).
    """

    env_name = "assembly-v3"
    task_description = SAWYER_NUT_PEG_TASK

    def __init__(
        self,
        episode_length: int = 150,
        perturb_steps: int = 0,
        perturb_std: float = 0.3,
        render_mode: str | None = None,
        render_width: int = 128,
        render_height: int = 128,
        obs_layout: str = "flat",
    ):
        inner = make_metaworld_env(
            self.env_name,
            render_mode=render_mode,
            camera_name="corner",
            width=render_width,
            height=render_height,
        )
        super().__init__(inner, episode_length, perturb_steps, perturb_std, render_mode)
        self.observation_space = gym.spaces.Dict(
            {"agent_pos": gym.spaces.Box(-np.inf, np.inf, (METAWORLD_STATE_DIM,), np.float32)}
        )
        self.set_obs_layout(obs_layout, NUT_PEG_STATE_NAMES)

    def _observation(self) -> dict[str, np.ndarray]:
        return {"agent_pos": self._raw.astype(np.float32)}

    def render(self) -> np.ndarray | None:
        # Meta-World's corner cameras come out rotated by 180 degrees.
        return None if self.render_mode is None else np.flip(self._env.render(), (0, 1)).copy()


class SawyerPushVisionEnv(MetaWorldSafariEnv):
    """Sawyer arm pushes a puck to a goal, seen through a 32x32 RGB camera.

    ## Description
    Meta-World 3.1.1 `push-v3`, randomized per seed, observed as the SAFARI paper's real-robot task: a
    32x32 camera image plus the end-effector position and velocity. The puck is recoloured blue so that it
    stands out from the red arm at 32x32. Rendering is off-screen (`MUJOCO_GL=egl`) with shadows and
    multisampling off. The scripted expert reads the privileged full state (`expert_state()`).

    ## Action Space
    `Box(-1, 1, (4,), float32)`: end-effector displacement x, y, z and gripper effort (-1 open, +1 close).

    ## Observation Space
    `Dict(pixels=Box(0, 255, (32, 32, 3), uint8), agent_pos=Box(-inf, inf, (6,), float32))`: the camera
    image (HWC, first row = top of the view; the camera stands in front of the table facing the robot) and
    the hand position (3, m) and velocity (3, m/s, from the last two positions).

    ## Rewards
    Meta-World's v2 shaped reward for push (0-10).

    ## Success Criteria
    `info["is_success"]` is Meta-World's `info["success"]`: the puck is within 5 cm of the goal.

    ## Starting State
    Hand at Meta-World's home pose; puck and goal uniform in Meta-World's ranges, drawn from the seed. With
    `perturb_steps=k > 0`, k random actions (xyz ~ N(0, perturb_std^2), gripper open) run first.

    ## Episode Termination
    Terminated on success; truncated after `episode_length` policy steps.

    ## Arguments
    - `episode_length` (int, default 100), `perturb_steps` (int, default 0), `perturb_std` (0.3),
      `render_mode` (`"rgb_array"` or None: `render()` returns the camera frame upscaled to
      `render_width` x `render_height`, default 128), `image_size` (int, default 32).
    """

    env_name = "push-v3"
    task_description = SAWYER_PUSH_TASK

    def __init__(
        self,
        episode_length: int = 100,
        perturb_steps: int = 0,
        perturb_std: float = 0.3,
        render_mode: str | None = None,
        render_width: int = 128,
        render_height: int = 128,
        image_size: int = 32,
        obs_layout: str = "flat",
    ):
        # The camera renders every step (it is the observation), whatever render_mode says.
        inner = make_metaworld_env(
            self.env_name,
            render_mode="rgb_array",
            camera_name=PUSH_CAMERA,
            width=image_size,
            height=image_size,
        )
        model = inner.model
        camera = model.camera(PUSH_CAMERA).id
        model.cam_pos[camera] = PUSH_CAMERA_POS
        model.cam_quat[camera] = look_at_quat(PUSH_CAMERA_POS, PUSH_CAMERA_TARGET)
        model.cam_fovy[camera] = PUSH_CAMERA_FOVY
        puck = model.geom_bodyid == model.body("obj").id
        model.geom_matid[puck] = -1  # drop the textured material so that the colour shows
        model.geom_rgba[puck] = PUCK_RGBA
        super().__init__(inner, episode_length, perturb_steps, perturb_std, render_mode)
        self.image_size = image_size
        self.render_width, self.render_height = render_width, render_height
        self.observation_space = gym.spaces.Dict(
            {
                "pixels": gym.spaces.Box(0, 255, (image_size, image_size, 3), np.uint8),
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (6,), np.float32),
            }
        )
        self._frame: np.ndarray | None = None
        self.set_obs_layout(obs_layout, PUSH_VISION_STATE_NAMES)  # all proprioception: the same either way

    def camera_frame(self) -> np.ndarray:
        """The current 32x32 RGB frame, HWC uint8, first row at the top of the view."""
        return np.ascontiguousarray(self._env.render())

    def _observation(self) -> dict[str, np.ndarray]:
        hand, previous = self._raw[HAND_POS], self._raw[18:21]
        velocity = (hand - previous) / self._env.dt
        self._frame = self.camera_frame()
        return {
            "pixels": self._frame.copy(),
            "agent_pos": np.concatenate([hand, velocity]).astype(np.float32),
        }

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        ry, rx = self.render_height // self.image_size, self.render_width // self.image_size
        return np.kron(self._frame, np.ones((max(ry, 1), max(rx, 1), 1), dtype=np.uint8))
