"""safari-report: where a guard would have fired on your robot's recorded episodes (no sim needed), or in a sim.

    safari-report --guard.path=outputs/guarded --episodes.repo_id=me/so101_runs --episodes.root=DIR \\
        --output_dir=outputs/report [--episodes.success_key=next.success | --episodes.failed='[3,7]']
    safari-report --guard.path=outputs/guarded --env.type=safari_fetch_pick_place --env.obs_layout=split \\
        --n_episodes=50 --output_dir=outputs/report      # the actor alone on test starts 1000.., as lerobot-eval

The guard's judge replays every recorded episode in order (`lerobot_safari.replay`; outcomes as safari-guard reads
them: a success column, a list of failed episodes, or LeRobot's `intervention` column, where a takeover marks the
episode as not solved alone and the replay ends at it). Written to --output_dir: `u_traces.png` (every episode's u
with the query and stop levels; the guard's own score where it stops on another, as the learned judge's failure
log-odds: report.json's `score` names it, its `u` and `max_u` hold it), `episodes/episode_<i>.png` (one per episode, the stop marked), and `report.json`
(per episode the step the guard would have stopped and asked; with outcomes, failures caught and successes stopped
with 95 % t-intervals over episodes). In a sim (`--env.type`, any LeRobot env type) the actor runs alone, never
stopped, on `--n_episodes` starts from `--seed` (1000: lerobot-eval's): the report says what the stop would have
caught on the episodes it runs. `--guard.path` may also be a calibrated SAFARI policy (it judges itself).
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig

from lerobot_safari.cli.common import run_cli
from lerobot_safari.cli.guard import PartPath, RecordedEpisodes


@dataclass
class ReportConfig:
    guard: PartPath = field(default_factory=PartPath)
    episodes: RecordedEpisodes = field(default_factory=RecordedEpisodes)
    # Or a sim: the actor's own episodes there, run to their end without a stop.
    env: EnvConfig | None = None
    n_episodes: int = 50
    seed: int = 1000
    output_dir: Path | None = None

    def __post_init__(self):
        if not self.guard.path:
            raise ValueError(
                "--guard.path is required: a safari-guard folder (or a calibrated SAFARI policy)"
            )
        if bool(self.episodes.repo_id) == (self.env is not None):
            raise ValueError(
                "give the actor's episodes either recorded (--episodes.repo_id=..., a LeRobotDataset) or in a "
                "sim (--env.type=...), one of the two"
            )
        if self.n_episodes < 1:
            raise ValueError(f"--n_episodes must be >= 1, got {self.n_episodes}")
        if self.output_dir is None:
            raise ValueError("--output_dir is required: the folder the report is written to")


def rate(flags: list[bool]) -> dict:
    """A proportion over episodes with its 95 % t-interval (None when no episode counts)."""
    from lerobot_safari.stats import t_interval

    if not flags:
        return {"count": 0, "n": 0, "rate": None, "ci95": None}
    low, high = t_interval(np.asarray(flags, dtype=float))
    return {"count": int(sum(flags)), "n": len(flags), "rate": float(np.mean(flags)), "ci95": [low, high]}


def summarize(episodes: list[dict], stop: float, query: float | None) -> dict:
    """The report's totals: where the guard fires, and against known outcomes what it catches."""
    known = [e for e in episodes if e["solved"] is not None]
    failures = [e for e in known if not e["solved"]]
    successes = [e for e in known if e["solved"]]
    return {
        "stop_level": stop, "query_level": query, "episodes": len(episodes),
        "would_stop": sum(e["stop_step"] is not None for e in episodes),
        "would_ask": sum(e["query_step"] is not None for e in episodes),
        "outcomes_known": len(known), "failures": len(failures), "successes": len(successes),
        "failures_caught": rate([e["stop_step"] is not None for e in failures]),
        "failures_warned": rate([e["query_step"] is not None for e in failures]),
        "successes_stopped": rate([e["stop_step"] is not None for e in successes]),
    }  # fmt: skip


SCORE_AXES = {
    "u": "u (judge's imagined uncertainty)",
    "learned": "failure log-odds (SAFARI's learned judge)",
}


def plot_traces(
    episodes: list[dict],
    stop: float,
    query: float | None,
    path: Path,
    title: str,
    band: list | None = None,
    score: str = "u",
) -> None:
    """Episodes' traces of the guard's score (failures red, successes green, unknown grey), the levels dashed
    (the stop's band, one level per step, where the guard has one), stops as crosses; a log axis where every
    value is positive (u and the other scores; not the learned judge's log-odds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    colors = {True: "tab:green", False: "tab:red", None: "tab:grey"}
    for e in episodes:
        ax.plot(e["u"], color=colors[e["solved"]], lw=1.0, alpha=0.8 if len(episodes) < 20 else 0.4)
        if e["stop_step"] is not None:
            ax.plot(e["stop_step"], e["u"][e["stop_step"]], "x", color="black", ms=6)
    if band:
        steps = max([len(band), *(len(e["u"]) for e in episodes)])
        levels = [band[min(t, len(band) - 1)] for t in range(steps)]
        ax.step(range(steps), levels, where="post", color="black", ls="--", lw=1, label="stop band")
    elif np.isfinite(stop):
        ax.axhline(stop, color="black", ls="--", lw=1, label=f"stop level {stop:.3g}")
    if query is not None and np.isfinite(query):
        ax.axhline(query, color="tab:orange", ls=":", lw=1.2, label=f"query level {query:.3g}")
    present = {e["solved"] for e in episodes}
    names = ((False, "failed"), (True, "solved"), (None, "outcome unknown"))
    handles = [plt.Line2D([], [], color=colors[k], label=n) for k, n in names if k in present]
    ax.legend(handles=[*ax.get_legend_handles_labels()[0], *handles], fontsize=7, loc="upper left")
    ax.set(xlabel="step", ylabel=SCORE_AXES.get(score, f"{score} (the guard's score)"), title=title)
    values = [x for e in episodes for x in e["u"]]
    if values and min(values) > 0:
        ax.set_yscale("log")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def report(cfg: ReportConfig) -> dict:
    from lerobot_safari.cli.guard import build_guard
    from lerobot_safari.evaluation import rollout_policy
    from lerobot_safari.modeling_safari_guard import load_part, resolve_folder
    from lerobot_safari.replay import RecordedOutcome, first_crossing, recorded_outcomes, replay

    folder = resolve_folder(cfg.guard.path)
    policy, pre, post = load_part(folder)
    if policy.config.type == "safari":
        policy, pre, post = build_guard(folder, folder)  # a SAFARI policy judges its own runs
    if cfg.env is not None:
        seeds = list(range(cfg.seed, cfg.seed + cfg.n_episodes))
        torch.manual_seed(cfg.seed)
        results = rollout_policy(policy, pre, post, cfg.env, seeds, stop_on_failure=False)
        outcomes = [RecordedOutcome(r.seed, r.success, None, r.length) for r in results]
        source = f"{cfg.env.type}, starts {seeds[0]}..{seeds[-1]}"
    else:
        dataset = cfg.episodes.load()
        outcomes = recorded_outcomes(dataset, cfg.episodes.source())
        results = replay(policy, pre, dataset, outcomes)
        source = cfg.episodes.repo_id
    stop = float(policy.failure_threshold)
    query = float(policy.query_threshold) if np.isfinite(policy.query_threshold) else None
    episodes = [
        {"episode": o.episode, "solved": o.solved, "frames": o.frames, "replayed": r.length,
         "trouble_step": o.trouble_step, "max_u": max(r.uncertainty) if r.uncertainty else None,
         "stop_step": first_crossing(r.uncertainty, policy.stop_levels(len(r.uncertainty))), "query_step": first_crossing(r.uncertainty, query),
         "u": r.uncertainty}
        for o, r in zip(outcomes, results, strict=True)
    ]  # fmt: skip
    out = Path(cfg.output_dir)
    (out / "episodes").mkdir(parents=True, exist_ok=True)
    band = policy.config.stop_band
    score = getattr(policy.config, "score", "u")  # a SAFARI policy judging itself: u
    plot_traces(
        episodes, stop, query, out / "u_traces.png", f"{source}: {len(episodes)} episodes", band, score
    )
    for e in episodes:
        name = {True: "solved", False: "failed", None: "outcome unknown"}[e["solved"]]
        plot_traces([e], stop, query, out / "episodes" / f"episode_{e['episode']:04d}.png",
                    f"episode {e['episode']} ({name})", band, score)  # fmt: skip
    summary = {**summarize(episodes, stop, query), "stop_band": band}
    data = {"guard": cfg.guard.path, "score": score, "episodes_from": source, "summary": summary,
            "episodes": episodes}  # fmt: skip
    (out / "report.json").write_text(json.dumps(data, indent=1))
    level = f"stop band {min(band):.4g} .. {max(band):.4g}" if band else f"stop level {stop:.4g}"
    lines = [f"{summary['would_stop']}/{len(episodes)} episodes would have been stopped ({level})"]
    if summary["outcomes_known"]:
        caught, stopped = summary["failures_caught"], summary["successes_stopped"]
        lines.append(
            f"failures caught {fmt(caught)} of {summary['failures']}; successes stopped {fmt(stopped)} of "
            f"{summary['successes']}"
        )
    print("\n".join([*lines, f"report: {out / 'report.json'}, traces: {out / 'u_traces.png'}"]))
    return data


def fmt(r: dict) -> str:
    if r["rate"] is None:
        return "n/a"
    low, high = r["ci95"]
    ci = f" ({100 * low:.0f}..{100 * high:.0f})" if np.isfinite(low) else ""
    return f"{100 * r['rate']:.0f} %{ci}"


@parser.wrap()
def report_cli(cfg: ReportConfig) -> None:
    report(cfg)


def main() -> None:
    run_cli("safari-report", report_cli)


if __name__ == "__main__":
    main()
