"""Two demonstrations experiments paired seed by seed (e.g. Table II's gate against its ZERO control)."""

import json
from pathlib import Path

from lerobot_safari.experiments.demos.report import seed_by_seed
from lerobot_safari.experiments.headline import seed_files


def compare_experiments(a_dir: Path, b_dir: Path, pairs: list[tuple[str, str]] | None = None) -> dict:
    """Two experiments on the same seeds (e.g. Table II with SAFARI's gate and with ZERO), run by run: for
    every run name both hold (or each (a run, b run) of `pairs`, named "a_run vs b_run"), on the seeds both
    finished, the paired difference a - b in points and the share of seeds in which a solved more test
    instances. The seeds must have the same test starts."""
    a = {p.name: json.loads(p.read_text()) for p in sorted(Path(a_dir).glob("seed_*.json"))}
    b = {p.name: json.loads(p.read_text()) for p in sorted(Path(b_dir).glob("seed_*.json"))}
    shared = sorted(set(a) & set(b))
    for name in shared:
        if a[name]["test_seeds"] != b[name]["test_seeds"]:
            raise ValueError(
                f"{name}: test starts {a[name]['test_seeds']} vs {b[name]['test_seeds']}: not paired"
            )
    if pairs is None:
        common = {r for n in shared for r in a[n]["methods"]} & {r for n in shared for r in b[n]["methods"]}
        pairs = [(r, r) for r in sorted(common)]
    out = {}
    for run_a, run_b in pairs:
        seeds = [n for n in shared if run_a in a[n]["methods"] and run_b in b[n]["methods"]]
        if not seeds:
            raise ValueError(f"no seed of {a_dir} has run {run_a!r} where {b_dir} has run {run_b!r}")
        sa = [a[n]["methods"][run_a]["solved"] for n in seeds]
        sb = [b[n]["methods"][run_b]["solved"] for n in seeds]
        pa = [100 * a[n]["methods"][run_a]["success"] for n in seeds]
        pb = [100 * b[n]["methods"][run_b]["success"] for n in seeds]
        name = run_a if run_a == run_b else f"{run_a} vs {run_b}"
        out[name] = {"seeds": seeds, "solved_a": sa, "solved_b": sb, **seed_by_seed(sa, sb, pa, pb)}
    return out


def tuning_choice(folders: list[Path], runs: list[str], n_seeds: int, margin: float) -> dict:
    """A setting chosen among tuning candidates (one results folder each, nearest the config first) by a rule
    fixed before they ran: the highest mean over the seeds of the mean success of `runs` wins, and within
    `margin` points of the best the candidate listed first. A candidate short of `n_seeds` seeds or of a run is
    not chosen (its mean is None). Per candidate and seed: 100 x success of each run it holds (a run that
    stopped short of its demos counts as run)."""
    found, means = {}, {}
    for folder in folders:
        found[Path(folder).name] = per_seed = {
            s["seed"]: {r: 100 * m["success"] for r, m in s["methods"].items()}
            for s in seed_files(Path(folder))
        }
        complete = len(per_seed) >= n_seeds and all(set(runs) <= set(r) for r in per_seed.values())
        means[Path(folder).name] = (
            sum(sum(r[x] for x in runs) / len(runs) for r in per_seed.values()) / len(per_seed)
            if complete
            else None
        )
    ranked = [m for m in means.values() if m is not None]
    chosen = next((n for n, m in means.items() if m is not None and m >= max(ranked) - margin), None)
    return {"chosen": chosen, "rule_means": means, "seeds": found}
