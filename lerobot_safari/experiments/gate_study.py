"""Where does each gate ask? Query-step distributions and recording speed of every recording method.

For one task: record the initial passive demos once, then run the active phase once per gate setting from
a copy of them (same seeds, same initial policy schedule), and report per gate: the distribution of query
steps (share at step 0, median, quartiles), demos per active episode, expert frames, failed takeovers, and
the time split between training and episodes; plus passive and DART recording speed (episodes/s).
Resumable: a gate whose result file exists is skipped.
"""

import copy
import json
import logging
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from lerobot.envs.configs import EnvConfig

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.configs import TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.experiments.made_by import made_by
from lerobot_safari.record.active import ActiveConfig, run_sim_active
from lerobot_safari.record.durable import DurableRecorder
from lerobot_safari.record.loop import record_expert_episodes

# (name, ActiveConfig overrides): the gate settings compared.
GATE_SETTINGS = {
    "uncertainty": {"gate": "uncertainty"},
    "uncertainty_grace5": {"gate": "uncertainty", "grace_steps": 5},
    "uncertainty_start_x2": {"gate": "uncertainty", "start_relative": 2.0},
    "zero": {"gate": "zero"},
    "random": {"gate": "random"},
    "ensemble": {"gate": "ensemble"},
    "oracle": {"gate": "oracle"},
}


@dataclass
class GateStudyConfig:
    study: str = "gates"  # the study this config runs (`safari-experiment --config_path=...`)
    # The task; its perturb_steps apply to the active episodes (the initial demos start nominally).
    env: EnvConfig = field(default_factory=lambda: SafariFetchPickPlaceEnv(perturb_steps=10))
    policy: SafariConfig = field(default_factory=lambda: SafariConfig(device="cpu"))
    # Initial passive demos (the last `n_heldout` calibrate) and robot-requested demos per gate.
    initial_demos: int = 10
    n_heldout: int = 2
    active_demos: int = 10
    retrain_every: int = 1
    train_steps: int = 3000
    # Gate settings to run (keys of GATE_SETTINGS); default: all.
    gates: list[str] = field(default_factory=lambda: list(GATE_SETTINGS))
    # Episodes timed for passive and DART recording speed.
    speed_episodes: int = 10
    output_dir: Path = Path("docs/results/active_gates")
    work_dir: Path = Path("outputs/active_gates")
    seed: int = 0

    def __post_init__(self):
        unknown = sorted(set(self.gates) - set(GATE_SETTINGS))
        if unknown:
            raise ValueError(f"gates {unknown} are unknown; choose from {sorted(GATE_SETTINGS)}")


def record_initial(cfg: GateStudyConfig, root: Path) -> float:
    """The shared initial demos (nominal starts); returns passive recording speed in episodes/s."""
    import dataclasses

    nominal = dataclasses.replace(cfg.env, perturb_steps=0)
    if root.exists():
        shutil.rmtree(root)
    recorder = DurableRecorder.create("local/gate_study", root, nominal)
    started = time.perf_counter()
    try:
        record_expert_episodes(
            nominal,
            recorder,
            make_expert(nominal.type),
            cfg.initial_demos,
            range(cfg.seed, TEST_SEED_START),
            "t",
        )
    finally:
        recorder.close()
    return cfg.initial_demos / (time.perf_counter() - started)


def recording_speed(cfg: GateStudyConfig, mode: str, root: Path) -> float:
    """Episodes/s of passive or DART recording (durable commits included) of `speed_episodes` demos."""
    if root.exists():
        shutil.rmtree(root)
    recorder = DurableRecorder.create("local/speed", root, cfg.env)
    started = time.perf_counter()
    try:
        summary = record_expert_episodes(
            cfg.env,
            recorder,
            make_expert(cfg.env.type),
            cfg.speed_episodes,
            range(500, TEST_SEED_START),
            "t",
            mode,
        )
    finally:
        recorder.close()
    shutil.rmtree(root)
    return summary.saved / (time.perf_counter() - started)


def run_gate(cfg: GateStudyConfig, name: str, initial_root: Path) -> dict:
    work = cfg.work_dir / cfg.env.type / name
    if work.exists():
        shutil.rmtree(work)
    root = work / "demos"
    shutil.copytree(initial_root, root)
    active = ActiveConfig(
        **GATE_SETTINGS[name],
        solved_reference=0,  # the gates as the study compared them: the held-out demos' threshold
        retrain_every=cfg.retrain_every,
        train_steps=cfg.train_steps,
        n_heldout=cfg.n_heldout,
    )
    started = time.perf_counter()
    summary = run_sim_active(
        copy.deepcopy(cfg.policy),
        active,
        cfg.env,
        "local/gate_study",
        root,
        work / "active",
        cfg.active_demos,
        cfg.seed,
    )
    wall = time.perf_counter() - started
    steps = np.array([e.query_step for e in summary.episodes if e.query_step is not None], dtype=float)
    lengths = [e.length for e in summary.episodes]
    return {
        "gate": name,
        "settings": GATE_SETTINGS[name],
        "demos_added": summary.demos_added,
        "active_episodes": summary.tries,
        "no_query_episodes": summary.no_query,
        "failed_takeovers": summary.failed_takeovers,
        "expert_frames": summary.expert_frames,
        "query_steps": steps.astype(int).tolist(),
        "query_at_step0": float(np.mean(steps == 0)) if len(steps) else float("nan"),
        "query_step_quartiles": np.quantile(steps, [0.25, 0.5, 0.75]).tolist() if len(steps) else None,
        "episode_steps": int(sum(lengths)),
        "train_s": summary.timings["train_s"],
        "episodes_s": summary.timings["episodes_s"],
        "active_episodes_per_s": summary.tries / summary.timings["episodes_s"],
        "wall_s": wall,
        "episodes": [asdict(e) for e in summary.episodes],
    }


def table(results: list[dict]) -> str:
    lines = [
        "| gate | demos / active episodes | no query | failed takeovers | expert frames | query at step 0 | "
        "query step q25 / median / q75 | train s | episodes s | active episodes/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        q = r["query_step_quartiles"]
        quart = f"{q[0]:.0f} / {q[1]:.0f} / {q[2]:.0f}" if q else "–"
        lines.append(
            f"| {r['gate']} | {r['demos_added']} / {r['active_episodes']} | {r['no_query_episodes']} | "
            f"{r['failed_takeovers']} | {r['expert_frames']} | {100 * r['query_at_step0']:.0f} % | {quart} | "
            f"{r['train_s']:.0f} | {r['episodes_s']:.1f} | {r['active_episodes_per_s']:.1f} |"
        )
    return "\n".join(lines)


def plot(results: list[dict], path: Path, title: str, horizon: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 1, figsize=(6, 1.3 * len(results) + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    bins = np.arange(0, horizon + 2) - 0.5
    for ax, r in zip(axes, results, strict=True):
        ax.hist(r["query_steps"], bins=bins, color="tab:blue")
        ax.set_ylabel(r["gate"], rotation=0, ha="right", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].set_title(title, fontsize=9)
    axes[-1].set_xlabel("query step (policy steps before the expert took over)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_gate_study(cfg: GateStudyConfig) -> list[dict]:
    out = cfg.output_dir / cfg.env.type
    out.mkdir(parents=True, exist_ok=True)
    initial = cfg.work_dir / cfg.env.type / "initial"
    speed_file = out / "recording_speed.json"
    if not speed_file.exists() or not initial.exists():
        passive_speed = record_initial(cfg, initial)
        speeds = {
            "passive_episodes_per_s": recording_speed(cfg, "passive", cfg.work_dir / "speed"),
            "dart_episodes_per_s": recording_speed(cfg, "dart", cfg.work_dir / "speed"),
            "initial_demos_episodes_per_s": passive_speed,
        }
        speed_file.write_text(json.dumps(speeds, indent=2))
    results = []
    for name in cfg.gates:
        path = out / f"{name}.json"
        if path.exists():
            results.append(json.loads(path.read_text()))
            continue
        logging.info("gate %s on %s", name, cfg.env.type)
        result = run_gate(cfg, name, initial)
        result["command"] = made_by()
        path.write_text(json.dumps(result, indent=2))
        results.append(result)
    speeds = json.loads(speed_file.read_text())
    md = (
        table(results)
        + "\n\n"
        + (
            f"Recording speed (episodes/s, durable commits included): passive {speeds['passive_episodes_per_s']:.2f}, "
            f"DART {speeds['dart_episodes_per_s']:.2f}; active episodes/s in the table exclude training.\n"
        )
    )
    command = made_by()
    (out / "results.md").write_text(f"{md}\nMade by: `{command}`\n")
    plot(results, out / "query_steps.png", f"{cfg.env.type}: query steps per gate", cfg.env.episode_length)
    print(md)
    return results
