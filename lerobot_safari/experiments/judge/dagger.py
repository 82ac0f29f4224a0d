"""Robot-gated DAgger for a LeRobot actor: the judge asks for help, the actor learns from the corrections.

Per seed: its own initial expert demos (nominal starts), the LeRobot actor (ACT) and the SAFARI judge trained on
the same ones (the judge calibrated on the held-out last `n_heldout`). Then every arm spends the same budget of
expert-controlled frames (`expert_frames`, failed takeovers included) on the seed's own active starts, the actor
is fine-tuned from its checkpoint on the initial demos plus the arm's new data (the same steps and seed for
every arm), and tested on the seed's own test starts (perturbed, as the active episodes):

    judge   the actor acts, the judge's uncertainty gate hands over to the expert (robot-gated; the data are the
            expert's takeovers, the full episodes kept with `intervention` as lerobot-rollout's dagger writes it)
    random  the actor acts, the expert takes over at a step drawn uniformly (a person watching, at random)
    zero    the expert demonstrates whole episodes from the same perturbed starts (ZERO)
    pl      the expert demonstrates whole episodes from nominal starts, as the initial demos (passive)
    none    no new data, the same fine-tuning (the control for the fine-tuning itself)

A false alarm is a takeover in an episode that the actor, left alone from the same start, solves (found by
rolling the pre-fine-tuning actor out from each active start: the sims are deterministic).

    safari-experiment --config_path=configs/dagger_pick_place.yaml
"""

import copy
import json
import logging
import shutil
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig
from tqdm import tqdm

from lerobot_safari.calibration import frames_threshold, traces_step_reference
from lerobot_safari.envs.factory import nominal_starts, perturb_steps
from lerobot_safari.experiments.judge.actor import train_lerobot_policy
from lerobot_safari.experiments.judge.config import VALIDATION_SEED_START, ActorStudyConfig
from lerobot_safari.experiments.judge.rollout import scored_rollouts
from lerobot_safari.experiments.launch import run_seeds
from lerobot_safari.experiments.made_by import made_by
from lerobot_safari.experiments.seeds import seed_policy
from lerobot_safari.experiments.stats import paired_summary, t_interval
from lerobot_safari.experiments.workers import cpu_kernels, init_worker
from lerobot_safari.hub import write_policy_folder
from lerobot_safari.record.roles import Actor
from lerobot_safari.seeds import experiment_test_starts
from lerobot_safari.training import load_frames

REPO_ID = "local/safari_dagger"
# arm -> (the active phase's gate or None: no new data, its episodes from the active starts (else nominal))
ARMS = {
    "judge": ("uncertainty", True),
    "random": ("random", True),
    "zero": ("zero", True),
    "pl": ("zero", False),
    "none": (None, True),
}
GATE_THRESHOLDS = ("validation", "validation_frames", "validation_steps", "heldout")
ARM_TITLES = {
    "judge": "judge-gated takeovers (SAFARI asks)",
    "random": "random takeovers (a person watching)",
    "zero": "ZERO: full demos from the active starts",
    "pl": "PL: full demos from nominal starts",
    "none": "no new data (fine-tuning alone)",
}


@dataclass
class DaggerStudyConfig(ActorStudyConfig):
    study: str = "dagger"
    # Test and active starts after `env.perturb_steps` random actions; the initial demos (and PL's) from nominal
    # starts. The actor and the judge (not retrained) learn from the same `n_demos` initial demos; the judge is
    # calibrated on `n_heldout` more, never trained on.
    n_demos: int = 10
    n_heldout: int = 2
    finetune_steps: int = 2000
    # The judge's query threshold: "validation" the conformal level over the actor's own successful validation
    # rollouts (at most `false_alarm_rate` of them would have asked; as safari-guard calibrates its stop),
    # "validation_frames" the judge's own rule (u_thr x the heldout_quantile of u) over every frame of those
    # rollouts instead of its held-out demos (one odd episode moves it little, and a few successes suffice), or
    # "validation_steps" u judged against the u typical at that step of those rollouts (per policy step t:
    # max(the judge's own threshold, u_thr x the heldout_quantile of their u over steps t - step_window ..
    # t + step_window), as active.step_reference_window does with the held-out demos: a phase where u is high in
    # every episode, solved or not, does not ask by itself; on the stack's tuning seeds it asked earlier and
    # solved 13 percent against validation_frames' 33 percent), or
    # "heldout" the judge's own calibration on its held-out demos (the paper's gate). The default follows the
    # evidence (docs/guard.md): on the tuning seeds validation_frames solved +12 points over validation on both;
    # on the test seeds (a second attempt) +3.0 (t-CI -9.8 .. +15.8), with no seed short of the frame budget.
    gate_threshold: str = "validation_frames"
    step_window: int = 5  # validation_steps: the half-width of the per-step reference's window, in steps
    n_validation: int = 50
    false_alarm_rate: float = 0.1
    # Every arm's budget: frames the expert controls (the last episode may overrun it).
    expert_frames: int = 300
    max_tries: int = 200  # active episodes per arm at most (a gate that rarely asks stops here)
    arms: list[str] = field(default_factory=lambda: list(ARMS))
    # The results' folder: docs/results/<results_name>/dagger/<env type> (tune: <results_name>_tune/dagger/...).
    results_name: str = "judge"
    output_dir: Path | None = None  # set: that folder instead
    work_dir: Path = Path("outputs/dagger")

    def __post_init__(self):
        if self.output_dir is None:
            folder = f"{self.results_name}_tune" if self.tune else self.results_name
            self.output_dir = Path("docs/results") / folder / "dagger" / self.env.type
        self.output_dir, self.work_dir = Path(self.output_dir), Path(self.work_dir)
        super().__post_init__()
        if self.gate_threshold not in GATE_THRESHOLDS:
            raise ValueError(f"gate_threshold must be one of {GATE_THRESHOLDS}, got {self.gate_threshold!r}")
        if not 0 < self.false_alarm_rate < 1:
            raise ValueError(f"false_alarm_rate must be in (0, 1), got {self.false_alarm_rate}")
        unknown = sorted(set(self.arms) - set(ARMS))
        if unknown or not self.arms:
            raise ValueError(f"arms must be a non-empty subset of {list(ARMS)}, got {self.arms}")
        for name in ("finetune_steps", "expert_frames", "max_tries", "n_validation", "step_window"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    def test_starts(self, k: int) -> list[int]:
        return experiment_test_starts(k, self.n_test, self.offset)

    def validation_starts(self, k: int) -> list[int]:
        first = self.offset + VALIDATION_SEED_START + k * self.n_validation
        return list(range(first, first + self.n_validation))

    def active_start(self, k: int) -> int:
        """The first active episode's seed of experiment seed k (every arm the same starts: paired)."""
        return self.offset + 40_000 + k * 1000


def actor_success(folder: Path, env_cfg: EnvConfig, seeds: list[int]) -> list[bool]:
    """Whether the actor in this LeRobot policy folder, alone, solves each start."""
    from lerobot_safari.modeling_safari_guard import load_part

    if not seeds:
        return []
    actor = Actor(*load_part(folder))
    return [r["success"] for r in scored_rollouts(actor, None, None, None, env_cfg, seeds)]


def prepare_seed(cfg: DaggerStudyConfig, k: int, work: Path) -> dict:
    """Seed k's initial demos, judge and actor (kept in `work`; made once), and the actor's test before any
    new data."""
    done = work / "base.json"
    if done.exists():
        return json.loads(done.read_text())
    started = time.perf_counter()
    demo_seeds = range(cfg.offset + 20_000 + k * 1000, 2**31 - 1)
    trained = seed_policy(
        nominal_starts(cfg.env), cfg.judge, work / "initial", REPO_ID, cfg.n_demos, cfg.n_heldout, demo_seeds,
        cfg.judge_steps, seed=k,
    )  # fmt: skip
    write_policy_folder(trained.policy, trained.preprocessor, trained.postprocessor, work / "judge")
    judge_s = time.perf_counter() - started
    _, losses = train_lerobot_policy(
        cfg.actor_type, cfg.actor_fields, REPO_ID, work / "initial", trained.train_episodes, cfg.actor_steps,
        cfg.actor_batch_size, seed=k, output_dir=work / "actor",
    )  # fmt: skip
    actor_s = time.perf_counter() - started - judge_s
    successes = actor_success(work / "actor", cfg.env, cfg.test_starts(k))
    base = {
        "train_episodes": trained.train_episodes,
        "query_threshold": float(trained.policy.query_threshold),
        "actor_final_loss": float(np.mean(losses[-100:])),
        "success": float(np.mean(successes)),
        "test_successes": successes,
        "timings": {"judge_s": judge_s, "actor_s": actor_s, "test_s": time.perf_counter() - started - judge_s - actor_s},
    }  # fmt: skip
    done.write_text(json.dumps(base, indent=2))
    return base


def validation_threshold(cfg: DaggerStudyConfig, k: int, work: Path) -> dict:
    """The conformal query threshold over the actor's successful validation rollouts (episode-max u, the judge's
    score along its BC head); kept in `work` (made once)."""
    from lerobot_safari.calibration import conformal_threshold
    from lerobot_safari.modeling_safari_guard import load_part

    done = work / "validation.json"
    # A file from before the per-step rule has no traces: remade only where they are needed.
    stored = json.loads(done.read_text()) if done.exists() else {}
    if "frames_threshold" in stored and ("solved_u" in stored or cfg.gate_threshold != "validation_steps"):
        return stored
    judge, judge_pre, _ = load_part(work / "judge")
    actor = Actor(*load_part(work / "actor"))
    base = json.loads((work / "base.json").read_text())
    frames = load_frames(REPO_ID, work / "initial", base["train_episodes"], judge.config, judge_pre)
    train_states = judge.policy_state(frames).detach()
    results = scored_rollouts(actor, judge, judge_pre, train_states, cfg.env, cfg.validation_starts(k))
    solved = [np.asarray(r["scores"]["u_bc"], dtype=float) for r in results if r["success"]]
    out = {
        "threshold": conformal_threshold([u.max() for u in solved], cfg.false_alarm_rate),
        "frames_threshold": frames_threshold(solved, judge.config.u_thr, judge.config.heldout_quantile),
        "successes": len(solved),
        "episodes": len(results),
        "solved_u": [u.tolist() for u in solved],  # u per step of each successful episode (validation_steps)
    }
    done.write_text(json.dumps(out, indent=2))
    return out


def validation_step_reference(solved_u: list[list[float]], window: int, q: float) -> list[float] | None:
    """The u typical at each step of the actor's successful validation rollouts
    (`calibration.traces_step_reference`); None without a successful episode."""
    steps = traces_step_reference(solved_u, window, q)
    return None if steps is None else steps.tolist()


def query_threshold(
    cfg: DaggerStudyConfig, k: int, work: Path
) -> tuple[float | None, str, list[float] | None]:
    """The judge arm's fixed query threshold (None: the judge's own, from its held-out demos), where it came
    from, and the per-step reference of validation_steps (else None); too few successful validation episodes
    for the conformal level (none for the others) fall back to the judge's own."""
    if cfg.gate_threshold == "heldout":
        return None, "heldout", None
    levels = validation_threshold(cfg, k, work)
    if cfg.gate_threshold == "validation_steps":
        steps = validation_step_reference(levels["solved_u"], cfg.step_window, cfg.judge.heldout_quantile)
        if steps is None:
            return None, "heldout (no successful validation episode)", None
        return None, "validation_steps", steps
    threshold = levels["threshold" if cfg.gate_threshold == "validation" else "frames_threshold"]
    if not np.isfinite(threshold):
        return None, "heldout (too few successful validation episodes)", None
    return threshold, cfg.gate_threshold, None


def collect(cfg: DaggerStudyConfig, k: int, arm: str, work: Path, demos: Path) -> dict:
    """The arm's active phase on top of the initial demos at `demos`: its log's figures."""
    from lerobot_safari.modeling_safari_guard import load_part
    from lerobot_safari.record.active import ActiveConfig, run_sim_active
    from lerobot_safari.record.bundle import load_bundle_from_policy_path

    gate, perturbed = ARMS[arm]
    env = cfg.env if perturbed else nominal_starts(cfg.env)
    policy_acts = gate != "zero"
    threshold, source, steps = query_threshold(cfg, k, work) if gate == "uncertainty" else (None, None, None)
    active = ActiveConfig(
        gate=gate, retrain_every=0, n_heldout=cfg.n_heldout, expert_frames=cfg.expert_frames,
        max_tries=cfg.max_tries, train_steps=cfg.judge_steps,
        query_threshold=threshold, step_reference_window=cfg.step_window if steps else 0,
    )  # fmt: skip
    judge = load_bundle_from_policy_path(work / "judge") if policy_acts else None
    if steps:  # the gate's per-step reference: the actor's own successes, not the judge's held-out demos
        judge.step_reference, judge.step_reference_source = steps, "given"
    summary = run_sim_active(
        copy.deepcopy(cfg.judge), active, env, REPO_ID, demos, work / "arms" / arm / "active",
        num_demos=cfg.expert_frames, seed=cfg.active_start(k), pretrained=judge,
        actor=load_part(work / "actor") if policy_acts else None,
    )  # fmt: skip
    episodes = summary.episodes
    asked = [e for e in episodes if e.query_step is not None]
    # Would the actor alone have solved the starts where the expert took over?
    alone = actor_success(work / "actor", env, [e.seed for e in asked])
    false_alarms = int(sum(alone))
    out = {}
    if source:  # the judge's gate: the threshold it asked above
        judges_own = json.loads((work / "base.json").read_text())["query_threshold"]
        out = {
            "gate_threshold": cfg.gate_threshold,
            "query_threshold_from": source,
            "query_threshold": judges_own if threshold is None else threshold,
        }
        if steps:  # the gate's threshold at step t: max(query_threshold, u_thr x step_reference[t])
            out |= {"step_window": cfg.step_window, "step_reference": steps}
    return out | {
        "expert_frames": summary.expert_frames,
        "incomplete": summary.expert_frames < cfg.expert_frames,
        "tries": summary.tries,
        "takeovers": len(asked),
        "demos_added": summary.demos_added,
        "failed_takeovers": summary.failed_takeovers,
        "false_alarms": false_alarms,
        "false_alarms_per_100_episodes": 100 * false_alarms / max(summary.tries, 1),
        # episodes the actor failed without the expert being asked
        "missed_failures": sum(e.query_step is None and not e.success for e in episodes),
        "query_steps": [e.query_step for e in asked],
        "collect_s": summary.timings["episodes_s"],
    }


def run_arm(cfg: DaggerStudyConfig, k: int, arm: str, work: Path, base: dict) -> dict:
    """One arm of seed k: its new data, the actor fine-tuned on initial + new demos, its test (kept on disk)."""
    done = work / "arms" / f"{arm}.json"
    if done.exists() and not (arm == "judge" and stale_judge_arm(cfg, json.loads(done.read_text()))):
        return json.loads(done.read_text())
    folder = work / "arms" / arm
    if folder.exists():
        shutil.rmtree(folder)
    demos = folder / "demos"
    shutil.copytree(work / "initial", demos)
    out = {"arm": arm}
    if ARMS[arm][0] is None:
        out.update(expert_frames=0, incomplete=False, tries=0, takeovers=0, demos_added=0, false_alarms=0)
    else:
        out.update(collect(cfg, k, arm, work, demos))
    n_initial = cfg.n_demos + cfg.n_heldout
    total = LeRobotDatasetMetadata(REPO_ID, root=demos).total_episodes
    episodes = [*base["train_episodes"], *range(n_initial, total)]  # the held-out demos stay out
    started = time.perf_counter()
    train_lerobot_policy(
        cfg.actor_type, {}, REPO_ID, demos, episodes, cfg.finetune_steps, cfg.actor_batch_size,
        seed=1000 * k + 7, output_dir=folder / "actor", init_from=work / "actor",
    )  # fmt: skip
    out["finetune_s"] = time.perf_counter() - started
    successes = actor_success(folder / "actor", cfg.env, cfg.test_starts(k))
    out.update(trained_episodes=len(episodes), success=float(np.mean(successes)), test_successes=successes)
    done.write_text(json.dumps(out, indent=2))
    return out


def stale_judge_arm(cfg: DaggerStudyConfig, run: dict | None) -> bool:
    """Whether a stored judge arm was made with another gate_threshold rule (stored without one: heldout)."""
    if run is None:
        return False
    window = run.get("step_window") if cfg.gate_threshold == "validation_steps" else None
    return run.get("gate_threshold", "heldout") != cfg.gate_threshold or window not in (None, cfg.step_window)


def same_actor(stored: dict, made: dict) -> bool:
    """Whether a remade seed reproduces the stored one's judge and actor (training is seeded and runs on one
    thread, so a remake of the same code is exact): the same training episodes, judge threshold, actor loss and
    test outcomes."""
    keys = ("train_episodes", "query_threshold", "actor_final_loss", "test_successes")
    return all(stored[key] == made[key] for key in keys)


def seed_file(cfg: DaggerStudyConfig, k: int) -> Path:
    return cfg.output_dir / f"seed{k}.json"


def seed_done(cfg: DaggerStudyConfig, k: int) -> bool:
    if not seed_file(cfg, k).exists():
        return False
    arms = json.loads(seed_file(cfg, k).read_text())["arms"]
    return set(cfg.arms) <= set(arms) and not stale_judge_arm(cfg, arms.get("judge"))


def save_seed(cfg: DaggerStudyConfig, k: int) -> int:
    """Seed k (resumable per arm in its work folder); its result file written atomically."""
    init_worker(logging.WARNING)  # one torch thread, in this process or a worker's
    path = seed_file(cfg, k)
    stored = json.loads(path.read_text()) if path.exists() else {}
    arms = stored.get("arms", {})
    work = cfg.seed_work(k)
    if stale_judge_arm(cfg, arms.get("judge")):  # made with the other threshold rule: only that arm reruns
        arms.pop("judge")  # (run_arm remakes its work file too unless that one is already the new rule's)
    if all(a in arms for a in cfg.arms):
        return k
    started = time.perf_counter()
    base = stored.get("base")
    if not ((work / "base.json").exists() and (work / "actor").exists()):  # new, or its work folder is gone
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir(parents=True)
        if base is not None and not same_actor(base, prepare_seed(cfg, k, work)):  # the stored arms were
            logging.warning("seed %d: the remade actor differs from the stored one; every arm reruns", k)
            arms, base = {}, None  # fine-tuned from another actor
    base = base or prepare_seed(cfg, k, work)  # made above, or kept in the work folder
    for arm in cfg.arms:
        if arm not in arms:
            arms[arm] = run_arm(cfg, k, arm, work, base)
    result = {
        "seed": k,
        "test_starts": [cfg.test_starts(k)[0], cfg.test_starts(k)[-1]],
        "base": base,
        "arms": arms,
    }
    result["seconds"] = stored.get("seconds", 0.0) + time.perf_counter() - started
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(path)
    return k


def ci(values, scale: float = 100.0, digits: int = 1) -> str:
    x = scale * np.asarray(values, dtype=float)
    low, high = t_interval(x)
    return f"{x.mean():.{digits}f} ({low:.{digits}f} .. {high:.{digits}f})"


def dash(value: float) -> str:
    return "—" if not np.isfinite(value) else f"{value:.1f}"


def frames_per_point(seeds: list[dict], arm: str) -> float:
    """Expert frames spent per success point gained over the actor before fine-tuning (pooled over seeds)."""
    frames = np.mean([s["arms"][arm]["expert_frames"] for s in seeds])
    gain = 100 * np.mean([s["arms"][arm]["success"] - s["base"]["success"] for s in seeds])
    return float(frames / gain) if gain > 0 and frames > 0 else float("nan")


def summarize(cfg: DaggerStudyConfig, seeds: list[dict]) -> dict:
    arms = [a for a in cfg.arms if all(a in s["arms"] for s in seeds)]
    table = {}
    for arm in arms:
        runs = [s["arms"][arm] for s in seeds]
        success = [r["success"] for r in runs]
        table[arm] = {
            "success": float(np.mean(success)),
            "success_ci95": list(t_interval(success)),
            "gain_over_actor": paired_summary(
                [100 * x for x in success], [100 * s["base"]["success"] for s in seeds]
            ),
            "expert_frames": float(np.mean([r["expert_frames"] for r in runs])),
            "frames_per_point_gained": frames_per_point(seeds, arm),
            "false_alarms_per_100_episodes": float(np.mean([r.get("false_alarms_per_100_episodes", 0.0) for r in runs])),
            "tries": float(np.mean([r["tries"] for r in runs])),
            "takeovers": float(np.mean([r["takeovers"] for r in runs])),
            "mean_takeover_step": float(np.mean([q for r in runs for q in r.get("query_steps", [])] or [np.nan])),
            "incomplete_seeds": [s["seed"] for s, r in zip(seeds, runs, strict=True) if r["incomplete"]],
        }  # fmt: skip
    paired = {}
    if "judge" in arms:
        for other in arms:
            if other != "judge":
                paired[f"judge - {other}"] = paired_summary(
                    [100 * s["arms"]["judge"]["success"] for s in seeds],
                    [100 * s["arms"][other]["success"] for s in seeds],
                )
    return {
        "arms": table,
        "paired": paired,
        "actor_before": float(np.mean([s["base"]["success"] for s in seeds])),
    }


def arm_title(arm: str, cfg: DaggerStudyConfig) -> str:
    """The arm's table title; ZERO's says whether its active starts are perturbed (they are nominal, as PL's,
    when `env.perturb_steps` is 0)."""
    if arm != "zero":
        return ARM_TITLES[arm]
    starts = f"perturbed by {perturb_steps(cfg.env)} random actions" if perturb_steps(cfg.env) else "nominal"
    return f"{ARM_TITLES[arm]} ({starts})"


def markdown(cfg: DaggerStudyConfig, seeds: list[dict], summary: dict, command: str) -> str:
    before = [s["base"]["success"] for s in seeds]
    lines = [
        f"# Robot-gated DAgger for a LeRobot actor: {cfg.env.type}",
        "",
        f"The actor before any new data solves {ci(before)} % of its test starts. Every arm then spends "
        f"{cfg.expert_frames} expert frames; the actor is fine-tuned from its checkpoint ({cfg.finetune_steps} "
        "steps) on its initial demos plus the arm's new data.",
        "",
        "| arm | success % (t-CI) | gain over the actor before (points) | expert frames | frames per point gained "
        "| false alarms per 100 episodes | episodes | takeovers (mean step) | seeds short of the budget |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for arm, row in summary["arms"].items():
        g = row["gain_over_actor"]
        alarms = f"{row['false_alarms_per_100_episodes']:.1f}" if ARMS[arm][0] is not None else "—"
        lines.append(
            f"| {arm_title(arm, cfg)} | {ci([s['arms'][arm]['success'] for s in seeds])} | {g['mean_diff']:+.1f} "
            f"({g['ci95_low']:+.1f} .. {g['ci95_high']:+.1f}) | {row['expert_frames']:.0f} | "
            f"{dash(row['frames_per_point_gained'])} | {alarms} | {row['tries']:.1f} | "
            f"{row['takeovers']:.1f} ({dash(row['mean_takeover_step'])}) | "
            f"{len(row['incomplete_seeds'])} |"
        )
    if "judge" in summary["arms"]:
        judge = [s["arms"]["judge"] for s in seeds]
        fallback = sum(r.get("query_threshold_from", "heldout") != cfg.gate_threshold for r in judge)
        rule = {
            "validation": f"the conformal level over the actor's successful validation rollouts (at most "
            f"{cfg.false_alarm_rate:g} of them would have asked)",
            "validation_frames": "u_thr x the judge's held-out quantile of u over every frame of the actor's "
            "successful validation rollouts",
            "validation_steps": f"per step t, the larger of the judge's own threshold and u_thr x the judge's "
            f"held-out quantile of u over the actor's successful validation rollouts at steps t ± {cfg.step_window} "
            "(the judge's own thresholds below)",
            "heldout": "the judge's own calibration on its held-out demos (the paper's gate)",
        }[cfg.gate_threshold]
        lines += [
            "",
            f"The judge's query threshold: {rule}; per seed "
            + ", ".join(f"{r.get('query_threshold', float('nan')):.3g}" for r in judge)
            + (f" ({fallback} seeds fell back to the judge's own: too few successful validation episodes)." if fallback else "."),
        ]  # fmt: skip
    if summary["paired"]:
        lines += [
            "",
            "| paired (points, per seed) | mean | 95 % t-CI | wins / ties / losses |",
            "|---|---|---|---|",
        ]
        for name, p in summary["paired"].items():
            lines.append(
                f"| {name} | {p['mean_diff']:+.1f} | {p['ci95_low']:+.1f} .. {p['ci95_high']:+.1f} | "
                f"{p['wins']} / {p['ties']} / {p['losses']} |"
            )
    lines += [
        "",
        f"{len(seeds)} seeds, each its own {cfg.n_demos} initial demos (+{cfg.n_heldout} held out for the judge's "
        f"threshold, nominal starts), active starts and {cfg.n_test} test starts (after {perturb_steps(cfg.env)} "
        "random actions). A false alarm: a takeover in an episode the actor alone solves from the same start. "
        f"Actor: LeRobot `{cfg.actor_type}` {json.dumps(cfg.actor_fields)}, {cfg.actor_steps} steps, batch "
        f"{cfg.actor_batch_size}.",
        "",
        f"Made by: `{command}`",
    ]
    return "\n".join(lines) + "\n"


def plot(summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    arms = list(summary["arms"])
    means = [100 * summary["arms"][a]["success"] for a in arms]
    low = [100 * summary["arms"][a]["success_ci95"][0] for a in arms]
    high = [100 * summary["arms"][a]["success_ci95"][1] for a in arms]
    errors = np.nan_to_num([np.subtract(means, low), np.subtract(high, means)])
    fig, ax = plt.subplots(figsize=(6, 3.4))
    ax.bar(arms, means, yerr=errors, capsize=4, color="#4c72b0")
    ax.axhline(100 * summary["actor_before"], color="gray", ls=":", label="actor before new data")
    ax.set_ylabel("test success (%)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_dagger_study(cfg: DaggerStudyConfig) -> dict:
    """Every seed (`workers` processes, one thread each; resumable per seed and arm), then the report."""
    cfg.output_dir.mkdir(parents=True, exist_ok=True)
    todo = [k for k in cfg.seeds() if not seed_done(cfg, k)]
    workers = 1 if len(todo) <= 1 else cfg.workers
    jobs = run_seeds(partial(save_seed, cfg), todo, cfg.launcher, workers, cfg.submitit, "dagger")
    for _, result in tqdm(jobs, total=len(todo), desc="dagger study seeds", unit="seed"):
        result()
    seeds = [json.loads(seed_file(cfg, k).read_text()) for k in cfg.seeds()]
    summary = summarize(cfg, seeds)
    command = made_by()
    md = markdown(cfg, seeds, summary, command)
    (cfg.output_dir / "results.md").write_text(md)
    stored = {"command": command, "cpu_kernels": cpu_kernels(), "n_seeds": len(seeds), **summary}
    (cfg.output_dir / "results.json").write_text(json.dumps(stored, indent=2))
    plot(summary, cfg.output_dir / "dagger.png")
    print(md)
    return stored
