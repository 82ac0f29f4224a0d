"""Experts for sims: the contract any env type's expert meets, its registry, and SAFARI's four scripted experts.

The contract (`Expert`): `reset()` at each episode's start, `act(observation, env) -> action` at each step the
expert acts, with the env's raw observation (what a person would see) and the unwrapped gym env (a scripted
expert may read the sim's true state). The action must fit the env's action space. An env package registers
its expert with `register_expert("<env type>", factory)` when it is imported, so an expert is found the way
LeRobot finds the env: the package is a `lerobot_env_*` distribution (auto-imported) or named with
`--env.discover_packages_path=...`. SAFARI's four experts register the same way, below.

SAFARI's own experts are stateless phase controllers that read the phase off the current state: because the
phase is recomputed at every step, an expert can take over from any state a policy left behind (active
learning). They are also callable as `expert(state) -> action` on what the env's `expert_state()` returns.
"""

import warnings
from collections.abc import Callable
from typing import Protocol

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


class Expert(Protocol):
    """What SAFARI asks of any env type's expert (see the module docstring)."""

    def reset(self) -> None: ...

    def act(self, observation: dict, env) -> np.ndarray: ...


class PrivilegedStateExpert:
    """Base of SAFARI's scripted experts: `act` reads the sim's full state (`env.expert_state()`)."""

    def reset(self) -> None:
        """Stateless: nothing to clear."""

    def act(self, observation: dict, env) -> np.ndarray:
        return self(env.unwrapped.expert_state())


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


class FetchPickPlaceExpert(PrivilegedStateExpert):
    """Fetch pick-and-place: hover above the cube, descend, close, carry to the goal (100% over 200 seeds)."""

    def __init__(self):
        self.mover = FetchCubeMover()

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """Expert action (4,) for one Fetch pick-and-place state (28,) = observation (25) + goal (3)."""
        state = np.asarray(state, dtype=np.float64)
        return self.mover.action(state[GRIP_POS], state[OBJECT_POS], state[-3:], state[FINGERS].sum())


class FetchStackExpert(PrivilegedStateExpert):
    """Fetch 2-cube stack: cube 0 to the bottom target, then cube 1 onto it, lifting straight up after each
    release and carrying above the stack (else the lower cube is knocked away)."""

    def __init__(self, place_tol: float = 0.03):
        self.place_tol = place_tol
        self.mover = FetchCubeMover(carry_height=CUBE_SIZE + 0.02, release_tol=(0.015, 0.02))

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """Expert action (4,) for one Fetch stack state (40,) = observation (34) + goal (6)."""
        state = np.asarray(state, dtype=np.float64)
        grip, width = state[GRIP_POS], state[STACK_FINGERS].sum()
        cube0, cube1, bottom, top = state[STACK_CUBE0], state[STACK_CUBE1], state[-6:-3], state[-3:]
        if np.linalg.norm(cube0 - bottom) > self.place_tol:
            return self.mover.action(grip, cube0, bottom, width)
        return self.mover.action(grip, cube1, top, width)


class MetaWorldExpert(PrivilegedStateExpert):
    """Meta-World's own scripted policy for a task, on the full 39-d state (`expert_state()`)."""

    def __init__(self, policy_name: str):
        from metaworld import policies

        self.policy = getattr(policies, policy_name)()

    def __call__(self, state: np.ndarray) -> np.ndarray:
        with warnings.catch_warnings():  # "Constant(s) may be too high": the env clips to [-1, 1], as it says
            warnings.filterwarnings("ignore", message=r"Constant\(s\) may be too high")
            action = self.policy.get_action(np.asarray(state, dtype=np.float64))
        return np.asarray(action, dtype=np.float32)


EXPERTS: dict[str, Callable[[], Expert]] = {}


def register_expert(env_type: str, factory: Callable[[], Expert]) -> None:
    """Make `factory()` the expert of `env_type` (an env package calls this when it is imported)."""
    if not callable(factory):
        raise ValueError(f"the expert of env type {env_type!r} must be a callable factory, got {factory!r}")
    EXPERTS[env_type] = factory


def make_expert(env_type: str) -> Expert:
    """A fresh expert of an env type (`EnvConfig.type`), as its package registered it."""
    if env_type not in EXPERTS:
        raise ValueError(
            f"no expert registered for env type {env_type!r} (known: {sorted(EXPERTS)}); an env package registers "
            "one with lerobot_safari.envs.experts.register_expert(env_type, factory) when imported (a "
            "lerobot_env_* distribution, or --env.discover_packages_path=...)"
        )
    expert = EXPERTS[env_type]()
    for method in ("reset", "act"):
        if not callable(getattr(expert, method, None)):
            raise ValueError(
                f"the expert of env type {env_type!r} ({type(expert).__name__}) has no {method}() method: an expert "
                "has reset() and act(observation, env) -> action"
            )
    return expert


register_expert("safari_fetch_pick_place", FetchPickPlaceExpert)
register_expert("safari_fetch_stack", FetchStackExpert)
register_expert("safari_sawyer_nut_peg", lambda: MetaWorldExpert("SawyerAssemblyV3Policy"))
register_expert("safari_sawyer_push_vision", lambda: MetaWorldExpert("SawyerPushV3Policy"))
