"""Checkpoints load through safetensors only, strictly, and refuse anything changed, foreign or mismatched."""

import pickle

import pytest
import torch
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.policies.factory import make_pre_post_processors
from safetensors.torch import load_file, save_file

from lerobot_safari import SafariConfig, SafariPolicy
from lerobot_safari.hub import write_policy_folder
from lerobot_safari.modeling_safari import WEIGHTS_DIGEST
from lerobot_safari.training import check_dataset_matches, check_same_dataset, episodes_stats
from tests.conftest import REPO_ID, record_demos


@pytest.fixture
def folder(trained, tmp_path):
    return write_policy_folder(trained["policy"], trained["pre"], trained["post"], tmp_path / "policy")


def test_the_load_path_never_unpickles(folder, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("pickle was used on the load path")

    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(torch, "load", refuse)
    policy = SafariPolicy.from_pretrained(folder)
    make_pre_post_processors(policy.config, pretrained_path=str(folder))
    assert policy.is_calibrated
    assert not list(folder.glob("*.bin")) and not list(folder.glob("*.pt")) and not list(folder.glob("*.pkl"))


def test_truncated_weights_are_refused(folder):
    weights = folder / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    with pytest.raises(ValueError, match="changed after it was saved"):
        SafariPolicy.from_pretrained(folder)
    (folder / WEIGHTS_DIGEST).unlink()  # a folder without the digest (e.g. written by hand)
    with pytest.raises(ValueError, match="not a readable safetensors file"):
        SafariPolicy.from_pretrained(folder)


def test_tampered_weights_are_refused(folder):
    weights = folder / "model.safetensors"
    state = load_file(weights)
    key = next(k for k in state if k.endswith("weight"))
    state[key] = state[key] + 0.01  # finite, plausible, wrong
    save_file(state, weights)
    with pytest.raises(ValueError, match="SHA-256"):
        SafariPolicy.from_pretrained(folder)
    (folder / WEIGHTS_DIGEST).unlink()
    state[key][0, 0] = float("nan")
    save_file(state, weights)
    with pytest.raises(ValueError, match=f"'{key}' holds NaN"):
        SafariPolicy.from_pretrained(folder)


def test_missing_or_reshaped_tensors_are_refused(folder):
    weights = folder / "model.safetensors"
    (folder / WEIGHTS_DIGEST).unlink()
    state = load_file(weights)
    dropped = dict(state)
    dropped.pop("err_train")
    save_file(dropped, weights)
    with pytest.raises(ValueError, match="missing tensors \\['err_train'\\]"):
        SafariPolicy.from_pretrained(folder)
    key = next(k for k in state if k.endswith("weight"))
    state[key] = torch.zeros(3, 3)
    save_file(state, weights)
    with pytest.raises(ValueError, match=f"tensor '{key}' has shape \\(3, 3\\)"):
        SafariPolicy.from_pretrained(folder)


def test_a_config_of_another_policy_type_is_refused(tmp_path):
    from lerobot.policies.act.configuration_act import ACTConfig

    ACTConfig()._save_pretrained(tmp_path)
    with pytest.raises(TypeError, match="policy type 'act'"):
        SafariPolicy.from_pretrained(tmp_path)


def test_a_dataset_with_other_features_is_refused(trained, tmp_path):
    from lerobot_safari.envs.configs import SafariFetchStackEnv
    from lerobot_safari.envs.experts import make_expert
    from lerobot_safari.record.durable import DurableRecorder
    from lerobot_safari.record.loop import record_expert_episodes

    env_cfg = SafariFetchStackEnv()
    recorder = DurableRecorder.create("local/stack", tmp_path / "stack", env_cfg)
    record_expert_episodes(env_cfg, recorder, make_expert(env_cfg.type), 1, range(0, 900), task="t")
    recorder.close()
    with pytest.raises(ValueError, match=r"'observation.state' has shape \(40,\).*expects \(28,\)"):
        check_dataset_matches(
            trained["policy"].config, LeRobotDatasetMetadata("local/stack", root=tmp_path / "stack")
        )


def test_calibrating_on_another_dataset_is_refused(trained, demo_root, tmp_path):
    meta = LeRobotDatasetMetadata(REPO_ID, root=demo_root)
    check_same_dataset(trained["pre"], meta, list(range(10)), "observation.state")  # the training data: fine
    record_demos(tmp_path / "other", 4, seed=500)  # same task and features, other demonstrations
    other = LeRobotDatasetMetadata(REPO_ID, root=tmp_path / "other")
    assert episodes_stats(other, [0, 1], ["observation.state"])  # readable, just not ours
    with pytest.raises(ValueError, match="not the dataset this policy was trained on"):
        check_same_dataset(trained["pre"], other, [0, 1, 2], "observation.state")


def test_safari_config_itself_still_loads(folder):
    assert isinstance(SafariPolicy.from_pretrained(folder).config, SafariConfig)


def test_a_checkpoint_saved_before_the_conformal_stop_loads_without_one(folder):
    """Weights written before `conformal_stop_u` existed load as "no conformal stop" (failure_rule auto:
    the factor threshold); every other missing tensor is still refused."""
    import json

    from lerobot_safari.modeling_safari import file_sha256

    weights = folder / "model.safetensors"
    state = load_file(weights)
    del state["conformal_stop_u"]
    save_file(state, weights)
    (folder / WEIGHTS_DIGEST).write_text(json.dumps({"sha256": file_sha256(weights)}))
    policy = SafariPolicy.from_pretrained(folder)
    assert (
        not policy.judge.has_conformal_stop and policy.judge.failure_rule == "factor" and policy.is_calibrated
    )
    del state["err_train"]
    save_file(state, weights)
    (folder / WEIGHTS_DIGEST).write_text(json.dumps({"sha256": file_sha256(weights)}))
    with pytest.raises(ValueError, match="missing tensors \\['err_train'\\]"):
        SafariPolicy.from_pretrained(folder)


def test_a_policy_saved_before_it_has_statistics_or_calibration_round_trips(tmp_path):
    from tests.helpers import state_config

    fresh = SafariPolicy(state_config())  # no dataset statistics, not calibrated: NaN markers everywhere
    fresh.save_pretrained(tmp_path / "fresh")
    loaded = SafariPolicy.from_pretrained(tmp_path / "fresh")
    assert not loaded.is_calibrated and torch.isnan(loaded.action_scale).all()
    for key, value in fresh.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[key], value, rtol=0, atol=0, equal_nan=True)
    # A marker is NaN in every entry; one NaN among set values is still corruption.
    weights = tmp_path / "fresh" / "model.safetensors"
    (tmp_path / "fresh" / WEIGHTS_DIGEST).unlink()
    state = load_file(weights)
    state["action_scale"] = torch.tensor([1.0, float("nan"), 1.0, 1.0])
    save_file(state, weights)
    with pytest.raises(ValueError, match="'action_scale' holds NaN"):
        SafariPolicy.from_pretrained(tmp_path / "fresh")


def test_a_policy_built_or_loaded_under_inference_mode_acts(folder):
    state = {"observation.state": torch.zeros(2, 28)}
    with torch.inference_mode():
        policy = SafariPolicy.from_pretrained(folder)  # its parameters are inference tensors
        hybrid = policy.select_action(state)  # the planner's many network calls
        policy.config.beta = 0.0
        bc = policy.select_action(state)
    assert hybrid.shape == bc.shape == (2, 4) and torch.isfinite(hybrid).all()
    reference = SafariPolicy.from_pretrained(folder)  # the same weights loaded outside inference mode
    reference.config.beta = 0.0
    with torch.no_grad():
        torch.testing.assert_close(reference.select_action(state), bc)
