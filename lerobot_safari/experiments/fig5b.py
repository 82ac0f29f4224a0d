"""Fig. 5B: failure prediction against the number of imagined steps T (paper, Sec. IV.C).

Per experiment seed: its own demos and held-out demos, one SAFARI training, one BC rollout on the seed's own
test starts (perturbed) keeping the visited states. For every T the failure threshold is recalibrated
(failure_factor x the held-out q90 of u computed with that T) and u is recomputed on the same visited states:
a failure is predicted at the first step with u above the threshold. Reported per T: precision, recall and
F1 of "predicted" against "failed", the mean step at which failures are predicted, and AUROC of episode-max u.
A second rule, the conformal threshold, fixes the false-stop rate instead: per T, the threshold that at most
`false_stop_rate` of successful *validation* episodes (own starts, outside the test range) would cross
(`calibration.conformal_threshold`), so that the T's are compared at the same rate of stopped successes.
A third rule, the step-normalized conformal threshold, divides u_t by its median at step t over all validation
episodes (outcomes not used) before the same conformal calibration: u is high early in every episode (the
perturbed start), so one constant threshold either fires early on successes or late on failures.
A fourth rule is learned: a logistic regression on the u trace so far (log u_t, its running max and mean, and
the step) fitted on the validation episodes of both outcomes, alarming at the first step whose log-odds exceed
the level with the best F1 on those validation episodes (`calibration.fit_failure_model`). The same fit on the
step alone is its control: it alarms when an episode runs long (successes end early), so it scores F1 late.

The u traces of every episode are kept (`traces_seed<k>.npz`), so the rules are scored again from them without
simulating (`analyze_seed`); `--tune=true` moves demos, test and validation starts outside the reported ones.
"""

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lerobot_safari.calibration import (
    best_alarm_threshold,
    conformal_threshold,
    failure_logits,
    fit_failure_model,
    heldout_quantiles,
    interpolate_quantile,
)
from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.configs import TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.evaluation import rollout_policy
from lerobot_safari.experiments.made_by import made_by
from lerobot_safari.experiments.seeds import seed_policy
from lerobot_safari.experiments.stats import auroc, defined_mean, defined_std, mean_and_se, t_interval
from lerobot_safari.replay import first_crossing
from lerobot_safari.seeds import VALIDATION_SEED_START
from lerobot_safari.training import load_frames

TUNING_OFFSET = 1_000_000  # --tune=true: every seed of the run far from the reported ones


@dataclass
class Fig5BConfig:
    study: str = "fig5b"  # the study this config runs (`safari-experiment --config_path=...`)
    env: SafariFetchPickPlaceEnv = field(default_factory=lambda: SafariFetchPickPlaceEnv(perturb_steps=10))
    policy: SafariConfig = field(default_factory=lambda: SafariConfig(device="cpu", beta=0.0))
    horizons: list[int] = field(default_factory=lambda: [0, 1, 2, 5, 10])
    n_seeds: int = 5
    n_demos: int = 20
    n_heldout: int = 4
    n_test: int = 50
    # Validation rollouts of the conformal rule (starts VALIDATION_SEED_START + k * n_validation onwards).
    n_validation: int = 50
    false_stop_rate: float = 0.1
    train_steps: int = 5000
    # Choose rules here: demo, test and validation starts outside everything the reported figure uses.
    tune: bool = False
    output_dir: Path | None = None  # default: docs/results/fig5b (tune: docs/results/fig5b_tune)
    work_dir: Path = Path("outputs/fig5b")

    def __post_init__(self):
        if self.output_dir is None:
            self.output_dir = Path("docs/results/fig5b_tune" if self.tune else "docs/results/fig5b")
        if not 0 < self.false_stop_rate < 1:
            raise ValueError(f"false_stop_rate must be in (0, 1), got {self.false_stop_rate}")

    @property
    def offset(self) -> int:
        return TUNING_OFFSET if self.tune else 0


def prediction_scores(first_steps: list[int | None], failed: list[bool]) -> dict:
    predicted = np.array([s is not None for s in first_steps])
    failed = np.array(failed)
    tp = float(np.sum(predicted & failed))
    steps = [s for s, f in zip(first_steps, failed, strict=True) if s is not None and f]
    return {
        "precision": tp / predicted.sum() if predicted.any() else float("nan"),
        "recall": tp / failed.sum() if failed.any() else float("nan"),
        "f1": 2 * tp / (predicted.sum() + failed.sum())
        if (predicted.any() or failed.any())
        else float("nan"),
        "mean_step_to_predict": float(np.mean(steps)) if steps else float("nan"),
        "always_fail_f1": 2 * failed.mean() / (1 + failed.mean()) if failed.any() else float("nan"),
        "tp": tp,
        "precision_den": float(predicted.sum()),
        "successes": float((~failed).sum()),
    }


def uncertainty_trace(policy, result, horizon: int) -> np.ndarray:
    """u(s_t) with T = horizon at every state an episode visited, (steps,)."""
    with torch.no_grad():
        return policy.imagined_uncertainty(torch.tensor(result.states), horizon=horizon).numpy()


def best_f1(max_u: list[float], failed: list[bool]) -> float:
    """The best F1 of "max u > c" over every threshold c, chosen on these same episodes: an upper bound for any
    threshold rule on episode-max u (calibrated ones must choose c without the outcomes)."""
    scores, failed = np.asarray(max_u), np.asarray(failed, dtype=bool)
    never = 2 * failed.mean() / (1 + failed.mean())  # c below every score: always predict failure
    return max(
        [never] + [2 * np.sum((scores > c) & failed) / (np.sum(scores > c) + failed.sum()) for c in scores]
    )


def step_scale(validation_traces: list[np.ndarray]) -> np.ndarray:
    """Median u at each step over the validation episodes (all outcomes), (longest episode,)."""
    return np.nanmedian(padded(validation_traces).astype(float), axis=0)


def normalize_by_step(u: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """u_t / scale_t (steps past the scale's end use its last value)."""
    steps = np.minimum(np.arange(len(u)), len(scale) - 1)
    return u / np.maximum(scale[steps], 1e-12)


def rollout_traces(cfg: Fig5BConfig, k: int) -> dict:
    """Train seed k's policy, run it on the test and validation starts, and return the u traces per T."""
    root = cfg.work_dir / (f"tune_seed{k}" if cfg.tune else f"seed{k}")
    nominal = dataclasses.replace(cfg.env, perturb_steps=0)
    demo_seeds = range(cfg.offset + k * 100 + 20_000, 2**31 - 1)
    trained = seed_policy(
        nominal,
        cfg.policy,
        root,
        "local/fig5b",
        cfg.n_demos,
        cfg.n_heldout,
        demo_seeds,
        cfg.train_steps,
        seed=k,
    )
    policy, pre = trained.policy, trained.preprocessor
    first_test = cfg.offset + TEST_SEED_START + k * cfg.n_test
    starts = list(range(first_test, first_test + cfg.n_test))
    results = rollout_policy(
        policy, pre, trained.postprocessor, cfg.env, starts, progress=False, record_states=True
    )
    heldout = load_frames("local/fig5b", root, trained.heldout_episodes, policy.config, pre)
    first_validation = cfg.offset + VALIDATION_SEED_START + k * cfg.n_validation
    validation = rollout_policy(
        policy, pre, trained.postprocessor, cfg.env, list(range(first_validation, first_validation + cfg.n_validation)),
        progress=False, record_states=True,
    )  # fmt: skip
    out = {
        "starts": np.array([starts[0], starts[-1]]),
        "failed": np.array([not r.success for r in results]),
        "validation_success": np.array([r.success for r in validation]),
    }
    for horizon in cfg.horizons:
        u_heldout = policy.imagined_uncertainty(heldout, horizon=horizon)
        reference = interpolate_quantile(heldout_quantiles(u_heldout), policy.config.heldout_quantile)
        out[f"threshold_T{horizon}"] = np.array(float(policy.config.failure_factor * reference))
        out[f"test_T{horizon}"] = padded([uncertainty_trace(policy, r, horizon) for r in results])
        out[f"validation_T{horizon}"] = padded([uncertainty_trace(policy, r, horizon) for r in validation])
    return out


def padded(traces: list[np.ndarray]) -> np.ndarray:
    """Episodes of different lengths as one (episodes, longest) array, NaN past each episode's end."""
    out = np.full((len(traces), max(len(u) for u in traces)), np.nan, dtype=np.float32)
    for i, u in enumerate(traces):
        out[i, : len(u)] = u
    return out


def unpadded(array: np.ndarray) -> list[np.ndarray]:
    return [row[~np.isnan(row)].astype(float) for row in array]


def analyze_seed(cfg: Fig5BConfig, k: int, traces: dict) -> dict:
    """Every rule's scores per T, from the stored traces of seed k (no simulation)."""
    failed = [bool(f) for f in traces["failed"]]
    ok = np.asarray(traces["validation_success"], dtype=bool)
    per_t = {}
    for horizon in cfg.horizons:
        tests = unpadded(traces[f"test_T{horizon}"])
        validation = unpadded(traces[f"validation_T{horizon}"])
        threshold = float(traces[f"threshold_T{horizon}"])
        conformal = conformal_threshold(
            [u.max() for u, s in zip(validation, ok, strict=True) if s], cfg.false_stop_rate
        )
        scale = step_scale(validation)
        z_tests = [normalize_by_step(u, scale) for u in tests]
        z_validation = [normalize_by_step(u, scale) for u, s in zip(validation, ok, strict=True) if s]
        normalized = conformal_threshold([z.max() for z in z_validation], cfg.false_stop_rate)
        learned = {
            name: learned_rule(validation, ~ok, tests, failed, columns)
            for name, columns in (("learned", None), ("learned_step_only", ("step",)))
        }
        per_t[str(horizon)] = {
            "threshold": threshold,
            **prediction_scores([first_crossing(u, threshold) for u in tests], failed),
            "auroc_max_u": auroc([float(u.max()) for u in tests], failed),
            "auroc_max_normalized_u": auroc([float(z.max()) for z in z_tests], failed),
            "best_f1_max_u": float(best_f1([float(u.max()) for u in tests], failed)),
            "conformal": {
                "threshold": conformal,
                "validation_successes": int(ok.sum()),
                **prediction_scores([first_crossing(u, conformal) for u in tests], failed),
            },
            "conformal_normalized": {
                "threshold": normalized,
                "validation_successes": int(ok.sum()),
                **prediction_scores([first_crossing(z, normalized) for z in z_tests], failed),
            },
            **learned,
        }
    starts = [int(v) for v in traces["starts"]]
    return {"seed": k, "starts": starts, "failure_rate": float(np.mean(failed)), "T": per_t}


def learned_rule(validation, validation_failed, tests, failed, columns=None) -> dict:
    """Fit the failure model on the validation traces, choose its alarm level on them, score the test traces."""
    n_ok = int((~np.asarray(validation_failed, dtype=bool)).sum())
    if n_ok in (0, len(validation)):  # one outcome only: nothing to fit, the rule never alarms
        return {"model": None, "threshold": float("nan"), "validation_successes": n_ok,
                **prediction_scores([None] * len(tests), failed)}  # fmt: skip
    kwargs = {} if columns is None else {"columns": tuple(columns)}
    model = fit_failure_model(validation, [bool(f) for f in validation_failed], **kwargs)
    level = best_alarm_threshold([failure_logits(model, u) for u in validation], validation_failed)
    return {
        "model": model,
        "threshold": level,
        "validation_successes": n_ok,
        **prediction_scores([first_crossing(failure_logits(model, u), level) for u in tests], failed),
    }


def plot(seeds: list[dict], horizons: list[int], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.8))
    twin = ax.twinx()
    for rule, style in (("calibrated", "-"), ("conformal", "--"), ("learned", "-.")):
        rows = [
            [s["T"][str(t)] if rule == "calibrated" else s["T"][str(t)][rule] for t in horizons]
            for s in seeds
        ]
        # Per horizon over seeds; a horizon where no seed predicted a failure has no step (NaN, not plotted).
        columns = list(zip(*rows, strict=True))
        f1 = [[r["f1"] for r in column] for column in columns]
        steps = [[r["mean_step_to_predict"] for r in column] for column in columns]
        ax.errorbar(horizons, [defined_mean(c) for c in f1], yerr=[defined_std(c) for c in f1], color="tab:blue",
                    marker="o", linestyle=style, capsize=2, label=f"F1, {rule} threshold")  # fmt: skip
        twin.errorbar(horizons, [defined_mean(c) for c in steps], yerr=[defined_std(c) for c in steps],
                      color="tab:red", marker="s", linestyle=style, capsize=2,
                      label=f"steps, {rule} threshold")  # fmt: skip
    ax.set_xlabel("imagined steps T")
    ax.set_ylabel("F1 of failure prediction", color="tab:blue")
    ax.set_ylim(0, 1)
    twin.set_ylabel("mean step at which failures are predicted", color="tab:red")
    lines = ax.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
    ax.legend(lines, [h.get_label() for h in lines], fontsize=7, loc="lower right")
    ax.set_title(f"Fig. 5B: failure prediction vs T ({len(seeds)} seeds)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_fig5b(cfg: Fig5BConfig) -> list[dict]:
    """Per seed: simulate once (the traces are kept; a seed with a traces file is not simulated again), then
    score every rule from the traces; write results.md and fig5b.png."""
    cfg.output_dir.mkdir(parents=True, exist_ok=True)
    seeds = []
    for k in tqdm(range(cfg.n_seeds), desc="Fig. 5B seeds"):
        path = cfg.output_dir / f"traces_seed{k}.npz"
        if not path.exists():
            traces = rollout_traces(cfg, k)
            tmp = path.with_name(path.stem + ".tmp.npz")
            np.savez_compressed(tmp, **traces)
            tmp.replace(path)
        with np.load(path) as stored:
            result = analyze_seed(cfg, k, dict(stored))
        (cfg.output_dir / f"seed{k}.json").write_text(json.dumps(result, indent=2))
        seeds.append(result)
    lines = [
        "| T | precision | recall | F1 (95% t-CI) | always-fail F1 | best F1, threshold chosen on the test episodes "
        "| mean step to predict | AUROC max-u | AUROC max normalized u |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for t in cfg.horizons:
        rows = [s["T"][str(t)] for s in seeds]
        f1 = [r["f1"] for r in rows]
        mean_f1, _ = mean_and_se(f1)
        low, high = t_interval(f1)
        lines.append(
            f"| {t} | {defined_mean([r['precision'] for r in rows]):.2f} | {defined_mean([r['recall'] for r in rows]):.2f}"
            f" | {mean_f1:.2f} ({low:.2f}..{high:.2f}) | {defined_mean([r['always_fail_f1'] for r in rows]):.2f}"
            f" | {defined_mean([r['best_f1_max_u'] for r in rows]):.2f}"
            f" | {defined_mean([r['mean_step_to_predict'] for r in rows]):.1f}"
            f" | {defined_mean([r['auroc_max_u'] for r in rows]):.2f}"
            f" | {defined_mean([r['auroc_max_normalized_u'] for r in rows]):.2f} |"
        )
    titles = {
        "conformal": "Conformal threshold on u",
        "conformal_normalized": "Conformal threshold on u_t / (median u at step t over validation episodes)",
    }
    titles["learned"] = (
        "Learned predictor: logistic regression on (log u_t, running max, running mean, step), fitted on the "
        "validation episodes, alarm level with the best validation F1"
    )
    titles["learned_step_only"] = (
        "Its control: the same fit on the step alone (alarms when an episode runs long)"
    )
    for rule, title in titles.items():
        rate = f" (at most {cfg.false_stop_rate:g} of successful validation episodes stopped)"
        lines += [
            "",
            f"{title}{rate if rule.startswith('conformal') else ''}:",
            "",
            "| T | precision | recall | F1 (95% t-CI) | mean step to predict | false stops on test successes |",
            "|---|---|---|---|---|---|",
            *[conformal_row(t, [s["T"][str(t)][rule] for s in seeds]) for t in cfg.horizons],
        ]
    command = made_by()
    md = (
        "\n".join(lines)
        + f"\n\n{len(seeds)} seeds x {cfg.n_test} own test starts, BC acting. Made by: `{command}`\n"
    )
    (cfg.output_dir / "results.md").write_text(md)
    plot(seeds, cfg.horizons, cfg.output_dir / "fig5b.png")
    print(md)
    return seeds


def conformal_row(t: int, rows: list[dict]) -> str:
    f1 = [r["f1"] for r in rows]
    low, high = t_interval(f1)
    false_stops = [
        (r["precision_den"] - r["tp"]) / r["successes"] if r["successes"] else float("nan") for r in rows
    ]
    return (
        f"| {t} | {defined_mean([r['precision'] for r in rows]):.2f} | {defined_mean([r['recall'] for r in rows]):.2f}"
        f" | {defined_mean(f1):.2f} ({low:.2f}..{high:.2f}) | {defined_mean([r['mean_step_to_predict'] for r in rows]):.1f}"
        f" | {defined_mean(false_stops):.2f} |"
    )
