"""LeRobot `EnvConfig` types for the SAFARI tasks, so lerobot-eval and safari-record can build them."""

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

# Episode seeds reserved for testing: safari-record refuses them, lerobot-eval's default --seed=1000 uses them.
TEST_SEED_START = 1000
TEST_SEED_COUNT = 1000
TEST_SEEDS = range(TEST_SEED_START, TEST_SEED_START + TEST_SEED_COUNT)


def overlapping_test_seeds(seeds: range | list[int]) -> list[int]:
    """The members of `seeds` that are reserved for testing."""
    return [s for s in seeds if s in TEST_SEEDS]


@dataclass
class SafariEnvConfig(EnvConfig):
    """Common fields of the SAFARI tasks. `perturb_steps` random actions start each episode (distribution
    shift); `render_*` size the frames lerobot-eval writes to video."""

    episode_length: int = 50
    perturb_steps: int = 0
    perturb_std: float = 0.3
    render_mode: str = "rgb_array"
    render_width: int = 128
    render_height: int = 128

    @property
    def package_name(self) -> str:
        return "lerobot_safari"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "max_episode_steps": self.episode_length,
            "perturb_steps": self.perturb_steps,
            "perturb_std": self.perturb_std,
            "render_mode": self.render_mode,
            "render_width": self.render_width,
            "render_height": self.render_height,
        }


@EnvConfig.register_subclass("safari_fetch_pick_place")
@dataclass
class SafariFetchPickPlaceEnv(SafariEnvConfig):
    """Fetch pick-and-place (gymnasium-robotics FetchPickAndPlace-v4), 28-d state = observation + goal."""

    task: str | None = "FetchPickAndPlace-v0"
    fps: int = 25
    episode_length: int = 50
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(4,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(28,)),
        }
    )
    features_map: dict[str, str] = field(default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE})
