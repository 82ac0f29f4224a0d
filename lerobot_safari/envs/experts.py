"""Scripted experts: stateless phase controllers that read the phase off the current state.

Because the phase is recomputed from the state at every step, an expert can take over from any state a
policy left behind (active learning) and can stand in wherever a human teleoperator would.
"""

import numpy as np

from lerobot_safari.envs.fetch import FINGERS, GRIP_POS, OBJECT_POS


class FetchPickPlaceExpert:
    """Phase controller for Fetch pick-and-place: hover above the cube, descend, close, carry to the goal.

    Args:
        gain: proportional gain from position error (m) to action units (1 unit = 5 cm per step).
        hover: height above the cube (m) from which the gripper descends.
        xy_tol, z_tol: position tolerances (m) that end the hover and descend phases.
        grasp_width: finger opening (m) below which the cube counts as held.
    """

    def __init__(
        self,
        gain: float = 10.0,
        hover: float = 0.05,
        xy_tol: float = 0.01,
        z_tol: float = 0.01,
        grasp_width: float = 0.06,
    ):
        self.gain = gain
        self.hover = hover
        self.xy_tol = xy_tol
        self.z_tol = z_tol
        self.grasp_width = grasp_width

    def reset(self) -> None:
        """Stateless: nothing to clear. Present for the teleoperator-like interface."""

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """Expert action (4,) for one Fetch pick-and-place state (28,) = observation (25) + goal (3)."""
        state = np.asarray(state, dtype=np.float64)
        grip, cube, goal = state[GRIP_POS], state[OBJECT_POS], state[-3:]
        to_cube = cube - grip
        width = state[FINGERS].sum()
        held = np.linalg.norm(to_cube) < 0.02 and width < self.grasp_width
        if held:
            target, gripper = (
                goal + (grip - cube),
                -1.0,
            )  # carry: bring the cube, not the fingers, to the goal
        elif np.linalg.norm(to_cube[:2]) > self.xy_tol:
            target, gripper = cube + np.array([0.0, 0.0, self.hover]), 1.0
        elif abs(to_cube[2]) > self.z_tol:
            target, gripper = cube, 1.0
        else:
            target, gripper = grip, -1.0  # close on the cube
        action = np.empty(4, dtype=np.float32)
        action[:3] = np.clip(self.gain * (target - grip), -1.0, 1.0)
        action[3] = gripper
        return action


EXPERTS = {"safari_fetch_pick_place": FetchPickPlaceExpert}


def make_expert(env_type: str):
    """The scripted expert of a SAFARI env type (`EnvConfig.type`)."""
    if env_type not in EXPERTS:
        raise ValueError(f"No scripted expert for env type {env_type!r}; known: {sorted(EXPERTS)}")
    return EXPERTS[env_type]()
