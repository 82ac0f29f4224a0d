"""Report a demonstrations experiment: summary statistics, the Markdown tables, the Fig. 5C bars and where
the robot asked."""

import json
import os
from pathlib import Path

import numpy as np

from lerobot_safari.experiments.demos.config import (
    METHODS,
    NOISE_FLOOR,
    ExperimentConfig,
    requested_gammas,
    seed_runs,
    table2_run,
)
from lerobot_safari.experiments.stats import mean_and_se, paired_summary, t_interval


def win_share(a: list[float], b: list[float]) -> float:
    """The paper's Table I entry: % of experiments in which a solved more test instances than b."""
    return 100.0 * float(np.mean(np.asarray(a) > np.asarray(b)))


def seed_by_seed(solved_a, solved_b, success_a, success_b) -> dict:
    """a against b on the same seeds: % of seeds in which a solved more test instances (the paper's Table I
    entry) and fewer (ties count for neither), and the paired difference a - b in points."""
    return {
        "wins_pct": win_share(solved_a, solved_b),
        "losses_pct": win_share(solved_b, solved_a),
        **paired_summary(success_a, success_b),
    }


def comparison_rows(comparisons: dict) -> list[str]:
    """Markdown rows of `seed_by_seed` results: name | wins | losses | difference ± SE | 95% CI."""
    return [
        f"| {n} | {c['wins_pct']:.0f} % | {c['losses_pct']:.0f} % | {c['mean_diff']:+.1f} ± {c['se']:.1f} | "
        f"{c['ci95_low']:+.1f} .. {c['ci95_high']:+.1f} |"
        for n, c in comparisons.items()
    ]


def summarize(cfg: ExperimentConfig, seeds: list[dict]) -> dict:
    names = [name for name, _, _ in seed_runs(cfg)]
    solved = {n: [s["methods"][n]["solved"] for s in seeds] for n in names}
    success = {n: [100 * s["methods"][n]["success"] for s in seeds] for n in names}
    per_method = {}
    for n in names:
        mean, se = mean_and_se(success[n])
        low, high = t_interval(success[n]) if len(seeds) > 1 else (float("nan"), float("nan"))
        frames = [s["methods"][n]["expert_frames"] for s in seeds]
        spent = [s["methods"][n].get("expert_frames_spent", s["methods"][n]["expert_frames"]) for s in seeds]
        steps = [q for s in seeds for q in s["methods"][n].get("query_steps", [])]
        per_method[n] = {
            "success_mean": mean, "success_se": se, "ci95": [low, high],
            "expert_frames_mean": float(np.mean(frames)), "expert_frames_spent_mean": float(np.mean(spent)),
            "tries_mean": float(np.mean([s["methods"][n]["tries"] for s in seeds])),
            "query_at_step0": share_at_step0(steps),
            "query_step_median": float(np.median(steps)) if steps else None,
        }  # fmt: skip
    # Table I: AL against each baseline; Fig. 5A: each share of robot-requested demos against all-passive.
    comparisons, vs_passive = {}, {}
    if cfg.experiment == "table1" and "al" in names:
        for n in names:
            if n != "al":
                comparisons[n] = seed_by_seed(solved["al"], solved[n], success["al"], success[n])
    if cfg.experiment == "fig5a" and names and len(seeds) > 1:
        base = names[0]
        for n in names[1:]:
            vs_passive[n] = seed_by_seed(solved[n], solved[base], success[n], success[base])
    gate_vs = {}
    if cfg.experiment == "table2" and len(seeds) > 1:
        for a, b in table2_pairs(cfg):
            gate_vs[f"{a} − {b}"] = seed_by_seed(solved[a], solved[b], success[a], success[b])
    # The same demos trained twice: what a paired difference and a share of seeds won look like from noise alone.
    a, b = NOISE_FLOOR
    floor = seed_by_seed(solved[a], solved[b], success[a], success[b]) if {a, b} <= set(names) else None
    if floor is not None and "al" in names:
        # The baseline's two trainings averaged: half its training noise's variance in every pair.
        def both(per_method: dict) -> np.ndarray:
            return (np.asarray(per_method[a]) + np.asarray(per_method[b])) / 2

        comparisons[f"{b}, both trainings"] = seed_by_seed(
            solved["al"], both(solved), success["al"], both(success)
        )
    return {
        "n_seeds": len(seeds), "methods": per_method, "al_vs": comparisons, "vs_gamma_0": vs_passive,
        "gate_vs": gate_vs, "noise_floor": floor,
    }  # fmt: skip


def table2_pairs(cfg: ExperimentConfig) -> list[tuple[str, str]]:
    """(gate run, control run): each uncertainty-gated method against every other method and PL at the same
    share of the N demos."""
    gated = [m for m in cfg.methods if METHODS[m][1].get("gate") == "uncertainty"]
    controls = [m for m in cfg.methods if m not in gated] + ["pl"]
    return [
        (table2_run(gate, g), table2_run(control, g))
        for gate in gated
        for control in controls
        for g in requested_gammas(cfg)
    ]


def share_at_step0(steps: list[int]) -> float | None:
    return float(np.mean(np.asarray(steps) == 0)) if steps else None


def markdown(cfg: ExperimentConfig, summary: dict, seeds: list[dict]) -> str:
    shared = {
        "table1": f"{cfg.initial_demos} shared passive",
        "fig5a": "gamma_g: (1 - g) N passive, g N asked for by SAFARI's gate",
        "table2": "<method>_gamma_g: (1 - g) N passive, g N collected by the method",
    }[cfg.experiment]
    lines = [
        f"{cfg.env.type}: N = {cfg.n_demos} demos per method ({shared}), "
        f"{summary['n_seeds']} experiment seeds x {cfg.n_test} own test starts (perturb_steps = "
        f"{cfg.env.perturb_steps}), BC head acting. Success in %, mean ± SE over seeds, t-based 95% CI.",
        "",
        "| method | success | 95% CI | expert frames in the demos / spent (failed takeovers incl.) | episodes "
        "/ seed | queries at step 0 | median query step |",
        "|---|---|---|---|---|---|---|",
    ]
    for n, m in summary["methods"].items():
        step0 = "–" if m["query_at_step0"] is None else f"{100 * m['query_at_step0']:.0f} %"
        median = "–" if m["query_step_median"] is None else f"{m['query_step_median']:.0f}"
        lines.append(
            f"| {n} | {m['success_mean']:.1f} ± {m['success_se']:.1f} | {m['ci95'][0]:.1f} .. {m['ci95'][1]:.1f} | "
            f"{m['expert_frames_mean']:.0f} / {m['expert_frames_spent_mean']:.0f} | {m['tries_mean']:.1f} | {step0} | "
            f"{median} |"
        )
    if summary["al_vs"]:
        lines += [
            "",
            "Table I format: % of seeds in which AL solved more test instances than the baseline (ties count for "
            "neither), and the paired difference AL − baseline in points.",
            "",
            "| AL vs | AL wins | AL loses | AL − baseline (± SE) | 95% CI |",
            "|---|---|---|---|---|",
            *comparison_rows(summary["al_vs"]),
        ]
    if summary.get("vs_gamma_0"):
        lines += [
            "",
            "Each share of robot-requested demos against all-passive demos (gamma = 0), paired by seed: % of seeds "
            "in which it solved more test instances, and the difference in points.",
            "",
            "| run vs gamma_0 | wins | losses | difference (± SE) | 95% CI |",
            "|---|---|---|---|---|",
            *comparison_rows(summary["vs_gamma_0"]),
        ]
    if cfg.experiment == "table2":
        lines += ["", *table2_markdown(cfg, summary)]
    if summary.get("noise_floor"):
        a, b = NOISE_FLOOR
        lines += [
            "",
            f"Noise floor: {a} ({b}'s demos, its final policy trained from another seed) against {b}.",
            "",
            f"| {a} vs {b} | wins | losses | difference (± SE) | 95% CI |",
            "|---|---|---|---|---|",
            *comparison_rows({a: summary["noise_floor"]}),
        ]
    if summary.get("excluded_seeds"):
        lines += ["", f"Excluded (a method could not collect its N demos): {summary['excluded_seeds']}"]
    walls = [s["wall_s"] for s in seeds]
    split = {
        key: np.mean([sum(m["timings"][key] for m in s["methods"].values()) for s in seeds])
        for key in ("record_s", "gate_train_s", "active_episodes_s", "final_train_s", "test_s")
    }
    lines += [
        "",
        f"Wall time per seed (all methods, one process, one thread): median {np.median(walls):.0f} s; mean split: "
        + ", ".join(f"{k[:-2]} {v:.0f} s" for k, v in split.items())
        + " (active episodes = simulation + uncertainty).",
    ]
    if cfg.abandoned:
        lines += ["", *abandoned_markdown(cfg.abandoned, cfg.results_dir)]
    return "\n".join(lines)


def abandoned_runs(folder: Path) -> list[tuple[int, str, dict]]:
    """(seed, run, result) for every run stored in an earlier attempt's folder: seed files (`seed_NNN.json`,
    all its runs) and single runs kept from an unfinished seed (`seed_NNN_<run>.json`)."""
    runs = []
    for path in sorted(Path(folder).glob("seed_*.json")):
        data = json.loads(path.read_text())
        _, seed, *run = path.stem.split("_", 2)
        stored = data["methods"] if "methods" in data else {run[0]: data}
        runs += [(int(seed), name, result) for name, result in stored.items()]
    return runs


def abandoned_markdown(folders: list[Path], results_dir: Path) -> list[str]:
    """The earlier attempts abandoned on test seeds, beside the table: each stored run as it came out."""
    lines = [
        "Earlier attempts abandoned on test seeds, reported beside this table and not part of it: every run "
        "stored in their folders, with the uncertainty gate's threshold it ran with (– for a run without that gate).",
        "",
        "| attempt | seed | run | method | u_thr | solved | tries | failed takeovers |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for folder in folders:
        link = f"[{Path(folder).name}]({Path(os.path.relpath(folder, results_dir)).as_posix()}/)"
        for seed, name, r in abandoned_runs(folder):
            # The run's own stored settings, so a method renamed or dropped since still reports.
            uncertainty_gate = r["settings"]["method"][1].get("gate") == "uncertainty"
            u_thr = r["settings"]["policy"]["u_thr"] if uncertainty_gate else "–"
            failed = r.get("failed_takeovers", "–")
            lines.append(
                f"| {link} | {seed} | {name} | {r['method']} | {u_thr} | {r['solved']} / {r['n_test']} | {r['tries']} "
                f"| {failed} |"
            )
    return lines


def table2_markdown(cfg: ExperimentConfig, summary: dict) -> list[str]:
    """Table II: success per method (rows) and share gamma (columns), then each gate against each control."""
    gammas = [0.0, *requested_gammas(cfg)]
    lines = [
        "Table II: success in % (95 % t-CI) per method and share gamma of the N demos the method collected; at "
        "gamma = 0 every method is PL (N passive demos), and PL stays N passive demos at every gamma.",
        "",
        "| method | " + " | ".join(f"gamma {g:g}" for g in gammas) + " |",
        "|---|" + "---|" * len(gammas),
    ]
    for method in ["pl", *cfg.methods]:
        cells = []
        for g in gammas:
            m = summary["methods"][table2_run(method, g)]
            cells.append(f"{m['success_mean']:.1f} ({m['ci95'][0]:.1f} .. {m['ci95'][1]:.1f})")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    if summary.get("gate_vs"):
        lines += [
            "",
            "Each gate against each control at the same share, paired by seed: % of seeds in which the gate solved "
            "more test instances (ties count for neither), and gate − control in points.",
            "",
            "| gate − control | gate wins | gate loses | difference (± SE) | 95% CI |",
            "|---|---|---|---|---|",
            *comparison_rows(summary["gate_vs"]),
        ]
    return lines


def plot(cfg: ExperimentConfig, summary: dict, seeds: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary["methods"])
    means = [summary["methods"][n]["success_mean"] / 100 for n in names]
    lows = [summary["methods"][n]["ci95"][0] / 100 for n in names]
    highs = [summary["methods"][n]["ci95"][1] / 100 for n in names]
    err = np.nan_to_num(np.array([np.subtract(means, lows), np.subtract(highs, means)]))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    if cfg.experiment == "table2":
        gammas = [0.0, *requested_gammas(cfg)]
        for i, method in enumerate(cfg.methods):
            idx = [names.index(table2_run(method, g)) for g in gammas]
            ax.errorbar(
                np.array(gammas) + 0.01 * (i - len(cfg.methods) / 2), [means[j] for j in idx],
                yerr=err[:, idx], marker="o", capsize=3, label=method,
            )  # fmt: skip
        ax.axhline(means[names.index("gamma_0")], color="gray", ls="--", lw=1, label="pl")
        ax.legend(fontsize=7)
        ax.set_xlabel("γ (share of the N demos the method collected)")
        ax.set_ylabel("test instances solved (fraction)")
    elif cfg.experiment == "fig5a":
        gammas = [seeds[0]["methods"][n]["gamma"] for n in names]
        ax.errorbar(gammas, means, yerr=err, marker="o", capsize=3)
        ax.set_xlabel("γ (share of the N demos asked for by the robot)")
        ax.set_ylabel("test instances solved (fraction)")
    else:
        ax.bar(names, means, yerr=err, capsize=3, color="tab:blue")
        ax.set_ylabel("normalized test instances solved")
        plt.setp(ax.get_xticklabels(), rotation=35, ha="right")  # ten method names stay readable
    ax.set_title(
        f"{cfg.env.type}: N = {cfg.n_demos}, {len(seeds)} seeds x {cfg.n_test} tests (95% t-CI)", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_query_steps(seeds: list[dict], names: list[str], path: Path, horizon: int) -> None:
    """Where in the episode each gated method asked for help (all seeds pooled)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gated = [n for n in names if any(s["methods"][n].get("query_steps") for s in seeds)]
    if not gated:
        return
    fig, axes = plt.subplots(len(gated), 1, figsize=(6, 1.3 * len(gated) + 0.7), sharex=True, squeeze=False)
    bins = np.arange(0, horizon + 2) - 0.5
    for ax, n in zip(axes[:, 0], gated, strict=True):
        ax.hist(
            [q for s in seeds for q in s["methods"][n].get("query_steps", [])], bins=bins, color="tab:orange"
        )
        ax.set_ylabel(n, rotation=0, ha="right", fontsize=8)
    axes[-1, 0].set_xlabel("step at which the robot asked for help (the expert took over)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
