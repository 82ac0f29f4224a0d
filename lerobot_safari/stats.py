"""The t-interval every SAFARI report states (few episodes or seeds: Student t, not the normal 1.96)."""

import numpy as np
from scipy import stats as scipy_stats


def mean_and_se(values) -> tuple[float, float]:
    """Mean and standard error of the mean (0 for a single value)."""
    x = np.asarray(values, dtype=float)
    se = float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else 0.0
    return float(x.mean()), se


def t_interval(values, level: float = 0.95) -> tuple[float, float]:
    """Student-t confidence interval of the mean (n - 1 degrees of freedom: right for a few seeds, where the
    normal 1.96 is too narrow). A single value gives (nan, nan)."""
    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return float("nan"), float("nan")
    mean, se = mean_and_se(x)
    half = float(scipy_stats.t.ppf(0.5 + level / 2, df=len(x) - 1)) * se
    return mean - half, mean + half
