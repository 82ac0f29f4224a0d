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
    "safari_sawyer_push_vision": "push, camera",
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


class Links:
    """Reference-style links of one generated block: `[n]` in a table row, `[n]: path` once below it, so that
    every line of the front door stays short."""

    def __init__(self):
        self.paths: list[str] = []

    def ref(self, source: Path) -> str:
        path = repo_path(source)
        if path not in self.paths:
            self.paths.append(path)
        return f"[{self.paths.index(path) + 1}]"

    def definitions(self) -> list[str]:
        return [f"[{n}]: {path}" for n, path in enumerate(self.paths, 1)]


LINKS = Links()  # reset by headline_markdown


def paired_cells(xs, ys) -> tuple[int, str, str]:
    """(seeds, "mean (95% t-CI)", "wins / ties / losses") of the paired differences xs - ys, in points."""
    p = paired_summary(xs, ys)
    value = f"{signed(p['mean_diff'])} ({signed(p['ci95_low'])} .. {signed(p['ci95_high'])})"
    return p["n"], value, f"{p['wins']}/{p['ties']}/{p['losses']}"


def asking_row(task: str, gate: str, versus: dict, source: Path, note: str = "") -> str:
    """One row of the asking table: a gate against PL and against ZERO (`versus`: name -> (xs, ys)), paired by
    seed; "–" where a control was not run."""
    cells, seeds = [], set()
    for name in ("pl", "zero"):
        if name in versus and len(versus[name][0]):
            n, value, wtl = paired_cells(*versus[name])
            seeds.add(n)
            cells += [value, wtl]
        else:
            cells += ["–", "–"]
    n = " / ".join(str(x) for x in sorted(seeds))
    return f"| {task} | {gate} | {n}{note} | {' | '.join(cells)} | {LINKS.ref(source)} |"


def paired_row(label: str, task: str, xs, ys, source: Path, note: str = "") -> str:
    p = paired_summary(xs, ys)
    value = f"{signed(p['mean_diff'])} ({signed(p['ci95_low'])} .. {signed(p['ci95_high'])})"
    return (
        f"| {label} | {task} | {p['n']}{note} | {value} | {p['wins']} / {p['ties']} / {p['losses']} | "
        f"{LINKS.ref(source)} |"
    )


def table1_rows(root: Path) -> list[str]:
    """Table I (state tasks): the paper's gate against PL and ZERO per task; a seed whose AL run ended incomplete
    counts as run, and a labelled sensitivity row leaves it out."""
    rows = []
    for task in ("safari_fetch_pick_place", "safari_fetch_stack", "safari_sawyer_nut_peg"):
        folder = root / "table1" / task
        seeds = seed_files(folder)
        versus = {b: paired_points(seeds, seeds, "al", b)[:2] for b in ("pl", "zero")}
        incomplete = max(paired_points(seeds, seeds, "al", b)[2] for b in ("pl", "zero"))
        rows.append(asking_row(TASK_NAMES[task], "paper's", versus, folder / "results.md"))
        if incomplete:
            kept = {
                b: paired_points(seeds, seeds, "al", b, keep_incomplete=False)[:2] for b in ("pl", "zero")
            }
            gate = "paper's, sensitivity"
            rows.append(asking_row(TASK_NAMES[task], gate, kept, folder / "results.md"))
        if (
            task == "safari_sawyer_nut_peg"
            and seeds
            and all("al_restart_policy_step" in s["methods"] for s in seeds)
        ):
            # the gate judged against the policy's own u per step
            versus = {b: paired_points(seeds, seeds, "al_restart_policy_step", b)[:2] for b in ("pl", "zero")}
            gate = "restart, own u per step"
            rows.append(asking_row(TASK_NAMES[task], gate, versus, folder / "policy_step_reference.md"))
    return rows


TABLE_HEAD = [
    "| comparison | task | seeds | difference in points (95% t-CI) | wins / ties / losses | stored results |",
    "|---|---|---|---|---|---|",
]
ASKING_HEAD = [
    "| task | gate | seeds | AL − PL (95% t-CI) | w / t / l | AL − ZERO (95% t-CI) | w / t / l | results |",
    "|---|---|---|---|---|---|---|---|",
]


def headline_markdown(root: Path = RESULTS) -> str:
    """The README's headline, grouped by the question each result answers, from the stored results under `root`."""
    global LINKS
    LINKS = Links()
    asking = table1_rows(root) + table2_rows(root)
    hybrid_rows = []
    for task in ("safari_fetch_pick_place", "safari_fetch_stack", "safari_sawyer_nut_peg"):
        folder = root / "table3" / task / "test"
        seeds = seed_files(folder)
        hybrid = next(m for m in seeds[0]["methods"] if m != "bc")
        xs, ys, _ = paired_points(seeds, seeds, hybrid, "bc")
        hybrid_rows.append(paired_row("hybrid − BC", TASK_NAMES[task], xs, ys, folder / "results.md"))
    dagger, dagger_notes = dagger_rows(root)
    lines = [
        "**Does asking beat passive demos (PL) and full expert demos (ZERO)?** AL: the demos the robot asked for",
        "(its uncertainty gate); PL: passive demos; ZERO: full expert demos from the same perturbed starts; γ: the",
        "share asked for (camera task: 32x32 frames); restart: when it asks, the expert demonstrates the episode from",
        "its start; sensitivity: the row above without the seeds whose AL run ended incomplete (counted as run there).",
        "Success differences in points, paired by seed, at equal demo counts (DAgger below: equal expert frames).",
        "",
        *ASKING_HEAD,
        *asking,
        "",
        "**Does hybrid acting (eq. 1) beat BC?** The same networks, with and without the plan's correction.",
        "",
        *TABLE_HEAD,
        *hybrid_rows,
        "",
        "**Does the judge beat a kNN distance and a person taking over at random?** Robot-gated DAgger: a LeRobot",
        "ACT fine-tuned on the expert's takeovers when SAFARI asked, against the same expert frames spent otherwise.",
        "",
        *TABLE_HEAD,
        *dagger,
        *([""] + dagger_notes if dagger_notes else []),
        "",
        *(fresh_judge_table(root) or judge_table(root)),
        "",
        *failure_prediction_lines(root),
        "",
        *speed_lines(root),
        "",
        *LINKS.definitions(),
    ]
    return "\n".join(lines)


# The uncertainty-gated methods of Table II by their README names: the paper's takeovers, and the expert
# demonstrating the episode from its start when the gate fires.
GATE_LABELS = {"al": "AL", "al_restart": "AL (restart)"}
GATE_NAMES = {"al": "paper's", "al_restart": "restart"}


def table2_rows(root: Path) -> list[str]:
    """Table II (push from the camera): each gate at gamma 0.5 and 0.8 against PL (gamma 0) and ZERO at the same
    gamma, paired by seed. From the full-power table (table2/full_power/: every method, one folder; both gates)
    once its command has written results.md; until then from the 5-seed table (one gate, the method its gamma
    runs were made with) and its ZERO control."""
    full = root / "table2" / "full_power"
    push = root / "table2" / "safari_sawyer_push_vision"
    if (full / "results.md").exists():
        seeds = seed_files(full)
        runs = {"pl": (seeds, seeds), "zero": (seeds, seeds)}
        sources = {"pl": full / "results.md", "zero": full / "results.md"}
        gates = [
            (gate, gate + "_gamma_{}", {"pl": "gamma_0", "zero": "zero_gamma_{}"}) for gate in GATE_LABELS
        ]
    else:
        seeds = seed_files(push)
        runs = {"pl": (seeds, seeds), "zero": (seeds, seed_files(root / "table2" / "zero_control"))}
        sources = {"pl": push / "results.md", "zero": root / "table2" / "gate_vs_zero.md"}
        gates = [
            (seeds[0]["methods"]["gamma_0.5"]["method"], "gamma_{}", {"pl": "gamma_0", "zero": "gamma_{}"})
        ]
    rows = []
    for gate, run, controls in gates:
        for gamma in ("0.5", "0.8"):
            versus, short = {}, 0
            for b, control in controls.items():
                xs, ys, n_short = paired_points(*runs[b], run.format(gamma), control.format(gamma))
                versus[b], short = (xs, ys), max(short, n_short)
            note = "*" if short else ""
            label = f"{GATE_NAMES[gate]}, γ = {gamma}"
            if sources["pl"] == sources["zero"]:
                rows.append(asking_row(TASK_NAMES[push.name], label, versus, sources["pl"], note))
            else:  # the 5-seed table and its ZERO control: one row each, each with its own source
                rows.append(
                    asking_row(TASK_NAMES[push.name], label, {"pl": versus["pl"]}, sources["pl"], note)
                )
                rows.append(
                    asking_row(TASK_NAMES[push.name], label, {"zero": versus["zero"]}, sources["zero"], note)
                )
    return rows


def dagger_rows(root: Path) -> tuple[list[str], list[str]]:
    """Robot-gated DAgger for a LeRobot ACT (docs/results/judge/dagger/<task>/, and the fresh test seeds'
    docs/results/judge_fresh/dagger/<task>/): the ACT fine-tuned on the judge's takeovers against each other arm,
    at equal expert frames, paired by seed; a folder <task>_<gate_threshold> holds an earlier test attempt with
    that query threshold rule. A run still in progress (seed files, no report yet) is not shown until its
    command has written results.md. The fresh runs' notes: the judge's false alarms per 100 episodes beside
    random takeovers' (issue #41's goal: at most half)."""
    rows, notes = [], []
    for sub, fresh in (("judge/dagger", False), ("judge_fresh/dagger", True)):
        folders = sorted(f for f in (root / sub).glob("*") if (f / "results.md").exists())
        for task, folder in [(t, f) for t in TASK_NAMES for f in folders if f.name.startswith(t)]:
            rule = folder.name.removeprefix(task).removeprefix("_")
            seeds = [s for s in seed_files(folder) if "judge" in s["arms"]]
            if rule:
                seeds = [s for s in seeds if s["arms"]["judge"].get("gate_threshold") == rule]
            ks = [s["seed"] for s in seeds]
            tag = f" (fresh seeds {min(ks)}-{max(ks)})" if fresh and ks else ""
            short = sum(bool(s["arms"]["judge"].get("incomplete")) for s in seeds)
            mark = "*" * (len(notes) + 1) if short else ""
            if short:
                notes.append(
                    f"{mark} counted as run: {short} seed(s) whose judge fell short of the frame budget "
                    f"({TASK_NAMES[task]}{f', `{rule}`' if rule else ''}{tag})."
                )
            # the fresh runs: the goal's comparison (every arm: their results.md)
            others = (
                (("random", "random takeovers"),)
                if fresh
                else (("random", "random takeovers"), ("zero", "ZERO"), ("pl", "PL"))
            )
            for other, name in others:
                pairs = [(100 * s["arms"]["judge"]["success"], 100 * s["arms"][other]["success"])
                         for s in seeds if other in s["arms"]]  # fmt: skip
                if pairs:
                    xs, ys = zip(*pairs, strict=True)
                    label = f"judge{f' (`{rule}`, earlier)' if rule else ''}{tag} − {name}"
                    rows.append(paired_row(label, TASK_NAMES[task], xs, ys, folder / "results.md", mark))
            alarms = {arm: [s["arms"][arm]["false_alarms_per_100_episodes"] for s in seeds if arm in s["arms"]]
                      for arm in ("judge", "random")}  # fmt: skip
            if fresh and all(alarms.values()):
                notes += [
                    f"False alarms per 100 episodes, {TASK_NAMES[task]}{tag}: judge {mean_ci(alarms['judge'], 1, 1)},",
                    f"random takeovers {mean_ci(alarms['random'], 1, 1)} (the goal: the judge at most half of random's).",
                ]
    return rows, notes


def mean_ci(x, scale: float = 1.0, digits: int = 2) -> str:
    """mean (95% t-CI) of the defined values of x, scaled."""
    x = [scale * v for v in x if v == v]

    def shown(v: float) -> str:  # rounded first, so a value that rounds to zero shows as 0, never -0
        return f"{round(float(v), digits) + 0.0:.{digits}f}"

    if len(x) < 2:
        return shown(x[0]) if x else "n/a"
    low, high = t_interval(x)
    return f"{shown(np.mean(x))} ({shown(low)} .. {shown(high)})"


def failure_prediction_lines(root: Path) -> list[str]:
    """Fig. 5B at T = 5: AUROC of episode-max u for failure, and the conformal stop's recall and false stops."""
    folder = root / "fig5b"
    seeds = [s["T"]["5"] for s in seed_files(folder)]
    auc = [s["auroc_max_u"] for s in seeds]
    conformal = [s["conformal"] for s in seeds]
    recall = [c["recall"] for c in conformal]
    false_stops = [(c["precision_den"] - c["tp"]) / c["successes"] for c in conformal]
    return [
        f"**Does u predict SAFARI's own failures?** Pick-place, T = 5, {len(seeds)} seeds "
        f"({LINKS.ref(folder / 'results.md')}): AUROC of episode-max u {mean_ci(auc)};",
        f"the conformal stop (≤ 10 % of validation successes) stops {mean_ci(recall)} of the failures and",
        f"{mean_ci(false_stops)} of the test successes.",
    ]


# The judge's scores the headline compares, by their stored names.
JUDGE_SCORES = (("u_bc", "u"), ("knn", "kNN distance"))  # every score: each task's results.md


# The fresh test of the judge (issue #41): its folders, by the actor that acts.
# The fresh tests: judge_fresh (seeds 10-19, the band fit on the same successes), judge_fresh2 (seeds 20-29, the
# band's shape and c from the two halves of the successes, `JudgeStudyConfig.band_split`).
# A run whose successor (third field) is complete is shown beside the table, not in it (an attempt superseded).
FRESH_JUDGE = (
    ("judge_fresh2", "ACT", None),
    ("judge_fresh/diffusion", "diffusion", None),
    ("judge_fresh", "ACT", "judge_fresh2"),
)
# beside the chosen judge, where its runs stored them (every score: results.md)
FRESH_SCORES = ("u_bc", "knn", "chunk_shift", "rnd", "chunk_spread")
FRESH_NAMES = {"u_bc": "u", "u_band": "u's band", "two_key": "two keys (u, chunk_shift)",
               "learned": "learned", "knn": "kNN distance", "ensemble": "ensemble",
               "chunk_shift": "chunk_shift", "rnd": "RND", "chunk_spread": "chunk_spread"}  # fmt: skip


def fresh_judge_table(root: Path) -> list[str]:
    """Issue #41's fresh test seeds (docs/results/judge_fresh/...: a results.json is written once every seed
    ran, and counts every seed): per
    task and actor the judge chosen on tuning seeds and the scores it is measured against, their AUROC over the
    first 20 steps, the stop's warnings and false stops, and the chosen judge's AUROC minus each, paired by seed;
    [] before a complete run."""
    from lerobot_safari.experiments.judge.report import paired_aurocs

    def complete(folder: Path) -> dict | None:
        path = folder / "results.json"
        summary = json.loads(path.read_text()) if path.is_file() else None
        return summary if summary and summary.get("chosen") else None  # None: before the choice, or running

    rows, beside = [], []
    for folder_name, actor_name, successor in FRESH_JUDGE:
        for task in TASK_NAMES:
            folder = root / folder_name / task
            summary = complete(folder)
            if summary is None:
                continue
            chosen, seeds = summary["chosen"], summary["seeds"]
            if successor and complete(root / successor / task):
                ks = [s["seed"] for s in seeds]
                stop = [s["actors"]["actor"]["scores"][chosen]["stop"] for s in seeds]
                beside += [
                    f"Superseded: {TASK_NAMES[task]}, {actor_name}, seeds {min(ks)}-{max(ks)} "
                    f"{LINKS.ref(folder / 'results.md')}, `{chosen}` with its band fit on the same successes:",
                    f"warned before no return {mean_ci([e['in_time'] for e in stop], 100, 0)} %, "
                    f"false stops {mean_ci([e['false_stops'] for e in stop], 100, 0)} % (nominal 10 %).",
                ]
                continue
            for score in (chosen, *[s for s in FRESH_SCORES if s != chosen]):
                entries = [s["actors"]["actor"]["scores"].get(score) for s in seeds]
                if any(e is None for e in entries):
                    continue
                p = paired_aurocs(seeds, chosen, score) if score != chosen else None
                paired = "" if p is None or p["n"] < 2 else (
                    f"{p['mean_diff']:+.2f} ({p['ci95_low']:+.2f} .. {p['ci95_high']:+.2f})")  # fmt: skip
                ks = [s["seed"] for s in seeds]
                where = (f"{TASK_NAMES[task]}, {actor_name}, seeds {min(ks)}-{max(ks)} "
                         f"{LINKS.ref(folder / 'results.md')}" if score == chosen else "")  # fmt: skip
                name = FRESH_NAMES[score] + (" (chosen)" if score == chosen else "")
                rows.append(
                    f"| {where} | {name} | {mean_ci([e['auroc_first_20'] for e in entries])} "
                    f"| {paired} | {mean_ci([e['stop']['in_time'] for e in entries], 100, 0)} | "
                    f"{mean_ci([e['stop']['false_stops'] for e in entries], 100, 0)} |"
                )
    if not rows:
        return []
    return [
        "Fresh test seeds: the judge chosen on tuning seeds by a committed rule beside the controls and the peers",
        "(learned: a failure model on every score, fit on the actor's labelled validation rollouts; docs/guard.md):",
        "",
        "| task, actor | score | AUROC, first 20 steps | chosen − this (paired) | % warned before no return | "
        "% false stops |",
        "|---|---|---|---|---|---|",
        *rows,
        *([""] + beside if beside else []),
        "",
        f"The earlier study (seeds 0-9, before the peers' scores and with the expert's budget past the horizon): "
        f"{', '.join(LINKS.ref(root / 'judge' / t / 'results.md') for t in TASK_NAMES if (root / 'judge' / t / 'results.md').is_file())}.",
    ]


def judge_table(root: Path) -> list[str]:
    """The judge of a LeRobot ACT (docs/results/judge/<task>/): per task the actors' success, and per score its
    AUROC over the first 20 steps (matched horizon) and the conformal stop's warnings before the point of no return
    (of the failures that reach one), warnings at all, false stops and the seeds that have a stop level."""
    rows, solved, reached = [], [], []
    for task in TASK_NAMES:
        folder = root / "judge" / task
        seeds = seed_files(folder)
        if not seeds:
            continue
        actor = [s["actors"]["actor"] for s in seeds]
        bc = [s["actors"]["bc"] for s in seeds]
        solved.append(
            f"- success alone, {TASK_NAMES[task]}: ACT {mean_ci([a['success'] for a in actor], 100, 1)} %, SAFARI's BC head "
            f"{mean_ci([b['success'] for b in bc], 100, 1)} % ({len(seeds)} seeds, {LINKS.ref(folder / 'results.md')})."
        )
        for score, name in JUDGE_SCORES:
            entries = [a["scores"][score] for a in actor]
            rows.append(
                f"| {TASK_NAMES[task]} | {name} | {mean_ci([e['auroc_first_20'] for e in entries])} | "
                f"{mean_ci([e['stop']['in_time'] for e in entries], 100, 0)} | "
                f"{mean_ci([e['stop']['warned_failures'] for e in entries], 100, 0)} | "
                f"{mean_ci([e['stop']['false_stops'] for e in entries], 100, 0)} | "
                f"{sum(e['stop']['has_stop_level'] for e in entries)}/{len(entries)} |"
            )
        lost = sum(e["stop"]["failures_with_no_return"] for e in (a["scores"]["u_bc"] for a in actor))
        reached.append(f"{TASK_NAMES[task]} {lost}/{sum(a['failures'] for a in actor)}")
    return [
        "SAFARI judging a LeRobot ACT, each score calibrated on the same validation rollouts:",
        "",
        "| task | score | AUROC, first 20 steps | % warned before no return | % warned at all | % false stops | "
        "stop level |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"- failures that reach a point of no return: {', '.join(reached)}",
        "  (the rest count as warned at all only); a seed without a stop level (too few successes to set one) counts as run.",
        *solved,
    ]


def speed_lines(root: Path) -> list[str]:
    path = root / "speed" / "results.json"
    ms = json.loads(path.read_text())["ms"]
    hybrid = next(v for k, v in ms.items() if k.startswith("SAFARI hybrid (default"))
    bc = next(v for k, v in ms.items() if k.startswith("SAFARI beta=0"))
    lines = [
        f"**Speed** (batch 1, one CPU thread, {LINKS.ref(path)}): the hybrid action {hybrid:.2f} ms per "
        f"`select_action`, BC with u every step {bc:.2f} ms."
    ]
    train_path = root / "speed" / "train.json"
    if train_path.exists():
        train = json.loads(train_path.read_text())
        ours, theirs = train["results"]["safari-train"], train["results"]["lerobot-train, 2 workers"]
        lines = [
            f"**Speed** ({LINKS.ref(path)}, {LINKS.ref(train_path)}): the hybrid action {hybrid:.2f} ms per "
            f"`select_action`, BC with u {bc:.2f} ms (batch 1, one thread);",
            f"`safari-train` {ours['samples_per_s']:.0f} samples/s, `lerobot-train` (2 workers) "
            f"{theirs['samples_per_s']:.0f}: {train['speedup_vs_lerobot_train_2_workers']:.1f}× "
            f"({train['speedup_with_reading_vs_lerobot_train_2_workers']:.1f}× with its one-off frame read, "
            f"{train['steps']} steps).",
        ]
    return lines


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
        headline_markdown(root).replace("]: docs/results/", "]: "),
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
        f"Stored run (`{repo_path(path)}`, {run['wall_s']:.0f} s on 2 cores; {len(seeds)} seeds × "
        f"{run['config']['n_test']} own test starts): a rerun",
        "here gives these numbers (seeded; CPU kernels pinned to AVX2 so that other x86-64 CPUs compute the same,",
        "unverified off this machine); other seeds would land anywhere in the 95% t-CIs, which 3 seeds leave wide.",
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
