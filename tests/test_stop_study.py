import numpy as np
import pytest

from lerobot_safari.experiments.stop_study import run_stop_study, stop_scores


def test_stop_scores_counts_stopped_successes_and_failures():
    traces = [[0.1, 0.2, 5.0], [0.1, 0.1], [3.0, 0.1], [0.1, 0.2, 0.3]]
    success = [True, True, False, False]
    scores = stop_scores(traces, success, threshold=1.0)
    assert scores["false_stops"] == 0.5 and scores["caught"] == 0.5 and scores["mean_stop_step"] == 0.0
    assert stop_scores(traces, success, threshold=10.0)["caught"] == 0.0


def test_stop_study_scores_both_rules_on_own_test_starts(trained, tmp_path):
    from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv

    folder = tmp_path / "policy"
    for part in ("policy", "pre", "post"):
        trained[part].save_pretrained(folder)
    out = run_stop_study(
        [folder],
        SafariFetchPickPlaceEnv(),
        tmp_path / "out",
        n_validation=12,
        n_test=6,
        alpha=0.3,
        command="test",
    )
    row = out["policies"][0]
    assert row["test_seeds"] == [1000, 1005] and row["factor"]["threshold"] == pytest.approx(
        trained["policy"].failure_threshold
    )
    assert 0 <= row["validation_successes"] <= 12 and 0 <= row["test_success"] <= 1
    for rule in ("factor", "conformal"):
        assert all(np.isnan(row[rule][k]) or 0 <= row[rule][k] <= 1 for k in ("false_stops", "caught"))
    assert "| conformal, 30 % (validation rollouts) |" in (tmp_path / "out" / "results.md").read_text()
