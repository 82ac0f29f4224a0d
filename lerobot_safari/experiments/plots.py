"""Figures shared by the experiments: uncertainty over time by episode outcome."""

from pathlib import Path

import numpy as np

from lerobot_safari.evaluation import EpisodeResult


def uncertainty_bands(series: list[list[float]], quantiles=(0.25, 0.5, 0.75)) -> dict[str, np.ndarray]:
    """Per-step quantiles of u over the episodes still running at that step.

    Args:
        series: one list of u per episode (episodes end at different steps).

    Returns:
        {"q25", "q50", "q75": (T,) arrays, "n": (T,) number of episodes running}, T the longest episode.
    """
    length = max((len(s) for s in series), default=0)
    padded = np.full((len(series), length), np.nan)
    for i, s in enumerate(series):
        padded[i, : len(s)] = s
    n = np.sum(~np.isnan(padded), axis=0)
    out = {"n": n}
    for q in quantiles:
        out[f"q{round(100 * q)}"] = np.nanquantile(padded, q, axis=0) if length else np.zeros(0)
    return out


def plot_uncertainty_by_outcome(
    runs: list[tuple[list[EpisodeResult], float]], path: Path, title: str, min_episodes: int = 3
) -> dict:
    """u(s_t) / failure threshold over time for every episode, by outcome (median and inter-quartile band,
    steps with at least `min_episodes` running), the threshold at 1, and below it the distribution of first
    warnings (first step above the threshold) for failed and successful episodes.

    Args:
        runs: (episodes, failure threshold) of each policy (e.g. each training seed), so that seeds with
            different scales share one axis.

    Returns:
        What was plotted: per outcome the episode count, the bands and the first-warning steps.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = {"success": ([], []), "failure": ([], [])}
    for episodes, threshold in runs:
        for r in episodes:
            series, warnings = groups["success" if r.success else "failure"]
            series.append([u / threshold for u in r.uncertainty])
            if r.failure_step is not None:
                warnings.append(r.failure_step)
    fig, (ax, hist) = plt.subplots(2, 1, figsize=(6.5, 5.5), sharex=True, height_ratios=[2.2, 1])
    colors = {"success": "tab:green", "failure": "tab:red"}
    summary = {}
    for outcome, (series, warnings) in groups.items():
        bands = uncertainty_bands(series)
        keep = bands["n"] >= min_episodes
        steps = np.arange(len(keep))[keep]
        label = f"{outcome} ({len(series)} episodes)"
        if keep.any():
            ax.plot(steps, bands["q50"][keep], color=colors[outcome], label=f"{label}: median")
            ax.fill_between(steps, bands["q25"][keep], bands["q75"][keep], color=colors[outcome], alpha=0.25)
        summary[outcome] = {"episodes": len(series), "first_warnings": warnings, **bands}
    ax.axhline(1.0, color="black", ls="--", lw=1, label="failure threshold")
    ax.set_yscale("log")
    ax.set_ylabel("u(s_t) / failure threshold")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    longest = max((len(s) for series, _ in groups.values() for s in series), default=1)
    bins = np.arange(0, longest + 2) - 0.5
    for outcome, (series, warnings) in groups.items():
        share = f"{len(warnings)}/{len(series)} warned"
        hist.hist(warnings, bins=bins, color=colors[outcome], alpha=0.6, label=f"{outcome}: {share}")
    hist.set_xlabel("step")
    hist.set_ylabel("first warnings")
    hist.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return summary
