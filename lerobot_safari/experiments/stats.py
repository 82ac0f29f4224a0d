"""Small statistics for paired, multi-seed comparisons."""

import numpy as np

from lerobot_safari.stats import mean_and_se, t_interval  # noqa: F401  (the studies' small statistics)


def _defined(values) -> np.ndarray:
    """The defined (non-NaN) values as a float array."""
    x = np.asarray(values, dtype=float)
    return x[~np.isnan(x)]


def defined_mean(values) -> float:
    """Mean of the defined (non-NaN) values; NaN when none is (e.g. every seed's AUROC undefined because all
    its episodes solved), without numpy's empty-slice warning."""
    x = _defined(values)
    return float(x.mean()) if len(x) else float("nan")


def defined_std(values) -> float:
    """Standard deviation of the defined (non-NaN) values; NaN when none is, without numpy's warning."""
    x = _defined(values)
    return float(x.std()) if len(x) else float("nan")


def defined_median(values) -> float:
    """Median of the defined (non-NaN) values; NaN when none is, without numpy's All-NaN warning."""
    x = _defined(values)
    return float(np.median(x)) if len(x) else float("nan")


def paired_summary(a, b) -> dict[str, float]:
    """a - b per seed: mean, SE, a t-based 95% interval, and wins/ties/losses of a."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    mean, se = mean_and_se(d)
    low, high = t_interval(d)
    return {
        "mean_diff": mean,
        "se": se,
        "n": len(d),
        "ci95_low": low,
        "ci95_high": high,
        "wins": int(np.sum(d > 0)),
        "ties": int(np.sum(d == 0)),
        "losses": int(np.sum(d < 0)),
    }


def auroc(scores, labels) -> float:
    """Area under the ROC curve of `scores` for binary `labels` (Mann-Whitney U; ties count half)."""
    scores, labels = np.asarray(scores, dtype=float), np.asarray(labels, dtype=bool)
    pos, neg = scores[labels], scores[~labels]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    greater = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(greater / (len(pos) * len(neg)))
