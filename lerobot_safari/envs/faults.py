"""Faults injected mid-episode into a Fetch task, to test whether failure prediction stops in time.

`FaultInjection` wraps a SAFARI Fetch env; from step `fault_step` on:
- `displace`: the cube is moved once by `magnitude` metres in a random horizontal direction (it drops if
  held);
- `action_noise`: N(0, magnitude^2) is added to the executed xyz displacement at every step;
- `gripper_stuck`: the gripper ignores "close" commands (it stays open).
"""

import gymnasium as gym
import numpy as np

FAULTS = ("displace", "action_noise", "gripper_stuck")


class FaultInjection(gym.Wrapper):
    """Inject one fault into a Fetch SAFARI env at a given step of every episode.

    Args:
        env: a SAFARI Fetch env (`lerobot_safari.envs.fetch.FetchSafariEnv`), possibly wrapped.
        fault: one of FAULTS.
        fault_step: the policy step at which the fault starts.
        magnitude: metres for `displace`, action units for `action_noise` (ignored for `gripper_stuck`).
        seed: seeds the fault's own randomness (direction, noise) together with the episode seed.
    """

    def __init__(self, env: gym.Env, fault: str, fault_step: int, magnitude: float = 0.1, seed: int = 0):
        super().__init__(env)
        if fault not in FAULTS:
            raise ValueError(f"fault must be one of {FAULTS}, got {fault!r}")
        if fault_step < 0 or magnitude < 0:
            raise ValueError(f"fault_step and magnitude must be >= 0, got {fault_step}, {magnitude}")
        self.fault, self.fault_step, self.magnitude, self.seed = fault, fault_step, magnitude, seed
        self._step = 0
        self._rng = np.random.default_rng(seed)

    def reset(self, *, seed: int | None = None, options=None):
        self._step = 0
        self._rng = np.random.default_rng([self.seed, 0 if seed is None else seed])
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        action = np.array(action, dtype=np.float32, copy=True)
        if self._step >= self.fault_step:
            if self.fault == "action_noise":
                action[:3] = action[:3] + self._rng.normal(0.0, self.magnitude, 3)
            elif self.fault == "gripper_stuck":
                action[3] = max(action[3], 1.0)  # +1 opens the Fetch gripper; "close" is ignored
            elif self.fault == "displace" and self._step == self.fault_step:
                self._displace_cube()
        self._step += 1
        return self.env.step(np.clip(action, -1.0, 1.0))

    def _displace_cube(self) -> None:
        inner = self.env.unwrapped._env.unwrapped  # the gymnasium-robotics MujocoFetchEnv
        angle = self._rng.uniform(0, 2 * np.pi)
        qpos = inner._utils.get_joint_qpos(inner.model, inner.data, "object0:joint").copy()
        qpos[:2] += self.magnitude * np.array([np.cos(angle), np.sin(angle)])
        inner._utils.set_joint_qpos(inner.model, inner.data, "object0:joint", qpos)
        inner._mujoco.mj_forward(inner.model, inner.data)
