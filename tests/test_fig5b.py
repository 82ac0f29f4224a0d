import numpy as np

from lerobot_safari.experiments.fig5b import Fig5BConfig, prediction_scores, run_fig5b


def test_prediction_scores_known_values():
    s = prediction_scores([3, None, 5, None], [True, True, False, False])
    assert (s["precision"], s["recall"], s["f1"], s["mean_step_to_predict"]) == (0.5, 0.5, 0.5, 3.0)
    assert abs(s["always_fail_f1"] - 2 * 0.5 / 1.5) < 1e-12


def test_fig5b_smoke(tmp_path):
    cfg = Fig5BConfig(
        horizons=[0, 2], n_seeds=1, n_demos=3, n_heldout=1, n_test=3, n_validation=3, train_steps=40,
        output_dir=tmp_path / "out", work_dir=tmp_path / "work",
    )  # fmt: skip
    seeds = run_fig5b(cfg)
    assert set(seeds[0]["T"]) == {"0", "2"} and (tmp_path / "out" / "fig5b.png").exists()
    assert all(np.isfinite(seeds[0]["T"][t]["threshold"]) for t in ("0", "2"))
    conformal = seeds[0]["T"]["0"]["conformal"]
    assert conformal["validation_successes"] >= 0 and conformal["threshold"] > 0
    assert "Conformal threshold" in (tmp_path / "out" / "results.md").read_text()
