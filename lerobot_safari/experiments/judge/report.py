"""The judge study's metrics from the stored traces (no simulation), its table and its figure.

Per actor and score, on each seed's own test starts:
- AUROC of the episode-max score for the actor's failure. Confounded: successes end early (the task
  terminates on success), so an episode-max separates short from long episodes as much as safe from failing.
- AUROC at matched horizons k: the max over the first k steps, among the episodes still running at step k
  (every episode has seen the same number of steps; those that succeeded earlier are left out).
- The conformal stop: the threshold that at most `false_stop_rate` of the successful validation episodes
  cross (their episode-max), then on test: failures warned in time (before the point of no return, among the
  failures that reach one: a failure the expert recovers from its last state is counted under "warned" only),
  failures warned at all, successes stopped (false stops), F1 of "warned" for "failed", and the lead of an
  in-time warning (steps before the point of no return). A seed whose threshold is infinite (too few successful
  validation episodes for the level) stops nothing; the table counts the seeds that have a stop level.
"""

import json

import numpy as np

from lerobot_safari.calibration import (
    band_level,
    band_statistics,
    band_z,
    conformal_threshold,
    cross_fit_failure_logits,
    log_score,
    score_features,
    split_successes,
)
from lerobot_safari.envs.factory import perturb_steps
from lerobot_safari.experiments.judge.scores import LEARNED_INPUTS, SCORES
from lerobot_safari.experiments.stats import auroc, defined_mean, mean_and_se, paired_summary, t_interval
from lerobot_safari.replay import first_crossing

SCORE_TITLES = {
    "u_bc": "u along the judge's BC head (T steps; the guard's score)",
    "u_now": "e(s_t), the current state alone",
    "u_intent": "u along the actor's own predicted chunk",
    "knn": "distance to the nearest training state",
    "ensemble": "dynamics-ensemble disagreement on the actor's action",
    "chunk_shift": "the actor's chunk at t against its chunk at t−1 (action side)",
    "u_band": "u over its time-varying conformal band (FAIL-Detect's rule)",
    "two_key": "u and chunk_shift both over their levels (FIPER's rule)",
    "rnd": "random network distillation on the judge's state (observation side)",
    "chunk_spread": "the spread of the actor's sampled chunks (action side, a stochastic actor)",
    "learned": "a failure predictor learned from the actor's labelled validation rollouts (every score but the spread)",
}
DERIVED_RULES = ("u_band", "two_key", "learned")  # stop rules built from the scores (`derived_rules`)
ACTOR_TITLES = {"actor": "the LeRobot actor", "bc": "SAFARI's BC head (reference)"}


def rows(array: np.ndarray) -> list[np.ndarray]:
    return [row[~np.isnan(row)].astype(float) for row in array]


def stop_metrics(
    tests: list[np.ndarray], failed: np.ndarray, no_return: np.ndarray, threshold: float
) -> dict:
    """The conformal stop's outcomes on the test episodes. `no_return`: each episode's point of no return
    (`failure_traces`: -1 solved, -2 a failure recoverable from its last state, else the step). A warning is in
    time when it comes before the point of no return; a failure that reaches none (-2) counts under "warned"
    only, never "in time": `in_time` is the share of the failures that reach a point of no return warned before
    it. An infinite threshold (too few successful validation episodes for the level) stops nothing:
    `has_stop_level` says so, and the episodes count as run (no warning)."""
    warns = [first_crossing(t, threshold) for t in tests]
    warned = np.array([w is not None for w in warns], dtype=bool)
    fail_idx, ok_idx = np.flatnonzero(failed), np.flatnonzero(~failed)
    lost_idx = [i for i in fail_idx if no_return[i] >= 0]  # failures that reach their point of no return
    in_time = [warns[i] is not None and warns[i] < no_return[i] for i in lost_idx]
    leads = [int(no_return[i]) - warns[i] for i, ok in zip(lost_idx, in_time, strict=True) if ok]
    tp = float(np.sum(warned & failed))
    denominator = warned.sum() + failed.sum()
    return {
        "threshold": threshold,
        "has_stop_level": bool(np.isfinite(threshold)),
        "failures": len(fail_idx),
        "failures_with_no_return": len(lost_idx),
        "successes": len(ok_idx),
        "in_time": float(np.mean(in_time)) if lost_idx else float("nan"),
        "warned_failures": float(warned[fail_idx].mean()) if len(fail_idx) else float("nan"),
        "false_stops": float(warned[ok_idx].mean()) if len(ok_idx) else float("nan"),
        "f1": 2 * tp / denominator if denominator else float("nan"),
        "lead_to_no_return": float(np.mean(leads)) if leads else float("nan"),
        "mean_warn_step_failures": float(np.mean([warns[i] for i in fail_idx if warns[i] is not None]))
        if warned[fail_idx].any() else float("nan"),
    }  # fmt: skip


def analyze_seed(cfg, k: int, traces: dict) -> dict:
    """Every metric of every actor and score for seed k, from its traces."""
    out = {
        "seed": k,
        "seconds": dict(zip(("judge", "actor", "rollouts"), traces["seconds"].tolist(), strict=True)),
    }
    out["test_starts"] = [int(traces["test_starts"][0]), int(traces["test_starts"][-1])]
    out["actors"] = {}
    for name in cfg.actors:
        success = traces[f"{name}_test_success"].astype(bool)
        failed = ~success
        length = traces[f"{name}_test_length"]
        no_return = traces[f"{name}_test_no_return"]
        ok_val = traces[f"{name}_validation_success"].astype(bool)
        actor = {
            "success": float(success.mean()),
            "validation_success": float(ok_val.mean()),
            "failures": int(failed.sum()),
            "failures_recoverable_from_last_state": int(np.sum(no_return == -2)),
            "mean_no_return_step": float(no_return[no_return >= 0].mean())
            if (no_return >= 0).any()
            else None,
            "recovery_monotone": [
                int(traces[f"{name}_monotone_ok"]),
                int(traces[f"{name}_monotone_checked"]),
            ],
            "scores": {},
        }
        judged = {}  # score or rule -> (test traces, validation traces, its stop level)
        for score in SCORES:
            key = f"{name}_test_{score}"
            if key not in traces or np.isnan(traces[key]).all():
                continue  # a score this judge or actor has not, or traces stored before it existed
            tests, validation = rows(traces[key]), rows(traces[f"{name}_validation_{score}"])
            level = conformal_threshold([v.max() for v, s in zip(validation, ok_val, strict=True) if s],
                                        cfg.false_stop_rate)  # fmt: skip
            judged[score] = tests, validation, level
        judged.update(derived_rules(judged, ok_val, cfg.false_stop_rate, cfg.band_split))
        for score, (tests, _, threshold) in judged.items():
            entry = {"auroc_max": auroc([t.max() for t in tests], failed)}
            for h in cfg.matched_horizons:
                running = length >= h
                entry[f"auroc_first_{h}"] = auroc([t[:h].max() for t in np.array(tests, dtype=object)[running]],
                                                  failed[running]) if running.any() else float("nan")  # fmt: skip
                entry[f"running_at_{h}"] = int(running.sum())
            entry["stop"] = stop_metrics(tests, failed, no_return, threshold)
            actor["scores"][score] = entry
        out["actors"][name] = actor
    return out


def key_scale(level: float, validation: list[np.ndarray], ok_val: np.ndarray) -> float:
    """A key's scale in two_key's score: its conformal level, or without one (too few successes) the largest
    episode-max of the successful validation episodes (of every validation episode without a success), so that
    the score still ranks episodes where the rule cannot stop."""
    if np.isfinite(level):
        return level
    peaks = [v.max() for v, s in zip(validation, ok_val, strict=True) if s and len(v)] or [
        v.max() for v in validation if len(v)
    ]
    return max(peaks) if peaks and max(peaks) > 0 else 1.0


def derived_rules(judged: dict, ok_val: np.ndarray, alpha: float, band_split: bool = True) -> dict:
    """The stop rules built from the judge's scores (`judged`: score -> (test, validation traces, level)), each
    as (test, validation) traces with its own level: u_band (FAIL-Detect's rule, `calibration.conformal_band`:
    the trace is z_t = (log u_t - m_t) / s_t against the successes' per-step statistics, the level the band's
    conformal c, so z_t > c where u crosses the band; its shape and c from the two halves of the successes,
    `calibration.split_successes`, unless not `band_split`; without statistics, too few successes, log u and no
    level),
    two_key (FIPER's rule: u and the action side, chunk_shift, each over its own conformal level, must both
    cross: the smaller of the two ratios, level 1, inf where a key has no level: `key_scale` keeps it ranking),
    and learned (a logistic failure predictor on every score's `score_features`, fit on the validation episodes
    of both outcomes and scored on episodes it was not fit on, `calibration.cross_fit_failure_logits`: its level
    conformal on the successes' out-of-fold logits). Every level is set on the validation episodes."""
    out = {}
    base = [score for score in LEARNED_INPUTS if score in judged]
    if base:
        features = [[score_features([judged[s][split][i] for s in base]) for i in range(len(judged[base[0]][split]))]
                    for split in (0, 1)]  # fmt: skip
        test_logits, val_logits = cross_fit_failure_logits(features[1], ~ok_val, features[0])[::-1]
        level = conformal_threshold([v.max() for v, s in zip(val_logits, ok_val, strict=True) if s], alpha)
        out["learned"] = test_logits, val_logits, level
    if "u_bc" in judged:
        tests, validation, _ = judged["u_bc"]
        successes = [v for v, s in zip(validation, ok_val, strict=True) if s]
        shape, calibration = split_successes(successes) if band_split else (successes, successes)
        statistics = band_statistics(shape)
        if statistics is None:
            z = (
                [log_score(t, dtype=None) for t in tests],
                [log_score(v, dtype=None) for v in validation],
            )
            out["u_band"] = (*z, float("inf"))
        else:
            c = band_level(calibration, statistics, alpha)
            out["u_band"] = (
                [band_z(t, statistics) for t in tests],
                [band_z(v, statistics) for v in validation],
                c,
            )
    if "u_bc" in judged and "chunk_shift" in judged:
        (u_tests, u_val, u_level), (c_tests, c_val, c_level) = judged["u_bc"], judged["chunk_shift"]
        u_scale, c_scale = key_scale(u_level, u_val, ok_val), key_scale(c_level, c_val, ok_val)
        keys = [[np.minimum(a / u_scale, b / c_scale) for a, b in zip(u, c, strict=True)]
                for u, c in ((u_tests, c_tests), (u_val, c_val))]  # fmt: skip
        out["two_key"] = (*keys, 1.0 if np.isfinite([u_level, c_level]).all() else float("inf"))
    return out


# SAFARI's own judges, the candidates for the guard's default (issue #41 item 2): u, u over its time-varying band,
# u with the action key, the failure predictor learned on the judge's scores. The rule that picks one, committed
# before the tuning seeds it reads ran: among the candidates whose successes stopped (ACT acting, mean over the
# tuning seeds) stay within CHOICE_FALSE_STOP_SLACK of the nominal rate, the highest mean AUROC over the first
# CHOICE_HORIZON steps; a candidate within CHOICE_TIE of the best loses to an earlier one (the simpler rule).
JUDGE_CANDIDATES = ("u_bc", "u_band", "two_key", "learned")
CHOICE_HORIZON = 20
CHOICE_FALSE_STOP_SLACK = 0.05
CHOICE_TIE = 0.01


def choose_judge(seeds: list[dict], false_stop_rate: float, actor: str = "actor") -> dict:
    """The committed rule (see JUDGE_CANDIDATES) on the tuning seeds' `analyze_seed` results: the chosen score
    and each candidate's mean AUROC and false stops (u_bc when no candidate is eligible)."""
    table = {}
    for name in JUDGE_CANDIDATES:
        entries = [s["actors"][actor]["scores"].get(name) for s in seeds]
        if not entries or any(e is None for e in entries):
            continue
        table[name] = {
            "auroc": defined_mean([e[f"auroc_first_{CHOICE_HORIZON}"] for e in entries]),
            "false_stops": defined_mean([e["stop"]["false_stops"] for e in entries]),
        }
    eligible = [n for n, t in table.items() if t["false_stops"] <= false_stop_rate + CHOICE_FALSE_STOP_SLACK]
    best = max((table[n]["auroc"] for n in eligible), default=float("nan"))
    chosen = next((n for n in eligible if table[n]["auroc"] >= best - CHOICE_TIE), "u_bc")
    return {"chosen": chosen, "candidates": table, "seeds": [s["seed"] for s in seeds],
            "rule": f"max mean AUROC first {CHOICE_HORIZON} steps, false stops <= {false_stop_rate} + "
                    f"{CHOICE_FALSE_STOP_SLACK}, ties within {CHOICE_TIE} to the earlier of {JUDGE_CANDIDATES}"}  # fmt: skip


# The guard's stop rule, chosen apart from the score (its job is the stop, not the ranking): of the two rules
# `safari-guard --stop_rule` runs on u, the one whose successes stopped stay within CHOICE_FALSE_STOP_SLACK of the
# nominal rate and that warns the most failures before their point of no return (mean over the tuning seeds),
# within CHOICE_TIE of it to the one level. Committed before the tuning seeds of judge_fresh2 were read.
STOP_RULES = {"level": "u_bc", "band": "u_band"}  # safari-guard --stop_rule -> the study's name of that rule


def choose_stop_rule(seeds: list[dict], false_stop_rate: float, actor: str = "actor") -> dict:
    """The committed rule (see STOP_RULES) on the tuning seeds' `analyze_seed` results: the chosen
    `--stop_rule` and each rule's mean in-time share and false stops ("level" when none is eligible)."""
    table = {}
    for rule, name in STOP_RULES.items():
        entries = [s["actors"][actor]["scores"].get(name) for s in seeds]
        if entries and all(e is not None for e in entries):
            table[rule] = {
                "in_time": defined_mean([e["stop"]["in_time"] for e in entries]),
                "false_stops": defined_mean([e["stop"]["false_stops"] for e in entries]),
            }
    eligible = [r for r, t in table.items() if t["false_stops"] <= false_stop_rate + CHOICE_FALSE_STOP_SLACK]
    best = max((table[r]["in_time"] for r in eligible), default=float("nan"))
    chosen = next((r for r in eligible if table[r]["in_time"] >= best - CHOICE_TIE), "level")
    return {"chosen": chosen, "rules": table,
            "rule": f"max mean share warned before no return, false stops <= {false_stop_rate} + "
                    f"{CHOICE_FALSE_STOP_SLACK}, ties within {CHOICE_TIE} to the earlier of {tuple(STOP_RULES)}"}  # fmt: skip


def tuning_choice(seeds: list[dict], false_stop_rate: float) -> dict:
    """A tuning run's choice.json: the judge (`choose_judge`) and the guard's stop rule (`choose_stop_rule`)."""
    return {**choose_judge(seeds, false_stop_rate), "stop_rule": choose_stop_rule(seeds, false_stop_rate)}


def pooled_choice(folder, false_stop_rate: float) -> dict:
    """The guard's one default across tasks: `choose_judge` on the tuning seeds of every task's run in `folder`
    (its sub-folders with a choice.json), pooled seed by seed; with each task's own pick beside it."""
    from pathlib import Path

    runs = (
        sorted(  # a task's tuning run: its choice and its seeds (not a folder of other runs' pooled choice)
            p
            for p in Path(folder).iterdir()
            if (p / "choice.json").is_file() and (p / "results.json").is_file()
        )
    )
    seeds = [s for run in runs for s in json.loads((run / "results.json").read_text())["seeds"]]
    pooled = tuning_choice(seeds, false_stop_rate)
    pooled["seeds"] = {run.name: json.loads((run / "choice.json").read_text())["seeds"] for run in runs}
    pooled["per_task"] = {run.name: json.loads((run / "choice.json").read_text())["chosen"] for run in runs}
    return pooled


# The scores SAFARI's default is measured against, side by side (issue #41's goal): the controls and the peers'.
PEER_SCORES = ("knn", "ensemble", "chunk_shift", "rnd")
# The goal on the fresh test seeds (issue #41): failures warned before their point of no return at most this
# share of successes stopped, and AUROC over the first 20 steps.
GOAL_IN_TIME = {"safari_sawyer_nut_peg": 0.6}  # every other task 0.9
GOAL_FALSE_STOPS = 0.10
GOAL_AUROC = 0.90


def chosen_default(cfg) -> str | None:
    """The judge chosen on tuning seeds for this study's test run: the pooled choice in `cfg.choice_path` (None
    for a tuning run, or before any tuning run)."""
    if cfg.tune or not cfg.choice_path.is_file():
        return None
    return json.loads(cfg.choice_path.read_text())["chosen"]


def chosen_stop_rule(cfg) -> str | None:
    """The guard's stop rule chosen on tuning seeds for this study's test run (`choose_stop_rule`, in
    `cfg.choice_path`; None for a tuning run, or a choice made before the stop rule was chosen)."""
    if cfg.tune or not cfg.choice_path.is_file():
        return None
    return json.loads(cfg.choice_path.read_text()).get("stop_rule", {}).get("chosen")


def stop_rule_lines(cfg, seeds: list[dict], rule: str, actor: str = "actor") -> list[str]:
    """The guard's stop rule chosen on tuning seeds against issue #41's stop goal on these seeds."""
    stops = [s["actors"][actor]["scores"][STOP_RULES[rule]]["stop"] for s in seeds]
    in_time, false = [e["in_time"] for e in stops], [e["false_stops"] for e in stops]
    goal = GOAL_IN_TIME.get(cfg.env.type, 0.9)
    short_in, short_false = goal - defined_mean(in_time), defined_mean(false) - GOAL_FALSE_STOPS
    return [
        f"- the guard's stop rule chosen on tuning seeds (`choose_stop_rule`): `safari-guard --stop_rule={rule}` "
        f"(`{STOP_RULES[rule]}`): warned before no return {ci(in_time)} (goal ≥ {goal:.2f}: "
        + ("met" if short_in <= 1e-9 else f"short by {short_in:.2f}")
        + f"), successes stopped {ci(false)} (goal ≤ {GOAL_FALSE_STOPS:.2f}: "
        + ("met" if short_false <= 1e-9 else f"short by {short_false:.2f}")
        + ")"
    ]


def paired_aurocs(
    seeds: list[dict], a: str, b: str, horizon: int = CHOICE_HORIZON, actor: str = "actor"
) -> dict:
    """AUROC over the first `horizon` steps of score a minus score b, paired by seed (seeds where both are
    defined), `stats.paired_summary`."""
    pairs = []
    for s in seeds:
        scores = s["actors"][actor]["scores"]
        if a in scores and b in scores:
            x, y = scores[a][f"auroc_first_{horizon}"], scores[b][f"auroc_first_{horizon}"]
            if x == x and y == y:
                pairs.append((x, y))
    if len(pairs) < 2:
        return {"n": len(pairs)}
    return paired_summary([x for x, _ in pairs], [y for _, y in pairs])


def goal_lines(cfg, seeds: list[dict], chosen: str, actor: str = "actor") -> list[str]:
    """The chosen judge against issue #41's goals on these seeds, each met or short by how much, and its AUROC
    paired against u, the controls and the peers' scores."""
    entries = [s["actors"][actor]["scores"][chosen] for s in seeds]
    in_time = [e["stop"]["in_time"] for e in entries]
    false = [e["stop"]["false_stops"] for e in entries]
    aurocs = [e[f"auroc_first_{CHOICE_HORIZON}"] for e in entries]
    goal = GOAL_IN_TIME.get(cfg.env.type, 0.9)

    def verdict(value: float, target: float, at_least: bool) -> str:
        gap = value - target if at_least else target - value
        return "met" if gap >= -1e-9 else f"short by {-gap:.2f}"  # float sums: 0.1 is met by 0.1

    mean_in, mean_false, mean_auc = (defined_mean(v) for v in (in_time, false, aurocs))
    lines = [
        f"## The judge chosen on tuning seeds (`{chosen}`, {SCORE_TITLES[chosen]}) against the goals",
        "",
        f"- failures warned before their point of no return: {ci(in_time)} (goal ≥ {goal:.2f}: "
        f"{verdict(mean_in, goal, True)}), successes stopped {ci(false)} (goal ≤ {GOAL_FALSE_STOPS:.2f}: "
        f"{verdict(mean_false, GOAL_FALSE_STOPS, False)})",
        f"- AUROC over the first {CHOICE_HORIZON} steps: {ci(aurocs)} (goal ≥ {GOAL_AUROC:.2f}: "
        f"{verdict(mean_auc, GOAL_AUROC, True)})",
        "",
        f"| AUROC first {CHOICE_HORIZON} steps, paired by seed | seeds | mean difference (95 % t-CI) "
        "| wins / ties / losses | CI clear of zero |",
        "|---|---|---|---|---|",
    ]
    for other in [o for o in ("u_bc", *PEER_SCORES) if o != chosen]:
        p = paired_aurocs(seeds, chosen, other, actor=actor)
        if p["n"] < 2:
            continue
        clear = "ahead" if p["ci95_low"] > 0 else ("behind" if p["ci95_high"] < 0 else "no")
        lines.append(
            f"| `{chosen}` − `{other}` ({SCORE_TITLES[other]}) | {p['n']} | {p['mean_diff']:+.3f} "
            f"({p['ci95_low']:+.3f} .. {p['ci95_high']:+.3f}) | {p['wins']} / {p['ties']} / {p['losses']} | {clear} |"
        )
    return lines


def fmt_rate(x) -> str:
    return "n/a" if x is None or x != x else f"{100 * x:.0f} %"


def ci(values) -> str:
    values = [v for v in values if v == v]  # not NaN
    if not values:
        return "n/a"
    mean, _ = mean_and_se(values)
    low, high = t_interval(values)
    return f"{mean:.2f} ({low:.2f}..{high:.2f})" if len(values) > 1 else f"{mean:.2f}"


def write_report(
    cfg, seeds: list[dict], command: str, kernels: dict, through: list[dict] | None = None
) -> dict:
    """results.md, results.json and judge.png in cfg.output_dir."""
    horizons = cfg.matched_horizons
    lines = [f"# The judge of a foreign actor: {cfg.env.type}", ""]
    success = {n: [100 * s["actors"][n]["success"] for s in seeds] for n in cfg.actors}
    for name in cfg.actors:
        mean, _ = mean_and_se(success[name])
        low, high = t_interval(success[name])
        lines.append(
            f"- {ACTOR_TITLES[name]} solves {mean:.1f} % of its test starts (t-CI {low:.1f} .. {high:.1f})"
        )
    if {"actor", "bc"} <= set(cfg.actors):
        p = paired_summary(success["actor"], success["bc"])
        lines.append(
            f"- actor − BC head: {p['mean_diff']:+.1f} points ({p['ci95_low']:+.1f} .. {p['ci95_high']:+.1f}; "
            f"{p['wins']} wins / {p['ties']} ties / {p['losses']} losses)"
        )
    for name in cfg.actors:
        failures = sum(s["actors"][name]["failures"] for s in seeds)
        timeouts = sum(s["actors"][name]["failures_recoverable_from_last_state"] for s in seeds)
        mono = np.sum([s["actors"][name]["recovery_monotone"] for s in seeds], axis=0)
        lines.append(
            f"- {ACTOR_TITLES[name]}: {failures} failures, {failures - timeouts} of them reach a point of no return; "
            f"{timeouts} are recoverable by the expert from their last state (they count as warned or not, never "
            f"as warned in time); recoverability monotone along {mono[0]} of {mono[1]} failures checked at every step"
        )
    header = (
        "| score | AUROC episode-max | "
        + " | ".join(f"AUROC first {h} steps" for h in horizons)
        + " | failures warned before their point of no return | failures warned | successes stopped | F1"
        " | lead (steps before no return) | seeds with a stop level |"
    )
    for name in cfg.actors:
        lines += ["", f"## {ACTOR_TITLES[name]} acting", "", header, "|" + "---|" * (header.count("|") - 1)]
        for score in SCORES + DERIVED_RULES:
            entries = [s["actors"][name]["scores"].get(score) for s in seeds]
            if any(e is None for e in entries):
                continue
            stop = [e["stop"] for e in entries]
            lines.append(
                f"| {SCORE_TITLES[score]} | {ci([e['auroc_max'] for e in entries])} | "
                + " | ".join(ci([e[f"auroc_first_{h}"] for e in entries]) for h in horizons)
                + f" | {ci([s['in_time'] for s in stop])} | {ci([s['warned_failures'] for s in stop])}"
                f" | {ci([s['false_stops'] for s in stop])} | {ci([s['f1'] for s in stop])}"
                f" | {ci([s['lead_to_no_return'] for s in stop])}"
                f" | {sum(s['has_stop_level'] for s in stop)} of {len(stop)} |"
            )
    chosen = chosen_default(cfg)
    if chosen is not None and "actor" in cfg.actors:
        lines += ["", *goal_lines(cfg, seeds, chosen)]
    stop_rule = chosen_stop_rule(cfg)
    if stop_rule is not None and "actor" in cfg.actors:
        lines += ["", *stop_rule_lines(cfg, seeds, stop_rule)]
    for t in through or []:
        study = next(s for s in seeds if s["seed"] == t["seed"])["actors"]["actor"]["scores"]["u_bc"]["stop"]
        lines += [
            "",
            f"## Through LeRobot's own commands (seed {t['seed']}: `safari-guard`, unpatched `lerobot-eval`)",
            "",
            f"ACT alone solves {100 * t['act_alone_success']:.0f} % of test starts {t['test_starts'][0]}..{t['test_starts'][1]}, "
            f"guarded {100 * t['guarded_success']:.0f} %; the guard (stop threshold {t['stop_threshold']:.4g}, conformal "
            f"on validation starts {t['validation_starts'][0]}..{t['validation_starts'][1]}) stops {t['stopped']} episodes: "
            f"{fmt_rate(t['stopped_failures'])} of the ACT's failures and {fmt_rate(t['false_stops'])} of its successes. "
            f"The study's own rollouts of the same seed, score u: threshold {study['threshold']:.4g}, failures warned "
            f"{fmt_rate(study['warned_failures'])}, successes stopped {fmt_rate(study['false_stops'])}.",
        ]  # fmt: skip
    lines += [
        "",
        f"{len(seeds)} seeds (each its own {cfg.n_demos} demos from "
        f"{'perturbed' if perturb_steps(cfg.env) else 'nominal'} starts, {cfg.n_test} test and "
        f"{cfg.n_validation} validation starts); means over seeds with 95 % t-intervals. The stop: at most "
        f"{cfg.false_stop_rate:g} of the successful validation episodes cross the threshold; a seed without a "
        "stop level (too few successful validation episodes) stops nothing and counts as run. The point of no "
        "return: the first handover from which the expert, given "
        + (
            "the episode's own steps left"
            if cfg.recovery_steps is None
            else f"{cfg.recovery_steps} steps (past the horizon if need be)"
        )
        + ', recovers from no later handover either; "before their point of no return" is a share of the '
        "failures that reach one (a seed with none is left out of that mean). Actor: LeRobot "
        f"`{cfg.actor_type}` {json.dumps(cfg.actor_fields)}, {cfg.actor_steps} steps, batch {cfg.actor_batch_size}.",
        "",
        f"Made by: `{command}`",
    ]
    md = "\n".join(lines) + "\n"
    (cfg.output_dir / "results.md").write_text(md)
    summary = {
        "chosen": chosen,
        "stop_rule": stop_rule,
        "through_lerobot": through or [],
        "command": command, "cpu_kernels": kernels, "n_seeds": len(seeds),
        "actor": {"type": cfg.actor_type, "fields": cfg.actor_fields, "steps": cfg.actor_steps,
                  "batch_size": cfg.actor_batch_size},
        "seeds": seeds,
    }  # fmt: skip
    (cfg.output_dir / "results.json").write_text(json.dumps(summary, indent=2))
    plot(cfg, seeds, cfg.output_dir / "judge.png")
    print(md)
    return summary


def plot(cfg, seeds: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(cfg.actors), figsize=(5 * len(cfg.actors), 3.6), squeeze=False)
    for ax, name in zip(axes[0], cfg.actors, strict=True):
        for score in SCORES + DERIVED_RULES:
            entries = [s["actors"][name]["scores"].get(score) for s in seeds]
            if any(e is None for e in entries):
                continue
            xs = ["max", *[str(h) for h in cfg.matched_horizons]]
            keys = ["auroc_max", *[f"auroc_first_{h}" for h in cfg.matched_horizons]]
            ys = [defined_mean([e[k] for e in entries]) for k in keys]
            ax.plot(xs, ys, marker="o", label=score)
        ax.axhline(0.5, color="gray", lw=0.8, ls=":")
        ax.set_ylim(0.3, 1.0)
        ax.set_xlabel("episode max / first k steps")
        ax.set_ylabel("AUROC for the actor's failure")
        ax.set_title(f"{ACTOR_TITLES[name]} acting ({len(seeds)} seeds)", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def tuning_summary(folder) -> str:
    """The actor configs tried on tuning seeds (every sub-folder of `folder` with results), side by side:
    the actor's and the BC head's success on the same seeds and demos, and the score AUROCs at 20 steps."""
    from pathlib import Path

    rows = [
        "# Tuning the actor on tuning seeds (far from every reported seed)",
        "",
        "| run | actor fields | steps | seeds | actor success | BC head success | actor − BC (points) "
        "| AUROC first 20 steps: u / u_intent / kNN |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for run in sorted(p for p in Path(folder).iterdir() if (p / "results.json").is_file()):
        summary = json.loads((run / "results.json").read_text())
        seeds = summary["seeds"]
        actor = [100 * s["actors"]["actor"]["success"] for s in seeds]
        bc = [100 * s["actors"]["bc"]["success"] for s in seeds]
        p = paired_summary(actor, bc)
        aucs = [
            defined_mean([s["actors"]["actor"]["scores"][k]["auroc_first_20"] for s in seeds])
            for k in ("u_bc", "u_intent", "knn")
        ]
        config = summary.get("actor", {})
        rows.append(
            f"| [{run.name}]({run.name}/results.md) | `{json.dumps(config.get('fields', {}))}` | "
            f"{config.get('steps', '?')} | {len(seeds)} | {np.mean(actor):.1f} | {np.mean(bc):.1f} | "
            f"{p['mean_diff']:+.1f} | " + " / ".join(f"{a:.2f}" for a in aucs) + " |"
        )
    return "\n".join(rows) + "\n"
