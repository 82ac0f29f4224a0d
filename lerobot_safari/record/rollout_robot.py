"""A SAFARI sim as a registered LeRobot robot type for LeRobot's own deploy command, `lerobot-rollout`.

    lerobot-rollout --robot.type=safari_sim --robot.env_type=safari_fetch_pick_place \
        --robot.episodes_log=outputs/rollout_episodes.jsonl --policy.path=<a policy or a safari-guard folder> \
        --strategy.type=base --duration=60 --fps=25

LeRobot 0.6.1's rollout routes only scalar robot features whose names end in `.pos` or `.vel` into the
policy's `observation.state` (cameras aside), and sends only `.pos` / `.vel` action features, so this robot names
every state dim `<name>.pos` (`gripper_pos.x.pos`, ..., `goal.z.pos`) and the action `dx.pos` ... `gripper.pos`:
a policy trained on the task's flat layout (`observation.state`, the default `--env.obs_layout=flat`) runs
unchanged. When an episode ends (solved or out of time) the robot logs it and starts the next task instance,
as a person resetting the scene would; a real robot's rollout has no episodes at all.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.envs.configs import EnvConfig
from lerobot.robots import RobotConfig

from lerobot_safari.envs.configs import ACTION_NAMES
from lerobot_safari.record.sim_devices import SIM_ACTION_NAMES, SafariSimRobot


@RobotConfig.register_subclass("safari_sim")
@dataclass(kw_only=True)
class SafariRolloutRobotConfig(RobotConfig):
    # The task: a state-based `safari_*` env type in its flat layout (rollout feeds the policy
    # observation.state only). Named, not nested: an EnvConfig inside a RobotConfig would make draccus recurse
    # through LeRobot's env types that hold a robot themselves.
    env_type: str = "safari_fetch_pick_place"
    perturb_steps: int = 0  # random actions at each reset, as --env.perturb_steps
    # The first task instance's seed; each later episode takes the next one.
    first_seed: int = 0
    # Where every finished episode is appended as one JSON line (seed, steps, success, zero_actions); None: not kept.
    episodes_log: Path | None = None

    def __post_init__(self):
        super().__post_init__()
        known = sorted(k for k in EnvConfig.get_known_choices() if k.startswith("safari_"))
        if self.env_type not in known:
            raise ValueError(f"robot.env_type must be one of {known}, got {self.env_type!r}")
        if self.perturb_steps < 0:
            raise ValueError(f"robot.perturb_steps must be >= 0, got {self.perturb_steps}")
        if any(getattr(ft.type, "value", "") == "VISUAL" for ft in self.env.features.values()):
            raise ValueError(
                f"robot.env_type={self.env_type!r} is a camera task; the rollout robot serves the state tasks "
                "(LeRobot 0.6.1's rollout routes only scalar '.pos'/'.vel' robot features into observation.state, "
                "never observation.environment_state)"
            )

    @property
    def env(self) -> EnvConfig:
        return EnvConfig.get_choice_class(self.env_type)(perturb_steps=self.perturb_steps)


def state_names(env_cfg: EnvConfig) -> list[str]:
    names = env_cfg.feature_names.get("agent_pos") if hasattr(env_cfg, "feature_names") else None
    dim = env_cfg.features["agent_pos"].shape[0]
    return list(names) if names else [f"state_{i}" for i in range(dim)]


class SafariRolloutRobot(SafariSimRobot):
    """The record loop's sim robot (`SafariSimRobot`: env lifecycle, seeded reset, step) with scalar `.pos`
    features and episodes that restart themselves (see the module docstring)."""

    config_class = SafariRolloutRobotConfig
    name = "safari_sim"

    def __init__(self, config: SafariRolloutRobotConfig):
        super().__init__(config)
        self.state_keys = [f"{n}.pos" for n in state_names(config.env)]
        self.action_keys = [f"{n}.pos" for n in ACTION_NAMES]
        self.seed = config.first_seed
        self.steps = self.zero_actions = 0
        self.episodes: list[dict] = []

    @property
    def observation_features(self) -> dict:
        return dict.fromkeys(self.state_keys, float)

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(self.action_keys, float)

    def connect(self, calibrate: bool = True) -> None:
        super().connect(calibrate)
        self._start(self.config.first_seed)

    def _start(self, seed: int) -> None:
        self.reset(seed)
        self.seed, self.steps, self.zero_actions = seed, 0, 0

    def get_observation(self) -> dict[str, float]:
        state = super().get_observation()["agent_pos"]
        return {k: float(v) for k, v in zip(self.state_keys, state, strict=True)}

    def send_action(self, action: dict[str, float]) -> dict[str, float]:
        """One sim step with the action's `.pos` entries; a dict without them (rollout's return to the initial
        position sends joint targets, which a Cartesian sim has not) moves nothing."""
        self._require_connected()
        if not all(k in action for k in self.action_keys):
            return {}
        vector = np.array([float(action[k]) for k in self.action_keys], dtype=np.float32)
        if not np.all(np.isfinite(vector)):
            raise FloatingPointError(f"refusing to step the sim with a non-finite action {vector}")
        super().send_action(dict(zip(SIM_ACTION_NAMES, vector.tolist(), strict=True)))
        self.steps += 1
        self.zero_actions += int(not vector.any())
        if self.done:
            self._log_episode(self.success)
            self._start(self.seed + 1)
        return {k: float(v) for k, v in zip(self.action_keys, vector, strict=True)}

    def _log_episode(self, success: bool) -> None:
        record = {
            "seed": self.seed,
            "steps": self.steps,
            "success": success,
            "zero_actions": self.zero_actions,
        }
        self.episodes.append(record)
        if self.config.episodes_log is not None:
            path = Path(self.config.episodes_log)
            path.parent.mkdir(parents=True, exist_ok=True)
            with path.open("a") as f:
                f.write(json.dumps(record) + "\n")
