import numpy as np

from lerobot_safari.evaluation import EpisodeResult
from lerobot_safari.experiments.plots import plot_uncertainty_by_outcome, uncertainty_bands


def test_bands_use_the_episodes_still_running():
    bands = uncertainty_bands([[1.0, 2.0, 3.0], [3.0, 4.0], [5.0]])
    np.testing.assert_array_equal(bands["n"], [3, 2, 1])
    np.testing.assert_allclose(bands["q50"], [3.0, 3.0, 3.0])
    np.testing.assert_allclose(bands["q25"][:2], [2.0, 2.5])


def test_plot_groups_every_episode_by_outcome_on_a_common_scale(tmp_path):
    ok = EpisodeResult(0, True, 3, None, False, [1.0, 1.0, 1.0])
    bad = EpisodeResult(1, False, 3, 1, False, [2.0, 8.0, 9.0])
    bad2 = EpisodeResult(2, False, 2, 0, False, [20.0, 40.0])  # a second policy with threshold 10
    summary = plot_uncertainty_by_outcome([([ok, bad], 4.0), ([bad2], 10.0)], tmp_path / "u.png", "t", 1)
    assert (tmp_path / "u.png").stat().st_size > 0
    assert summary["success"]["episodes"] == 1 and summary["failure"]["episodes"] == 2
    assert (
        sorted(summary["failure"]["first_warnings"]) == [0, 1] and summary["success"]["first_warnings"] == []
    )
    np.testing.assert_allclose(summary["failure"]["q50"], [1.25, 3.0, 2.25])  # u / threshold
