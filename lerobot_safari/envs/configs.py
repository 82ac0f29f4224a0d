"""LeRobot `EnvConfig` types for the SAFARI tasks, so lerobot-eval and safari-record can build them."""

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_STATE

from lerobot_safari.seeds import TEST_SEED_COUNT, TEST_SEED_START, TEST_SEEDS  # noqa: F401  (the env types' starts)


def xyz(name: str) -> list[str]:
    return [f"{name}.x", f"{name}.y", f"{name}.z"]


# The name of every dimension of each task's state (`agent_pos` -> observation.state) and action, written into
# recorded datasets (`names` in meta/info.json) and used by reports that name a state dimension.
ACTION_NAMES = ["dx", "dy", "dz", "gripper"]
FINGERS = ["finger_right.pos", "finger_left.pos"]
FINGER_VELS = ["finger_right.vel", "finger_left.vel"]
PICK_PLACE_STATE_NAMES = [
    *xyz("gripper_pos"), *xyz("object0_pos"), *xyz("object0_rel_pos"), *FINGERS, *xyz("object0_rot"),
    *xyz("object0_velp"), *xyz("object0_velr"), *xyz("gripper_velp"), *FINGER_VELS, *xyz("goal"),
]  # fmt: skip
STACK_STATE_NAMES = [
    *xyz("gripper_pos"), *xyz("object0_pos"), *xyz("object1_pos"), *xyz("object0_rel_pos"),
    *xyz("object1_rel_pos"), *FINGERS, *xyz("object0_rot"), *xyz("object1_rot"), *xyz("object0_velp"),
    *xyz("object1_velp"), *xyz("gripper_velp"), *FINGER_VELS, *xyz("goal_bottom"), *xyz("goal_top"),
]  # fmt: skip
_NUT_FRAME = [
    *xyz("hand_pos"), "gripper_opening", *xyz("nut_pos"), "nut_quat.w", "nut_quat.x", "nut_quat.y", "nut_quat.z",
    *(f"padding.{i}" for i in range(7)),
]  # fmt: skip
NUT_PEG_STATE_NAMES = [*_NUT_FRAME, *(f"prev_{n}" for n in _NUT_FRAME), *xyz("goal")]
PUSH_VISION_STATE_NAMES = [*xyz("hand_pos"), *xyz("hand_vel")]


def state_features(dim: int) -> dict[str, PolicyFeature]:
    return {
        ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(4,)),
        "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(dim,)),
    }


@dataclass
class SafariEnvConfig(EnvConfig):
    """Common fields of the SAFARI tasks. `perturb_steps` random actions start each episode (distribution
    shift); `render_*` size the frames lerobot-eval writes to video."""

    episode_length: int = 50
    perturb_steps: int = 0
    perturb_std: float = 0.3
    # "flat": the whole state in observation.state (the stored results' layout); "split": the robot's
    # proprioception in observation.state, objects and goal in observation.environment_state (what LeRobot's
    # ACT and diffusion need besides a camera; SAFARI reads both). The camera task is the same in both.
    obs_layout: str = "flat"
    render_mode: str = "rgb_array"
    render_width: int = 128
    render_height: int = 128
    features_map: dict[str, str] = field(
        default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE, "pixels": OBS_IMAGE}
    )

    @property
    def package_name(self) -> str:
        return "lerobot_safari"

    @property
    def feature_names(self) -> dict[str, list[str]]:
        """Per-dimension names of the raw vector features (`agent_pos`, `action`)."""
        return {ACTION: ACTION_NAMES}

    def __post_init__(self):
        from lerobot_safari.envs.base import OBS_LAYOUTS, proprio_mask

        if self.obs_layout not in OBS_LAYOUTS:
            raise ValueError(f"env.obs_layout must be one of {OBS_LAYOUTS}, got {self.obs_layout!r}")
        names = self.feature_names.get("agent_pos")
        if self.obs_layout == "split" and names is not None and not proprio_mask(names).all():
            mask = proprio_mask(names)
            self.features = {
                **{k: v for k, v in self.features.items() if k != "agent_pos"},
                "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(int(mask.sum()),)),
                "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(int((~mask).sum()),)),
            }
            self.features_map = {**self.features_map, "environment_state": OBS_ENV_STATE}

    def split_names(self, names: dict[str, list[str]]) -> dict[str, list[str]]:
        """Per-dimension names in this config's layout (the split one divides `agent_pos`)."""
        from lerobot_safari.envs.base import proprio_mask

        if "environment_state" not in self.features or "agent_pos" not in names:
            return names
        mask = proprio_mask(names["agent_pos"])
        state = names["agent_pos"]
        return {
            **names,
            "agent_pos": [n for n, m in zip(state, mask, strict=True) if m],
            "environment_state": [n for n, m in zip(state, mask, strict=True) if not m],
        }

    @property
    def gym_kwargs(self) -> dict:
        # The length goes to the env itself as `episode_length`, not as gym.make's `max_episode_steps`: that
        # one only adds a TimeLimit wrapper, and the env's own (default) limit would still end the episode.
        return {
            "episode_length": self.episode_length,
            "perturb_steps": self.perturb_steps,
            "perturb_std": self.perturb_std,
            "render_mode": self.render_mode,
            "render_width": self.render_width,
            "render_height": self.render_height,
            **({"obs_layout": self.obs_layout} if self.obs_layout != "flat" else {}),
        }


@EnvConfig.register_subclass("safari_fetch_pick_place")
@dataclass
class SafariFetchPickPlaceEnv(SafariEnvConfig):
    """Fetch pick-and-place (gymnasium-robotics FetchPickAndPlace-v4), 28-d state = observation + goal."""

    task: str | None = "FetchPickAndPlace-v0"
    fps: int = 25
    episode_length: int = 50
    features: dict[str, PolicyFeature] = field(default_factory=lambda: state_features(28))

    @property
    def feature_names(self) -> dict[str, list[str]]:
        return self.split_names({ACTION: ACTION_NAMES, "agent_pos": PICK_PLACE_STATE_NAMES})


@EnvConfig.register_subclass("safari_fetch_stack")
@dataclass
class SafariFetchStackEnv(SafariEnvConfig):
    """Fetch 2-cube stack at a goal, 40-d state = observation (34) + bottom and top targets (6)."""

    task: str | None = "FetchStack-v0"
    fps: int = 25
    episode_length: int = 100
    features: dict[str, PolicyFeature] = field(default_factory=lambda: state_features(40))

    @property
    def feature_names(self) -> dict[str, list[str]]:
        return self.split_names({ACTION: ACTION_NAMES, "agent_pos": STACK_STATE_NAMES})


@EnvConfig.register_subclass("safari_sawyer_nut_peg")
@dataclass
class SafariSawyerNutPegEnv(SafariEnvConfig):
    """Sawyer nut onto peg (Meta-World assembly-v3), the full 39-d state."""

    task: str | None = "SawyerNutPeg-v0"
    fps: int = 80
    episode_length: int = 150
    features: dict[str, PolicyFeature] = field(default_factory=lambda: state_features(39))

    @property
    def feature_names(self) -> dict[str, list[str]]:
        return self.split_names({ACTION: ACTION_NAMES, "agent_pos": NUT_PEG_STATE_NAMES})


@EnvConfig.register_subclass("safari_sawyer_push_vision")
@dataclass
class SafariSawyerPushVisionEnv(SafariEnvConfig):
    """Sawyer push (Meta-World push-v3) from a 32x32 RGB camera plus end-effector position and velocity."""

    task: str | None = "SawyerPushVision-v0"
    fps: int = 80
    episode_length: int = 100
    image_size: int = 32
    features: dict[str, PolicyFeature] = field(default_factory=dict)

    def __post_init__(self):
        if self.image_size < 8:
            raise ValueError(f"image_size must be >= 8, got {self.image_size}")
        self.features = {
            **state_features(6),
            "pixels": PolicyFeature(type=FeatureType.VISUAL, shape=(self.image_size, self.image_size, 3)),
        }
        super().__post_init__()

    @property
    def gym_kwargs(self) -> dict:
        return {**super().gym_kwargs, "image_size": self.image_size}

    @property
    def feature_names(self) -> dict[str, list[str]]:
        return self.split_names({ACTION: ACTION_NAMES, "agent_pos": PUSH_VISION_STATE_NAMES})
