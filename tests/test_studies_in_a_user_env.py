"""The judge and DAgger studies in a user's own env with its own expert (tests/user_task, a package outside
lerobot_safari): the studies take any registered env type, its success from info["is_success"] and its
registered expert, and write their reports."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

PLUGIN_DIR = Path(__file__).parent / "user_task"
TINY_ACT = {"dim_model": 32, "dim_feedforward": 64, "n_heads": 2, "n_encoder_layers": 1, "n_decoder_layers": 1,
            "n_vae_encoder_layers": 1, "chunk_size": 10, "n_action_steps": 2,
            "normalization_mapping": {"STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"}}  # fmt: skip


@pytest.fixture(scope="module")
def reach_env():
    sys.path.insert(0, str(PLUGIN_DIR))
    try:
        from safari_reach_plugin import ReachGoalEnvConfig
    finally:
        sys.path.remove(str(PLUGIN_DIR))
    return ReachGoalEnvConfig()


def test_the_judge_study_runs_in_a_user_env(reach_env, tmp_path):
    from lerobot_safari.experiments.judge import JudgeStudyConfig, run_judge_study

    cfg = JudgeStudyConfig(
        env=reach_env, actor_fields=dict(TINY_ACT), actor_steps=30, judge_steps=200, n_seeds=1, n_demos=6,
        n_heldout=2, n_test=8, n_validation=8, workers=1, tune=True, lerobot_eval_seeds=[],
        output_dir=tmp_path / "out", work_dir=tmp_path / "work",
    )  # fmt: skip
    summary = run_judge_study(cfg)
    traces = np.load(cfg.output_dir / "traces_seed0.npz")
    failed = ~traces["actor_test_success"].astype(bool)
    assert summary["seeds"][0]["actors"]["actor"]["failures"] == failed.sum()
    # every failure of the user's env gets a point of no return from the user's expert (or -2), none a success
    assert ((traces["actor_test_no_return"] >= 0) | (traces["actor_test_no_return"] == -2))[failed].all()
    assert "user_reach_goal" in (cfg.output_dir / "results.md").read_text()


def test_the_dagger_study_runs_in_a_user_env_with_its_expert(reach_env, tmp_path):
    from lerobot_safari.experiments.judge.dagger import DaggerStudyConfig, run_dagger_study

    cfg = DaggerStudyConfig(
        env=reach_env, actor_fields=dict(TINY_ACT), actor_steps=30, finetune_steps=20, judge_steps=100, n_demos=3,
        n_heldout=1, expert_frames=40, max_tries=15, n_seeds=1, n_test=4, n_validation=4, tune=True, workers=1,
        output_dir=tmp_path / "out", work_dir=tmp_path / "work", gate_threshold="validation",
    )  # fmt: skip
    summary = run_dagger_study(cfg)
    seed = json.loads((cfg.output_dir / "seed0.json").read_text())
    assert set(summary["arms"]) == set(seed["arms"])
    # the user's expert took over and labelled demos the actor was fine-tuned on, up to the frame budget
    for arm in ("random", "zero", "pl"):
        result = seed["arms"][arm]
        assert result["takeovers"] > 0 and result["demos_added"] > 0, arm
        assert result["expert_frames"] >= cfg.expert_frames and not result["incomplete"], arm
        assert result["trained_episodes"] == cfg.n_demos + result["demos_added"], arm
