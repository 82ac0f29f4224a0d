import numpy as np

from lerobot_safari.experiments.stats import auroc, paired_summary, t_interval


def test_t_interval_is_wider_than_the_normal_one_for_few_seeds():
    d = [2.0, -1.0, 4.0]  # mean 5/3, SE = std(ddof=1) / sqrt(3)
    low, high = t_interval(d)
    se = np.std(d, ddof=1) / np.sqrt(3)
    assert abs((high - low) / 2 - 4.302653 * se) < 1e-4  # t_{0.975, 2} = 4.3027, not 1.96
    summary = paired_summary([3.0, 1.0, 5.0], [1.0, 2.0, 1.0])
    assert summary["n"] == 3 and (summary["ci95_low"], summary["ci95_high"]) == (low, high)
    assert (summary["wins"], summary["ties"], summary["losses"]) == (2, 0, 1)
    assert all(np.isnan(t_interval([1.0])))


def test_auroc_known_values():
    assert auroc([1, 2, 3, 4], [False, False, True, True]) == 1.0
    assert auroc([1, 1], [False, True]) == 0.5
    assert np.isnan(auroc([1, 2], [True, True]))


def test_defined_mean_std_and_median_skip_undefined_values_and_are_silent_when_none_is_defined():
    import warnings

    from lerobot_safari.experiments.stats import defined_mean, defined_median, defined_std

    assert defined_mean([0.5, float("nan"), 1.0]) == 0.75
    assert defined_std([0.5, float("nan"), 1.0]) == 0.25
    assert defined_median([3.0, float("nan"), 1.0, 8.0]) == 3.0
    with warnings.catch_warnings():
        # numpy's empty-slice / All-NaN / degrees-of-freedom warnings would raise
        warnings.simplefilter("error")
        for f in (defined_mean, defined_std, defined_median):
            assert np.isnan(f([float("nan"), float("nan")]))
            assert np.isnan(f([]))
