"""The headline results across tasks, computed from the stored per-seed results (never typed by hand).

`headline_markdown()` is the table the README shows between its `headline` markers; `results_index()` is
`docs/results/README.md`, the index of every study. `python scripts/results_index.py` rewrites both; a test
checks that both equal what this module computes from `docs/results/` now.

Every seed is counted as run: a method's run that ended incomplete (its gate stopped asking before its demo
budget was spent) stays in the headline row with the success it reached; the row without such seeds is a
labelled sensitivity row below it.
"""

import json
from pathlib import Path

import numpy as np

from lerobot_safari.experiments.stats import auroc, paired_summary, t_interval  # noqa: F401

RESULTS = Path("docs/results")
HEADLINE_START, HEADLINE_END = "<!-- headline:start -->", "<!-- headline:end -->"
QUICKSTART_START, QUICKSTART_END = "<!-- quickstart:start -->", "<!-- quickstart:end -->"
TASK_NAMES = {
    "safari_fetch_pick_place": "pick-place",
    "safari_fetch_stack": "2-cube stack",
    "safari_sawyer_nut_peg": "nut-peg",
    "safari_sawyer_push_vision": "push, 32x32 camera",
}


def seed_files(folder: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(folder.glob("seed*.json"))]


def paired_points(a_seeds: list[dict], b_seeds: list[dict], a: str, b: str, keep_incomplete: bool = True):
    """Per seed (paired by seed number): 100 x success of method a and of method b, where both were run."""
    b_by_seed = {s["seed"]: s for s in b_seeds}
    xs, ys, incomplete = [], [], 0
    for s in a_seeds:
        other = b_by_seed.get(s["seed"])
        if other is None or a not in s["methods"] or b not in other["methods"]:
            continue
        ma, mb = s["methods"][a], other["methods"][b]
        if not keep_incomplete and ("incomplete" in ma or "incomplete" in mb):
            continue
        incomplete += int("incomplete" in ma or "incomplete" in mb)
        xs.append(100 * ma["success"])
        ys.append(100 * mb["success"])
    return xs, ys, incomplete


def signed(x: float) -> str:
    return f"{x:+.1f}"


def repo_path(source: Path) -> str:
    """A stored result's path from the repository root (docs/results/...), whatever root it was read from."""
    parts = source.parts
    return Path(*parts[parts.index("docs") :]).as_posix() if "docs" in parts else source.as_posix()


def link_text(source: Path) -> str:
    """A stored result's path below docs/results, without its file name for a results.md."""
    parts = source.parts[source.parts.index("results") + 1 :] if "results" in source.parts else source.parts
    rel = Path(*parts)
    return (rel.parent if rel.name == "results.md" else rel).as_posix()


def paired_row(label: str, task: str, xs, ys, source: Path, note: str = "") -> str:
    p = paired_summary(xs, ys)
    value = f"{signed(p['mean_diff'])} ({signed(p['ci95_low'])} .. {signed(p['ci95_high'])})"
    return (
        f"| {label} | {task} | {p['n']} | {value} | {p['wins']} / {p['ties']} / {p['losses']} | "
        f"[{link_text(source)}]({repo_path(source)}){note} |"
    )


def table1_rows(baseline: str, label: str, root: Path) -> list[str]:
    rows = []
    for task in ("safari_fetch_pick_place", "safari_fetch_stack", "safari_sawyer_nut_peg"):
        folder = root / "table1" / task
        seeds = seed_files(folder)
        xs, ys, incomplete = paired_points(seeds, seeds, "al", baseline)
        rows.append(paired_row(label, TASK_NAMES[task], xs, ys, folder / "results.md"))
        if incomplete:
            xs, ys, _ = paired_points(seeds, seeds, "al", baseline, keep_incomplete=False)
            note = f" (sensitivity: without the {incomplete} seed(s) whose AL run ended incomplete)"
            rows.append(paired_row(label, TASK_NAMES[task], xs, ys, folder / "results.md", note))
    return rows


def headline_markdown(root: Path = RESULTS) -> str:
    """The README's headline table, from the stored results under `root`."""
    head = [
        "AL: demos the robot asked for (its uncertainty gate); PL: passive demos; ZERO: full expert demos from the same",
        "perturbed starts; equal demo counts; γ: the share asked for. Hybrid: eq. (1) against BC, same networks. DAgger: a",
        "LeRobot ACT fine-tuned on the expert's takeovers when SAFARI asked, against the same expert frames spent otherwise.",
        "Success in points, paired by seed; the AL rows use the paper's gate unless they name another; AL (restart):"
        " when it asks, the expert demonstrates the episode from its start.",
        "",
        "| result | task | seeds | difference in points (95% t-CI) | wins / ties / losses | stored results |",
        "|---|---|---|---|---|---|",
    ]
    rows = table1_rows("pl", "AL − PL", root) + table2_rows("pl", "PL", root)
    rows += table1_rows("zero", "AL − ZERO", root)
    nut = root / "table1" / "safari_sawyer_nut_peg"  # the gate judged against the policy's own u per step
    nut_seeds = seed_files(nut)
    if nut_seeds and all("al_restart_policy_step" in s["methods"] for s in nut_seeds):
        xs, ys, _ = paired_points(nut_seeds, nut_seeds, "al_restart_policy_step", "zero")
        rows.append(paired_row("AL (restart, u per step vs the policy's own) − ZERO", TASK_NAMES[nut.name], xs, ys,
                               nut / "policy_step_reference.md"))  # fmt: skip
    rows += table2_rows("zero", "ZERO", root)
    for task in ("safari_fetch_pick_place", "safari_fetch_stack", "safari_sawyer_nut_peg"):
        folder = root / "table3" / task / "test"
        seeds = seed_files(folder)
        hybrid = next(m for m in seeds[0]["methods"] if m != "bc")
        xs, ys, _ = paired_points(seeds, seeds, hybrid, "bc")
        rows.append(paired_row("hybrid − BC", TASK_NAMES[task], xs, ys,
                               folder / "results.md"))  # fmt: skip
    rows += dagger_rows(root)
    lines = head + rows + ["", failure_prediction_line(root), *judge_lines(root), speed_line(root)]
    return "\n".join(lines)


# The uncertainty-gated methods of Table II by their README names: the paper's takeovers, and the expert
# demonstrating the episode from its start when the gate fires.
GATE_LABELS = {"al": "AL", "al_restart": "AL (restart)"}


def table2_rows(baseline: str, name: str, root: Path) -> list[str]:
    """Table II (push from the camera): each gate at gamma 0.5 and 0.8 against `baseline` ("pl" or "zero", shown
    as `name`) at the same gamma (PL: gamma 0), paired by seed. From the full-power table (table2/full_power/:
    every method, one folder; both gates) once its command has written results.md; until then from the 5-seed
    table (one gate, the method its gamma runs were made with) and its ZERO control."""
    full = root / "table2" / "full_power"
    push = root / "table2" / "safari_sawyer_push_vision"
    control = "gamma_0" if baseline == "pl" else baseline + "_gamma_{}"  # {}: gamma
    if (full / "results.md").exists():
        a = b = seed_files(full)
        source = full / "results.md"
        pairs = [(gate, gate + "_gamma_{}", control) for gate in GATE_LABELS]
    else:
        a = seed_files(push)
        b = a if baseline == "pl" else seed_files(root / "table2" / "zero_control")
        source = push / "results.md" if baseline == "pl" else root / "table2" / "gate_vs_zero.md"
        pairs = [
            (
                a[0]["methods"]["gamma_0.5"]["method"],
                "gamma_{}",
                "gamma_0" if baseline == "pl" else "gamma_{}",
            )
        ]
    rows = []
    for gate, run, other in pairs:
        for gamma in ("0.5", "0.8"):
            xs, ys, short = paired_points(a, b, run.format(gamma), other.format(gamma))
            note = f" (counted as run: {short} seed(s) with a run that ended incomplete)" if short else ""
            label = f"{GATE_LABELS[gate]} − {name}, γ = {gamma}"
            rows.append(paired_row(label, TASK_NAMES[push.name], xs, ys, source, note))
    return rows


def dagger_rows(root: Path) -> list[str]:
    """Robot-gated DAgger for a LeRobot ACT (docs/results/judge/dagger/<task>/): the ACT fine-tuned on the
    judge's takeovers against each other arm, at equal expert frames, paired by seed; a folder
    <task>_<gate_threshold> holds an earlier test attempt with that query threshold rule. A run still in progress
    (seed files, no report yet) is not shown until its command has written results.md."""
    rows = []
    folders = sorted(f for f in (root / "judge" / "dagger").glob("*") if (f / "results.md").exists())
    for task, folder in [(t, f) for t in TASK_NAMES for f in folders if f.name.startswith(t)]:
        rule = folder.name.removeprefix(task).removeprefix("_")
        seeds = [s for s in seed_files(folder) if "judge" in s["arms"]]
        if rule:
            seeds = [s for s in seeds if s["arms"]["judge"].get("gate_threshold") == rule]
        short = sum(bool(s["arms"]["judge"].get("incomplete")) for s in seeds)
        note = (
            f" (counted as run: {short} seed(s) whose judge fell short of the frame budget)" if short else ""
        )
        for other, name in (("random", "random takeovers"), ("zero", "ZERO"), ("pl", "PL")):
            pairs = [(100 * s["arms"]["judge"]["success"], 100 * s["arms"][other]["success"])
                     for s in seeds if other in s["arms"]]  # fmt: skip
            if pairs:
                xs, ys = zip(*pairs, strict=True)
                label = f"ACT + judge-gated DAgger{f' (earlier test attempt: `{rule}`)' if rule else ''} − ACT + {name}"
                rows.append(paired_row(label, TASK_NAMES[task], xs, ys, folder / "results.md", note))
    return rows


def failure_prediction_line(root: Path) -> str:
    """Fig. 5B at T = 5: AUROC of episode-max u for failure, and the conformal stop's recall and false stops."""
    folder = root / "fig5b"
    seeds = [s["T"]["5"] for s in seed_files(folder)]
    auc = [s["auroc_max_u"] for s in seeds]
    conformal = [s["conformal"] for s in seeds]
    recall = [c["recall"] for c in conformal]
    false_stops = [(c["precision_den"] - c["tp"]) / c["successes"] for c in conformal]

    def mean_ci(x) -> str:
        low, high = t_interval(x)
        return f"{np.mean(x):.2f} ({low:.2f} .. {high:.2f})"

    return (
        f"Failure prediction (pick-place, T = 5, {len(seeds)} seeds, [fig5b]({repo_path(folder / 'results.md')})): "
        f"AUROC of episode-max u {mean_ci(auc)}; the conformal stop (≤ 10 % of validation successes) stops "
        f"{mean_ci(recall)} of the failures and {mean_ci(false_stops)} of the test successes."
    )


def judge_lines(root: Path) -> list[str]:
    """The judge of a LeRobot ACT (docs/results/judge/<task>/): the actors' success, and per score its AUROC
    over the first 20 steps (matched horizon) and the conformal stop's in-time warnings and false stops."""
    lines = []
    for task in TASK_NAMES:
        folder = root / "judge" / task
        seeds = seed_files(folder)
        if not seeds:
            continue

        def mean_ci(x, scale: float = 1.0, digits: int = 2) -> str:
            x = [scale * v for v in x if v == v]
            low, high = t_interval(x)
            return f"{np.mean(x):.{digits}f} ({low:.{digits}f} .. {high:.{digits}f})"

        actor = [s["actors"]["actor"] for s in seeds]
        bc = [s["actors"]["bc"] for s in seeds]
        parts = []
        for score, name in (("u_bc", "u"), ("u_intent", "u along ACT's own chunk"), ("knn", "kNN distance")):
            entries = [a["scores"][score] for a in actor]
            parts.append(
                f"{name}: AUROC over the first 20 steps {mean_ci([e['auroc_first_20'] for e in entries])}, "
                f"in-time warnings {mean_ci([e['stop']['in_time'] for e in entries])}, false stops "
                f"{mean_ci([e['stop']['false_stops'] for e in entries])}"
            )
        lines.append(
            f"SAFARI judging a LeRobot ACT ({TASK_NAMES[task]}, {len(seeds)} seeds, "
            f"[judge/{task}]({repo_path(folder / 'results.md')})): ACT solves "
            f"{mean_ci([a['success'] for a in actor], 100, 1)} %, SAFARI's BC head on the same demos "
            f"{mean_ci([b['success'] for b in bc], 100, 1)} %; " + "; ".join(parts) + "."
        )
    return lines


def speed_line(root: Path) -> str:
    path = root / "speed" / "results.json"
    ms = json.loads(path.read_text())["ms"]
    hybrid = next(v for k, v in ms.items() if k.startswith("SAFARI hybrid (default"))
    bc = next(v for k, v in ms.items() if k.startswith("SAFARI beta=0"))
    return (
        f"Speed (batch 1, one CPU thread, [speed/results.json]({repo_path(path)})): the hybrid action "
        f"{hybrid:.2f} ms per `select_action`, BC with u every step {bc:.2f} ms."
    )


def study_index(root: Path = RESULTS) -> list[tuple[str, str]]:
    """(folder, the first line of its results.md) for every stored study."""
    out = []
    for md in sorted(root.rglob("results.md")):
        text = [line for line in md.read_text().splitlines() if line.strip()]
        made_by = next((line for line in text if line.startswith("Made by:")), "")
        out.append((md.parent.relative_to(root).as_posix(), made_by.removeprefix("Made by: ").strip()))
    return out


def results_index(root: Path = RESULTS) -> str:
    """docs/results/README.md: the headline table, then every study folder with the command that made it."""
    lines = [
        "# Stored results",
        "",
        "Raw per-seed results (JSON), tables (`results.md`) and figures of every study; the headline table",
        "below (also in the top-level README) is computed from them by `lerobot_safari.experiments.headline`",
        "(`python scripts/results_index.py` rewrites it; `tests/test_headline.py` checks it).",
        "How the experiments are run: [../protocol.md](../protocol.md).",
        "",
        "## Headline",
        "",
        headline_markdown(root).replace("](docs/results/", "]("),
        "",
        "## Every study",
        "",
        "| folder | made by |",
        "|---|---|",
    ]
    lines += [
        f"| [{folder}]({folder}/results.md) | {made_by or '—'} |" for folder, made_by in study_index(root)
    ]
    return "\n".join(lines) + "\n"


def quickstart_markdown(root: Path = RESULTS) -> str:
    """What the quickstart measures, from its stored run (`docs/results/quickstart/results.json`): the paired
    differences with their t-based 95% CIs over its 3 seeds, which is the range to expect from a rerun."""
    path = root / "quickstart" / "results.json"
    run = json.loads(path.read_text())
    seeds = run["seeds"]
    rows = [
        (
            "hybrid − BC",
            [100 * s["success"]["hybrid"] for s in seeds],
            [100 * s["success"]["bc"] for s in seeds],
        )
    ]
    active = run.get("active_round", {}).get("al_vs", {})
    lines = [
        f"Stored run ([{link_text(path)}]({repo_path(path)}), {run['wall_s']:.0f} s on 2 cores; "
        f"{len(seeds)} seeds × {run['config']['n_test']} own test starts). A rerun of this code here gives these numbers "
        "(seeded; CPU kernels pinned to AVX2 so that other x86-64 CPUs compute the same, unverified off this "
        "machine); other seeds would land anywhere in the 95% t-CIs, which 3 seeds leave wide.",
        "",
        "| comparison | difference in points (95% t-CI) | wins / ties / losses |",
        "|---|---|---|",
    ]
    for label, a, b in rows:
        p = paired_summary(a, b)
        lines.append(f"| {label} | {signed(p['mean_diff'])} ({signed(p['ci95_low'])} .. {signed(p['ci95_high'])}) "
                     f"| {p['wins']} / {p['ties']} / {p['losses']} |")  # fmt: skip
    for base in ("pl", "zero"):
        if base in active:
            p = active[base]
            lines.append(f"| active round: AL − {base.upper()} | {signed(p['mean_diff'])} ({signed(p['ci95_low'])} .. "
                         f"{signed(p['ci95_high'])}) | {p['wins']} / {p['ties']} / {p['losses']} |")  # fmt: skip
    return "\n".join(lines)


def replace_block(text: str, start_marker: str, end_marker: str, body: str) -> str:
    start, end = text.index(start_marker), text.index(end_marker)
    return text[: start + len(start_marker)] + "\n" + body + "\n" + text[end:]


def readme_with_headline(readme: str, root: Path = RESULTS) -> str:
    """The README text with its quickstart and headline blocks replaced by what the stored results give."""
    readme = replace_block(readme, QUICKSTART_START, QUICKSTART_END, quickstart_markdown(root))
    return replace_block(readme, HEADLINE_START, HEADLINE_END, headline_markdown(root))
