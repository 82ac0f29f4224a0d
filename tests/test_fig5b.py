import shutil

import numpy as np
import pytest

from lerobot_safari.experiments.fig5b import (
    Fig5BConfig,
    normalize_by_step,
    prediction_scores,
    run_fig5b,
    step_scale,
)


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
    assert seeds[0]["T"]["2"]["conformal_normalized"]["threshold"] > 0
    # The traces are kept: scoring again needs neither the policy nor the simulator.
    first = (tmp_path / "out" / "seed0.json").read_text()
    shutil.rmtree(tmp_path / "work")
    run_fig5b(cfg)
    assert (tmp_path / "out" / "seed0.json").read_text() == first and not (tmp_path / "work").exists()


def test_best_f1_is_the_best_threshold_on_the_same_episodes():
    from lerobot_safari.experiments.fig5b import best_f1

    # c = 0.5 separates them perfectly; no threshold does better than F1 = 1.
    assert best_f1([0.9, 0.8, 0.2, 0.1], [True, True, False, False]) == 1.0
    # reversed scores: the best is predicting failure always (F1 = 2 * 0.5 / 1.5).
    assert abs(best_f1([0.1, 0.2, 0.8, 0.9], [True, True, False, False]) - 2 / 3) < 1e-12


def test_step_scale_is_the_per_step_median_and_carries_its_last_value():
    scale = step_scale([np.array([2.0, 4.0, 6.0]), np.array([4.0, 8.0])])
    assert scale.tolist() == [3.0, 6.0, 6.0]
    assert normalize_by_step(np.array([3.0, 12.0, 6.0, 12.0]), scale).tolist() == [1.0, 2.0, 1.0, 2.0]


def test_fig5b_rejects_a_false_stop_rate_outside_0_1():
    with pytest.raises(ValueError, match="false_stop_rate must be in"):
        Fig5BConfig(false_stop_rate=1.5)


def test_fig5b_plot_draws_a_horizon_where_no_seed_predicted_a_failure_without_warnings(tmp_path):
    import warnings

    from lerobot_safari.experiments.fig5b import plot

    never = {"f1": 0.0, "mean_step_to_predict": float("nan")}  # no failure predicted: no step
    seeds = [
        {"T": {t: {**row, "conformal": row, "learned": row} for t, row in (("0", never), ("2", predicted))}}
        for predicted in ({"f1": 0.5, "mean_step_to_predict": 7.0}, {"f1": 0.7, "mean_step_to_predict": 9.0})
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "Mean of empty slice" would raise here
        plot(seeds, [0, 2], tmp_path / "fig5b.png")
    assert (tmp_path / "fig5b.png").stat().st_size > 0
