def test_hybrid_study_smoke(tmp_path):
    from lerobot_safari.experiments.hybrid_study import HybridStudyConfig, run_hybrid_study

    cfg = HybridStudyConfig(
        n_seeds=2, n_demos=3, n_heldout=1, n_test=3, train_steps=40, variants=["residual_traj_b0.1_trust"],
        output_dir=tmp_path / "out", work_dir=tmp_path / "work",
    )  # fmt: skip
    summary = run_hybrid_study(cfg)
    assert set(summary) == {"bc", "residual_traj_b0.1_trust"}
    assert (
        summary["bc"]["minus_bc"]["mean_diff"] == 0.0
        and (tmp_path / "out" / "safari_fetch_pick_place" / "tune" / "results.md").exists()
    )
    # A variant added later runs alone on the stored seeds (BC retrained and checked to be the same networks).
    import json

    seed0 = tmp_path / "out" / "safari_fetch_pick_place" / "tune" / "seed0.json"
    before = json.loads(seed0.read_text())
    cfg.variants = ["residual_traj_b0.1_trust", "shoot32_residual_traj_b0.2_trust"]
    summary = run_hybrid_study(cfg)
    assert set(summary) == {"bc", "residual_traj_b0.1_trust", "shoot32_residual_traj_b0.2_trust"}
    after = json.loads(seed0.read_text())
    assert after["methods"]["residual_traj_b0.1_trust"] == before["methods"]["residual_traj_b0.1_trust"]
    assert after["methods"]["bc"]["success"] == before["methods"]["bc"]["success"]


def test_pessimism_and_familiarity_variants_need_their_networks_and_run_with_them(tmp_path):
    import pytest

    from lerobot_safari import SafariConfig
    from lerobot_safari.experiments.hybrid_study import HybridStudyConfig, run_hybrid_study, training_needs

    assert not any(training_needs(v) for v in HybridStudyConfig().variants)  # the default: the three heads
    with pytest.raises(
        ValueError, match="variant 'shoot32_pessimism10' needs .*--policy.dynamics_ensemble_size"
    ):
        HybridStudyConfig(variants=["shoot32_pessimism10"])
    with pytest.raises(ValueError, match="variant 'shoot32_actfam0.3' needs .*--policy.state_action_dae"):
        HybridStudyConfig(variants=["shoot32_actfam0.3"])
    cfg = HybridStudyConfig(
        policy=SafariConfig(device="cpu", dynamics_ensemble_size=3, state_action_dae=True), n_seeds=1, n_demos=3,
        n_heldout=1, n_test=2, train_steps=40, variants=["shoot32_pessimism10", "shoot32_actfam0.3"],
        output_dir=tmp_path / "out", work_dir=tmp_path / "work",
    )  # fmt: skip
    summary = run_hybrid_study(cfg)
    assert set(summary) == {"bc", "shoot32_pessimism10", "shoot32_actfam0.3"}
