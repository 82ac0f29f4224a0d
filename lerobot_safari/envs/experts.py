"""Scripted experts: stateless phase controllers that read the phase off the current state.

Because the phase is recomputed from the state at every step, an expert can take over from any state a
policy left behind (active learning) and can stand in wherever a human teleoperator would. Every expert is
called as `expert(state) -> action` on what the env's `expert_state()` returns.
"""

import warnings

import numpy as np

from lerobot_safari.envs.fetch import (
    CUBE_SIZE,
    FINGERS,
    GRIP_POS,
    OBJECT_POS,
    STACK_CUBE0,
    STACK_CUBE1,
    STACK_FINGERS,
)


class FetchCubeMover:
    """Move one cube to a target with a Fetch gripper: hover, descend, close, carry, release.

    Args:
        gain: proportional gain from position error (m) to action units (1 unit = 5 cm per step).
        hover: height above the cube (m) from which the gripper descends.
        xy_tol, z_tol: position tolerances (m) that end the hover and descend phases.
        grasp_width: finger opening (m) below which the cube counts as held.
        carry_height: if set, a held cube is lifted to target z + carry_height before it moves sideways and
            lowered onto the target afterwards, and the gripper rises straight up before moving sideways
            when it is empty (so that it never sweeps through a cube already placed); if None, the cube is
            carried straight to the target (pick-and-place to a goal in the air).
        release_tol: (xy, z) distance of the cube to its target (m) at which the gripper opens; None: never.
    """

    def __init__(
        self,
        gain: float = 10.0,
        hover: float = 0.05,
        xy_tol: float = 0.01,
        z_tol: float = 0.01,
        grasp_width: float = 0.06,
        carry_height: float | None = None,
        release_tol: tuple[float, float] | None = None,
    ):
        self.gain = gain
        self.hover = hover
        self.xy_tol = xy_tol
        self.z_tol = z_tol
        self.grasp_width = grasp_width
        self.carry_height = carry_height
        self.release_tol = release_tol

    def action(self, grip: np.ndarray, cube: np.ndarray, target: np.ndarray, width: float) -> np.ndarray:
        to_cube = cube - grip
        held = np.linalg.norm(to_cube) < 0.02 and width < self.grasp_width
        error = cube - target
        if held:
            gripper = -1.0
            if (
                self.release_tol
                and np.linalg.norm(error[:2]) < self.release_tol[0]
                and abs(error[2]) < self.release_tol[1]
            ):
                point, gripper = grip, 1.0  # release
            elif self.carry_height is None:
                point = target - to_cube  # bring the cube, not the fingers, to the target
            else:
                carry_z = target[2] + self.carry_height
                if np.linalg.norm(error[:2]) > self.xy_tol:
                    lifted = cube[2] > carry_z - self.z_tol
                    point = np.array([*(target[:2] if lifted else cube[:2]), carry_z]) - to_cube
                else:
                    point = target - to_cube
        else:
            gripper = 1.0
            hover = cube + np.array([0.0, 0.0, self.hover])
            if np.linalg.norm(to_cube[:2]) > self.xy_tol:
                low = grip[2] < hover[2] - self.z_tol
                point = np.array([*grip[:2], hover[2]]) if (self.carry_height is not None and low) else hover
            elif abs(to_cube[2]) > self.z_tol:
                point = cube
            else:
                point, gripper = grip, -1.0  # close on the cube
        action = np.empty(4, dtype=np.float32)
        action[:3] = np.clip(self.gain * (point - grip), -1.0, 1.0)
        action[3] = gripper
        return action


class FetchPickPlaceExpert:
    """Fetch pick-and-place: hover above the cube, descend, close, carry to the goal (100% over 200 seeds)."""

    def __init__(self):
        self.mover = FetchCubeMover()

    def reset(self) -> None:
        """Stateless: nothing to clear. Present for the teleoperator-like interface."""

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """Expert action (4,) for one Fetch pick-and-place state (28,) = observation (25) + goal (3)."""
        state = np.asarray(state, dtype=np.float64)
        return self.mover.action(state[GRIP_POS], state[OBJECT_POS], state[-3:], state[FINGERS].sum())


class FetchStackExpert:
    """Fetch 2-cube stack: cube 0 to the bottom target, then cube 1 onto it, lifting straight up after each
    release and carrying above the stack (else the lower cube is knocked away)."""

    def __init__(self, place_tol: float = 0.03):
        self.place_tol = place_tol
        self.mover = FetchCubeMover(carry_height=CUBE_SIZE + 0.02, release_tol=(0.015, 0.02))

    def reset(self) -> None:
        """Stateless: nothing to clear."""

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """Expert action (4,) for one Fetch stack state (40,) = observation (34) + goal (6)."""
        state = np.asarray(state, dtype=np.float64)
        grip, width = state[GRIP_POS], state[STACK_FINGERS].sum()
        cube0, cube1, bottom, top = state[STACK_CUBE0], state[STACK_CUBE1], state[-6:-3], state[-3:]
        if np.linalg.norm(cube0 - bottom) > self.place_tol:
            return self.mover.action(grip, cube0, bottom, width)
        return self.mover.action(grip, cube1, top, width)


class MetaWorldExpert:
    """Meta-World's own scripted policy for a task, on the full 39-d state (`expert_state()`)."""

    def __init__(self, policy_name: str):
        from metaworld import policies

        self.policy = getattr(policies, policy_name)()

    def reset(self) -> None:
        """Meta-World's policies are stateless."""

    def __call__(self, state: np.ndarray) -> np.ndarray:
        with warnings.catch_warnings():  # "Constant(s) may be too high": the env clips to [-1, 1], as it says
            warnings.filterwarnings("ignore", message=r"Constant\(s\) may be too high")
            action = self.policy.get_action(np.asarray(state, dtype=np.float64))
        return np.asarray(action, dtype=np.float32)


EXPERTS = {
    "safari_fetch_pick_place": FetchPickPlaceExpert,
    "safari_fetch_stack": FetchStackExpert,
    "safari_sawyer_nut_peg": lambda: MetaWorldExpert("SawyerAssemblyV3Policy"),
    "safari_sawyer_push_vision": lambda: MetaWorldExpert("SawyerPushV3Policy"),
}


def make_expert(env_type: str):
    """The scripted expert of a SAFARI env type (`EnvConfig.type`)."""
    if env_type not in EXPERTS:
        raise ValueError(f"No scripted expert for env type {env_type!r}; known: {sorted(EXPERTS)}")
    return EXPERTS[env_type]()
