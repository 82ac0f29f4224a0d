"""Table I and Fig. 5A/5C: do demonstrations the robot asks for train a better policy than passive ones?

An experiment is one seed (the paper, Sec. IV.A): its own initial passive demos, then every method adds
demos until each has the same count N, one BC policy per method is trained on its N demos (SAFARI's BC
head, beta = 0, so that only the data differs), and every method of the seed is tested on the seed's own
test starts (perturbed, as in the original experiments). Methods:

- pl: N passive expert demos from the nominal reset (Passive Learning);
- pl_retrain: pl's demos, its final policy trained from another seed (the noise floor of a paired
  comparison: how often, and by how much, one training of the same data beats another);
- dart: the extra demos recorded with DART noise on the executed action (labels stay clean);
- zero: the expert takes over at step 0 of a perturbed start (the ZERO control: "see the test starts");
- al: SAFARI's uncertainty gate (Active Learning, Sec. III.C), and its variants (al_grace5, al_start_x2,
  al_restart: on a query the expert demonstrates the same instance from its start instead of taking over;
  al_pool: the budgeted gate, which asks for the least certain of every 4 instances the policy acted);
- random: the expert takes over at a uniformly random step (Random On-Policy);
- oracle: the expert takes over when |a_policy - a_expert| exceeds a margin (sim only: an upper bound for
  any gate).

Fig. 5A runs `al` with the share of active demos gamma = (N - initial) / N swept (gamma = 0 is PL).
Resumable: a seed whose result file exists is skipped, and within a seed a method whose result exists.
"""

import copy
import dataclasses
import json
import logging
import os
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig
from tqdm import tqdm

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.configs import TEST_SEED_COUNT, TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.evaluation import rollout_policy
from lerobot_safari.experiments.stats import mean_and_se, paired_summary, t_interval
from lerobot_safari.record.active import ActiveConfig, run_sim_active
from lerobot_safari.record.durable import DurableRecorder
from lerobot_safari.record.loop import record_expert_episodes
from lerobot_safari.training import load_transitions, make_policy_for_dataset, train_policy

# method -> how its extra demos are collected: ("passive" | "dart", {}) or ("active", ActiveConfig overrides);
# "train_seed_offset" in the dict shifts the final training's seed (default 0: every method of a seed alike).
METHODS = {
    "pl": ("passive", {}),
    "pl_retrain": ("passive", {"train_seed_offset": 1}),
    "dart": ("dart", {}),
    "zero": ("active", {"gate": "zero", "retrain_every": 0}),  # the policy never acts: no retraining
    "al": ("active", {"gate": "uncertainty"}),
    "al_grace5": ("active", {"gate": "uncertainty", "grace_steps": 5}),
    "al_start_x2": ("active", {"gate": "uncertainty", "start_relative": 2.0}),
    # The robot picks the instance (the gate), the expert demonstrates it whole from its start.
    "al_restart": ("active", {"gate": "uncertainty", "demo_from": "start"}),
    # The budgeted gate: the policy acts 4 instances, the expert demonstrates the least certain from its start.
    "al_pool": ("active", {"gate": "uncertainty", "demo_from": "start", "pool": 4}),
    # DAgger's relabelling: the policy's frames before the takeover join the demo, labelled by the expert.
    "al_relabel": ("active", {"gate": "uncertainty", "prefix": "relabel"}),
    # Each failed episode without a query lowers the query threshold by 20 % (a stalled gate recovers).
    "al_miss": ("active", {"gate": "uncertainty", "miss_decay": 0.8}),
    "random": ("active", {"gate": "random"}),
    "ensemble": ("active", {"gate": "ensemble"}),
    "oracle": ("active", {"gate": "oracle"}),
}
# (method, baseline) on the same demos with different training seeds: the noise floor of a paired comparison.
NOISE_FLOOR = ("pl_retrain", "pl")
EXPERIMENTS = ("table1", "fig5a")
DEMO_SEED_START = 10_000  # experiment seed k records its demos from seeds 10_000 + 1000 k onwards
TUNING_SEED_OFFSET = 1_000_000  # tuning experiments: demo and test seeds far from the reported ones
REPO_ID = "local/safari_table1"


@dataclass
class ExperimentConfig:
    # table1: every method at one N; fig5a: `gamma_method` at each gamma in `gammas` (and pl, gamma = 0).
    experiment: str = "table1"
    # The task; its perturb_steps apply to test and active episodes (passive demos start nominally).
    env: EnvConfig = field(default_factory=lambda: SafariFetchPickPlaceEnv(perturb_steps=10))
    policy: SafariConfig = field(default_factory=lambda: SafariConfig(device="cpu"))
    methods: list[str] = field(default_factory=lambda: ["pl", "dart", "zero", "al", "random", "oracle"])
    # N demos per method, the first `initial_demos` of them passive and shared (the last `n_heldout` of
    # those calibrate the gates; the final policies train on all N).
    n_demos: int = 20
    initial_demos: int = 10
    n_heldout: int = 2
    gammas: list[float] = field(default_factory=lambda: [0.0, 0.25, 0.5, 0.75, 0.9])
    # fig5a: the active method that collects the gamma share (al: SAFARI's gate; any active method of METHODS).
    gamma_method: str = "al"
    retrain_every: int = 1
    # Gradient steps of the gate's policy (each retraining) and of each method's final policy.
    train_steps: int = 3000
    final_train_steps: int = 3000
    batch_size: int = 64
    n_seeds: int = 20
    first_seed: int = 0
    n_test: int = 50
    # Tuning runs: demo and test seeds outside everything the reported tables use.
    tune: bool = False
    # Parallel worker processes (one experiment seed each, one torch thread each).
    workers: int = 1
    # A CI smoke run: 1 seed, few demos, tests and training steps.
    quick: bool = False
    output_dir: Path | None = None  # default: docs/results/<experiment>/<task>
    work_dir: Path = Path("outputs/experiments")

    def __post_init__(self):
        if self.quick:
            self.n_seeds, self.n_test, self.n_demos, self.initial_demos, self.n_heldout = 1, 4, 5, 3, 1
            self.train_steps = self.final_train_steps = 100
            self.gammas = [0.0, 0.4]
        if self.experiment not in EXPERIMENTS:
            raise ValueError(f"experiment must be one of {EXPERIMENTS}, got {self.experiment!r}")
        unknown = sorted(set(self.methods) - set(METHODS))
        if unknown:
            raise ValueError(f"methods {unknown} are unknown; choose from {sorted(METHODS)}")
        if not 0 < self.n_heldout < self.initial_demos <= self.n_demos:
            raise ValueError(
                "need 0 < n_heldout < initial_demos <= n_demos, got "
                f"n_heldout={self.n_heldout}, initial_demos={self.initial_demos}, n_demos={self.n_demos}"
            )
        if METHODS.get(self.gamma_method, ("",))[0] != "active":
            active = sorted(m for m, (kind, _) in METHODS.items() if kind == "active")
            raise ValueError(f"gamma_method must be one of {active}, got {self.gamma_method!r}")
        for g in self.gammas if self.experiment == "fig5a" else []:
            if not 0 <= g < 1 or self.n_demos - round(g * self.n_demos) <= self.n_heldout:
                raise ValueError(
                    f"gamma {g} must be in [0, 1) and leave more than n_heldout={self.n_heldout} of the "
                    f"{self.n_demos} demos passive"
                )
        if not self.tune and (self.first_seed + self.n_seeds) * self.n_test > TEST_SEED_COUNT:
            raise ValueError(
                f"seeds {self.first_seed}..{self.first_seed + self.n_seeds - 1} x n_test={self.n_test} exceed the "
                f"{TEST_SEED_COUNT} reserved test seeds (each experiment seed has its own test set)"
            )
        for name in ("n_seeds", "n_test", "train_steps", "final_train_steps", "workers"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    @property
    def results_dir(self) -> Path:
        if self.output_dir is not None:
            return self.output_dir
        sub = f"{self.experiment}_tune" if self.tune else self.experiment
        return Path("docs/results") / sub / self.env.type


def own_test_seeds(cfg: ExperimentConfig, k: int) -> list[int]:
    """Experiment seed k's own test starts: a disjoint block of the reserved range (tuning: far outside it)."""
    start = TEST_SEED_START + k * cfg.n_test
    if cfg.tune:
        start += TUNING_SEED_OFFSET
    return list(range(start, start + cfg.n_test))


def demo_seed_start(cfg: ExperimentConfig, k: int) -> int:
    return DEMO_SEED_START + 1000 * k + (2 * TUNING_SEED_OFFSET if cfg.tune else 0)


def nominal(env_cfg: EnvConfig) -> EnvConfig:
    return dataclasses.replace(env_cfg, perturb_steps=0)


def record_passive(env_cfg: EnvConfig, root: Path, n: int, seeds: range, mode: str = "passive") -> float:
    """Append n expert demos (nominal starts) to the dataset at `root` (created if absent); returns seconds."""
    started = time.perf_counter()
    if root.exists():
        recorder = DurableRecorder.resume(REPO_ID, root, env_cfg)
    else:
        recorder = DurableRecorder.create(REPO_ID, root, env_cfg)
    try:
        record_expert_episodes(env_cfg, recorder, make_expert(env_cfg.type), n, seeds, "t", mode)
    finally:
        recorder.close()
    return time.perf_counter() - started


def recorded_seeds(root: Path) -> list[int]:
    from lerobot.datasets import LeRobotDataset

    from lerobot_safari.record.durable import EPISODE_SEED

    data = LeRobotDataset(REPO_ID, root=root).hf_dataset
    return sorted({int(s) for s in np.asarray(data[EPISODE_SEED]).ravel()})


def train_final(cfg: ExperimentConfig, root: Path, seed: int):
    """SAFARI on every demo at `root` (normalization from them), acting with its BC head (beta = 0)."""
    config = copy.deepcopy(cfg.policy)
    meta = LeRobotDatasetMetadata(REPO_ID, root=root)
    episodes = list(range(meta.total_episodes))
    policy, pre, post = make_policy_for_dataset(config, meta, seed=seed, train_episodes=episodes)
    data = load_transitions(REPO_ID, root, episodes, config, pre)
    train_policy(policy, data, cfg.final_train_steps, cfg.batch_size, seed=seed, progress=False)
    policy.config.beta = 0.0
    return policy, pre, post


def final_train_seed(k: int, method: str) -> int:
    """The seed of method's final training in experiment seed k: one per seed, shifted by the method's
    "train_seed_offset" (the noise-floor control), so that methods of a seed differ only in their demos."""
    return 1000 * k + 7 + METHODS[method][1].get("train_seed_offset", 0)


def active_config(cfg: ExperimentConfig, overrides: dict) -> ActiveConfig:
    settings = {"retrain_every": cfg.retrain_every, **overrides}
    return ActiveConfig(
        **settings, train_steps=cfg.train_steps, batch_size=cfg.batch_size, n_heldout=cfg.n_heldout
    )


# SafariConfig fields that no run of these experiments reads: gates and tests act with the BC head (beta = 0),
# so the planner's settings do not enter a result (a change of their defaults keeps stored results valid).
UNUSED_POLICY_FIELDS = ("beta", "paper_planner", "plan_horizon", "failure_rule")


def unused_policy_field(name: str) -> bool:
    return name in UNUSED_POLICY_FIELDS or name.startswith("planner")


# SafariConfig fields that only the gate reads: a passive method's result does not depend on them, so that
# a new threshold for the active methods keeps the stored passive results (gamma = 0 of Fig. 5A, pl, dart).
GATE_POLICY_FIELDS = (
    "u_thr",
    "heldout_quantile",
    "threshold_reference",
    "failure_factor",
    "calibration_outlier_std",
)


def comparable(settings: dict | None) -> dict | None:
    """Settings without the policy fields that do not enter a result."""
    if not settings or not isinstance(settings.get("policy"), dict):
        return settings
    passive = settings.get("method", [None])[0] in ("passive", "dart")
    policy = {
        k: v
        for k, v in settings["policy"].items()
        if not unused_policy_field(k) and not (passive and k in GATE_POLICY_FIELDS)
    }
    return {**settings, "policy": policy}


def run_settings(cfg: ExperimentConfig, method: str) -> dict:
    """What a run's result depends on besides its seed: stored with it, checked when it is reused."""
    return {
        "env": dataclasses.asdict(cfg.env), "method": METHODS[method], "n_demos": cfg.n_demos,
        "n_heldout": cfg.n_heldout, "retrain_every": cfg.retrain_every, "train_steps": cfg.train_steps,
        "final_train_steps": cfg.final_train_steps, "batch_size": cfg.batch_size, "n_test": cfg.n_test,
        "tune": cfg.tune, "policy": json.loads(json.dumps(dataclasses.asdict(cfg.policy), default=str)),
    }  # fmt: skip


# Policy fields whose default changed what the code does when they were added: the value that reproduces the
# code before them. A result stored without the field was made with this value, not with today's default.
PRE_FIELD_VALUES = {"state_std_floor": 0.0, "calibration_outlier_std": 0.0}


def check_reusable(result: dict, cfg: ExperimentConfig, name: str, where: Path) -> dict:
    expected = comparable(json.loads(json.dumps(run_settings(cfg, result["method"]), default=str)))
    stored = comparable(result.get("settings"))
    if stored and isinstance(stored.get("policy"), dict):
        # A policy field added after the result was made is what the result was made with at the value that
        # reproduces the code before it (its default, unless PRE_FIELD_VALUES says otherwise).
        default = json.loads(json.dumps(dataclasses.asdict(SafariConfig()), default=str))
        before = {**default, **PRE_FIELD_VALUES}
        added = {k for k, v in expected["policy"].items() if k not in stored["policy"] and before.get(k) == v}
        expected = {**expected, "policy": {k: v for k, v in expected["policy"].items() if k not in added}}
    if stored != expected:
        differ = sorted(k for k in expected if (stored or {}).get(k) != expected[k])
        raise ValueError(
            f"{where} holds a result of {name!r} made with other settings ({', '.join(differ)}); rerun with the "
            "settings it was made with, or choose another --output_dir / --work_dir"
        )
    return result


def run_method(cfg: ExperimentConfig, k: int, method: str, initial: Path, n_initial: int, work: Path) -> dict:
    """Collect method's demos on top of a copy of the initial ones, train its final policy, test it.

    An active phase interrupted under the same settings (a session's end, a kill) continues where it stopped:
    its demos, full episodes, checkpoints and log are durable (`run_active` with resume). Passive runs,
    minutes long, start over."""
    kind, overrides = METHODS[method]
    overrides = {key: v for key, v in overrides.items() if key != "train_seed_offset"}
    root = work / "demos"
    extra = cfg.n_demos - n_initial
    settings = json.loads(json.dumps(run_settings(cfg, method), default=str))
    settings_file = work / "settings.json"
    resume = (
        kind == "active"
        and extra > 0
        and settings_file.exists()
        and json.loads(settings_file.read_text()) == settings
    )
    if resume:
        logging.info("seed %d: %s continues the active phase in %s", k, method, work)
    else:
        if work.exists():
            shutil.rmtree(work)
        shutil.copytree(initial, root)
        settings_file.write_text(json.dumps(settings, indent=2))
    base = demo_seed_start(cfg, k)
    timings = {"record_s": 0.0, "gate_train_s": 0.0, "active_episodes_s": 0.0}
    out = {"method": method, "initial_demos": n_initial, "extra_demos": extra, "resumed": resume}
    out["settings"] = settings
    initial_frames = LeRobotDatasetMetadata(REPO_ID, root=initial).total_frames
    if extra == 0 or kind in ("passive", "dart"):
        # Extra passive demos come from the seeds after the initial ones (the active episodes use the same).
        after = max(recorded_seeds(root)) + 1
        seeds = range(after, base + 1000)
        timings["record_s"] = record_passive(nominal(cfg.env), root, extra, seeds, kind) if extra else 0.0
        frames = LeRobotDatasetMetadata(REPO_ID, root=root).total_frames
        out.update(expert_frames=frames, expert_frames_spent=frames, tries=extra)
    else:
        summary = run_sim_active(
            copy.deepcopy(cfg.policy), active_config(cfg, overrides), cfg.env, REPO_ID, root, work / "active",
            extra, base, resume=resume,
        )  # fmt: skip
        if summary.demos_added < extra:
            # The gate asked too rarely (e.g. a threshold calibrated on one held-out demo). The run is still
            # trained and tested on what it has and kept, marked: the summary excludes its seed, by name.
            out["incomplete"] = (
                f"{method}: only {summary.demos_added} of {extra} demos after {summary.tries} tries"
            )
            logging.warning("seed %d: %s", k, out["incomplete"])
        meta = LeRobotDatasetMetadata(REPO_ID, root=root)
        steps = [e.query_step for e in summary.episodes if e.query_step is not None]
        timings["gate_train_s"] = summary.timings["train_s"]
        timings["active_episodes_s"] = summary.timings["episodes_s"]
        out.update(
            expert_frames=meta.total_frames,
            # every frame the expert controlled, failed takeovers included: what a person's time costs
            expert_frames_spent=initial_frames + summary.expert_frames,
            tries=summary.tries,
            no_query=summary.no_query,
            failed_takeovers=summary.failed_takeovers,
            # policy frames the expert labelled into the demos (active.prefix="relabel"), not controlled
            labeled_frames=summary.labeled_frames,
            query_steps=steps,
        )
        if overrides.get("pool"):  # did the budgeted gate ask for the instances its policy failed?
            screened = {e.seed: e for e in summary.episodes if e.query_step is None}
            chosen = [screened[e.seed] for e in summary.episodes if e.pool_of and e.seed in screened]
            out.update(
                screened=len(screened),
                screened_failed=sum(not e.success for e in screened.values()),
                asked_failed=sum(not e.success for e in chosen),
                asked=len(chosen),
            )
    out["demos"] = LeRobotDatasetMetadata(REPO_ID, root=root).total_episodes
    started = time.perf_counter()
    policy, pre, post = train_final(cfg, root, seed=final_train_seed(k, method))
    timings["final_train_s"] = time.perf_counter() - started
    started = time.perf_counter()
    results = rollout_policy(policy, pre, post, cfg.env, own_test_seeds(cfg, k), progress=False)
    timings["test_s"] = time.perf_counter() - started
    out.update(
        solved=int(sum(r.success for r in results)),
        n_test=len(results),
        success=float(np.mean([r.success for r in results])),
        test_successes=[bool(r.success) for r in results],
        timings=timings,
    )
    return out


def seed_runs(cfg: ExperimentConfig) -> list[tuple[str, str, int]]:
    """(run name, method, initial passive demos) of one experiment seed."""
    if cfg.experiment == "table1":
        return [(m, m, cfg.initial_demos) for m in cfg.methods]
    runs = []
    for g in cfg.gammas:
        n_initial = cfg.n_demos - round(g * cfg.n_demos)
        runs.append((f"gamma_{g:g}", "pl" if n_initial == cfg.n_demos else cfg.gamma_method, n_initial))
    return runs


def run_seed(cfg: ExperimentConfig, k: int) -> dict:
    """One experiment: shared initial demos, then every run of the seed; each run's result is kept on disk."""
    torch.set_num_threads(1)
    work = cfg.work_dir / str(cfg.results_dir).strip("/").replace("/", "_") / f"seed_{k:03d}"
    work.mkdir(parents=True, exist_ok=True)
    runs = seed_runs(cfg)
    base = demo_seed_start(cfg, k)
    started = time.perf_counter()
    initial_record_s = 0.0
    # Runs already in the seed's result file (an earlier invocation with fewer methods) are kept.
    previous = json.loads(seed_file(cfg, k).read_text()) if seed_file(cfg, k).exists() else {}
    methods = dict(previous.get("methods", {}))
    for name, method, n_initial in runs:
        done = work / f"{name}.json"
        if name in methods:
            check_reusable(methods[name], cfg, name, seed_file(cfg, k))
            continue
        if done.exists():
            methods[name] = check_reusable(json.loads(done.read_text()), cfg, name, done)
            continue
        initial = work / f"initial_{n_initial}"
        marker = initial.with_suffix(".done")
        if not marker.exists():
            if initial.exists():
                shutil.rmtree(initial)
            initial_record_s += record_passive(nominal(cfg.env), initial, n_initial, range(base, base + 1000))
            marker.write_text("")
        logging.info("seed %d: %s", k, name)
        result = run_method(cfg, k, method, initial, n_initial, work / name)
        result["gamma"] = (cfg.n_demos - n_initial) / cfg.n_demos
        tmp = done.with_suffix(".tmp")
        tmp.write_text(json.dumps(result, indent=2))
        os.replace(tmp, done)
        shutil.rmtree(work / name)  # the datasets and checkpoints are large; the result is what we keep
        methods[name] = result
    return {
        "seed": k,
        "test_seeds": [own_test_seeds(cfg, k)[0], own_test_seeds(cfg, k)[-1]],
        "demo_seed_start": base,
        "methods": methods,
        "initial_record_s": initial_record_s + previous.get("initial_record_s", 0.0),
        "wall_s": time.perf_counter() - started + previous.get("wall_s", 0.0),
    }


def seed_file(cfg: ExperimentConfig, k: int) -> Path:
    return cfg.results_dir / f"seed_{k:03d}.json"


def seed_done(cfg: ExperimentConfig, k: int, wanted: set[str]) -> bool:
    path = seed_file(cfg, k)
    return path.exists() and wanted <= set(json.loads(path.read_text())["methods"])


def _run_and_save(cfg: ExperimentConfig, k: int, made_by: str) -> int:
    logging.basicConfig(level=logging.INFO)
    result = run_seed(cfg, k)
    result["command"] = made_by
    path = seed_file(cfg, k)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, path)
    return k


def command() -> str:
    return " ".join(["safari-experiment", *sys.argv[1:]])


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
        "noise_floor": floor,
    }  # fmt: skip


def share_at_step0(steps: list[int]) -> float | None:
    return float(np.mean(np.asarray(steps) == 0)) if steps else None


def markdown(cfg: ExperimentConfig, summary: dict, seeds: list[dict]) -> str:
    shared = (
        f"{cfg.initial_demos} shared passive"
        if cfg.experiment == "table1"
        else "gamma_g: (1 - g) N passive, g N asked for by SAFARI's gate"
    )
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
    return "\n".join(lines)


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
    if cfg.experiment == "fig5a":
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


def run_experiment(cfg: ExperimentConfig, made_by: str | None = None) -> dict:
    """Run the missing seeds (in `workers` processes), then table, summary and figures from every seed on disk.
    `made_by`: the command recorded with the results (default: this process's command line)."""
    made_by = made_by or command()
    out = cfg.results_dir
    out.mkdir(parents=True, exist_ok=True)
    wanted = {name for name, _, _ in seed_runs(cfg)}
    todo = [k for k in range(cfg.first_seed, cfg.first_seed + cfg.n_seeds) if not seed_done(cfg, k, wanted)]
    if todo:
        logging.info("%d experiment seeds to run (%d already done)", len(todo), cfg.n_seeds - len(todo))
        # A seed that fails is reported at once and the others go on (hours of unattended work); the run
        # fails at the end, naming every failed seed.
        failed: dict[int, str] = {}
        with tqdm(total=len(todo), desc=f"{cfg.experiment} seeds", unit="seed") as bar:

            def finished(k: int, result) -> None:
                try:
                    result()
                except Exception as e:  # reported now with its seed, raised again at the end
                    logging.exception("experiment seed %d failed", k)
                    failed[k] = f"{type(e).__name__}: {e}"
                bar.update(1)

            if cfg.workers == 1:
                for k in todo:
                    finished(k, lambda k=k: _run_and_save(cfg, k, made_by))
            else:
                with ProcessPoolExecutor(cfg.workers, mp_context=get_context("spawn")) as pool:
                    futures = {pool.submit(_run_and_save, cfg, k, made_by): k for k in todo}
                    for future in as_completed(futures):
                        finished(futures[future], future.result)
        if failed:
            raise RuntimeError(f"experiment seeds failed: {failed}")
    seeds = [json.loads(p.read_text()) for p in sorted(out.glob("seed_*.json"))]
    seeds = [s for s in seeds if wanted <= set(s["methods"])]
    for s in seeds:  # a table is made only from results that this command reproduces
        for name, _, _ in seed_runs(cfg):
            check_reusable(s["methods"][name], cfg, name, seed_file(cfg, s["seed"]))
    incomplete = {
        s["seed"]: {n: m["incomplete"] for n, m in s["methods"].items() if "incomplete" in m} for s in seeds
    }
    incomplete = {k: v for k, v in incomplete.items() if v}
    seeds = [s for s in seeds if s["seed"] not in incomplete]
    if not seeds:
        raise RuntimeError(f"no complete experiment seed in {out} (incomplete: {incomplete})")
    summary = summarize(cfg, seeds)
    summary["excluded_seeds"] = incomplete
    summary["command"] = made_by
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    md = markdown(cfg, summary, seeds)
    (out / "results.md").write_text(f"{md}\n\nMade by: `{made_by}`\n")
    if cfg.experiment == "fig5a":
        figure = out / "fig5a.png"
    elif cfg.output_dir is None:  # Fig. 5C (normalized solved instances per method) has its own folder
        figure = out.parent.parent / ("fig5c_tune" if cfg.tune else "fig5c") / f"{cfg.env.type}.png"
    else:
        figure = out / "fig5c.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    plot(cfg, summary, seeds, figure)
    plot_query_steps(seeds, list(summary["methods"]), out / "query_steps.png", cfg.env.episode_length)
    print(md)
    print(f"results: {out}")
    return summary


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
