import pytest
from lerobot.configs import FeatureType, PolicyFeature, PreTrainedConfig
from lerobot.policies.factory import get_policy_class
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.import_utils import register_third_party_plugins

from lerobot_safari import SafariConfig, SafariPolicy
from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv


def test_plugin_discovery_registers_policy_and_env():
    register_third_party_plugins()
    from lerobot.envs.configs import EnvConfig

    assert PreTrainedConfig.get_choice_class("safari") is SafariConfig
    assert get_policy_class("safari") is SafariPolicy
    assert EnvConfig.get_choice_class("safari_fetch_pick_place") is SafariFetchPickPlaceEnv


def test_measured_planner_defaults_and_the_paper_planner_one_flag_away():
    cfg = SafariConfig()
    assert (cfg.planner_mode, cfg.planner_objective, cfg.beta) == ("residual", "trajectory", 0.2)
    assert (cfg.planner_init_std, cfg.planner_min_std, cfg.planner_action_clip) == (0.1, 0.02, 0.3)
    paper = SafariConfig(paper_planner=True)
    assert (paper.planner_mode, paper.planner_objective, paper.beta) == ("paper", "final", 0.2)
    assert (paper.planner_init_std, paper.planner_min_std, paper.planner_action_clip) == (1.0, 0.05, 2.0)


def test_paper_defaults():
    cfg = SafariConfig()
    assert cfg.dae_noise_std == 0.1
    assert cfg.imagination_horizon == 5
    assert cfg.beta == 0.2
    assert cfg.policy_hidden_dims == [128, 128, 128]
    assert cfg.observation_delta_indices == [0, 1]
    assert cfg.action_delta_indices == [0]
    assert cfg.get_optimizer_preset().lr == 1e-3


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("beta", -0.1, "beta"),
        ("planner", "mppi", "planner"),
        ("plan_horizon", 0, "plan_horizon"),
        ("planner_elites", 1000, "planner_elites"),
        ("heldout_quantile", 1.5, "heldout_quantile"),
        ("threshold_reference", "median", "threshold_reference"),
        ("imagination_horizon", -1, "imagination_horizon"),
        ("planner_pessimism", 1.0, "dynamics_ensemble_size"),
        ("dynamics_ensemble_size", 0, "dynamics_ensemble_size"),
        ("planner_action_familiarity", 1.0, "state_action_dae"),
    ],
)
def test_bad_hyperparameter_names_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        SafariConfig(**{field: value})


def test_validate_features_names_missing_and_extra_features():
    cfg = SafariConfig(output_features={ACTION: PolicyFeature(FeatureType.ACTION, (4,))})
    with pytest.raises(ValueError, match="observation.state"):
        cfg.validate_features()
    cfg.input_features = {
        OBS_STATE: PolicyFeature(FeatureType.STATE, (28,)),
        "observation.image": PolicyFeature(FeatureType.VISUAL, (3, 32, 32)),
    }
    with pytest.raises(ValueError, match="observation.image"):
        cfg.validate_features()
    cfg.input_features = {OBS_STATE: PolicyFeature(FeatureType.STATE, (28,))}
    cfg.output_features = {}
    with pytest.raises(ValueError, match="action"):
        cfg.validate_features()


def test_paper_planner_refuses_a_conflicting_override_naming_the_field():
    with pytest.raises(ValueError, match="planner_init_std=0.5"):
        SafariConfig(paper_planner=True, planner_init_std=0.5)
    with pytest.raises(ValueError, match="planner_objective"):
        SafariConfig(paper_planner=True, planner_objective="trajectory")
    agreeing = SafariConfig(paper_planner=True, planner_mode="paper", planner_action_clip=2.0)
    assert agreeing.planner_objective == "final"


def test_a_saved_policy_takes_the_paper_planner_when_loaded_with_it(tmp_path):
    from tests.helpers import state_config

    SafariPolicy(state_config()).save_pretrained(tmp_path)
    measured = PreTrainedConfig.from_pretrained(tmp_path)
    assert (measured.planner_mode, measured.planner_init_std) == ("residual", 0.1)
    paper = PreTrainedConfig.from_pretrained(tmp_path, cli_overrides=["--paper_planner=true"])
    assert (paper.planner_mode, paper.planner_objective, paper.planner_action_clip) == ("paper", "final", 2.0)
    SafariPolicy(state_config(planner_init_std=0.5)).save_pretrained(tmp_path / "own")
    with pytest.raises(Exception) as refused:  # draccus wraps the config's ValueError (the CLIs unwrap it)
        PreTrainedConfig.from_pretrained(tmp_path / "own", cli_overrides=["--paper_planner=true"])
    assert "planner_init_std=0.5 was given" in str(refused.value.__cause__ or refused.value)
