"""The quickstart: record demos, train and calibrate SAFARI, compare hybrid acting with plain BC.

Per training seed: its own expert demos (nominal starts) plus held-out demos for calibration; SAFARI
trained in-process on the LeRobotDataset; the same networks evaluated with beta > 0 (eq. 1) and beta = 0
(plain BC) on the same reserved test seeds, started after `perturb_steps` random actions.
"""

import json
import logging
import shutil
import sys
import time
from concurrent.futures import as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from tqdm import tqdm

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.configs import TEST_SEED_COUNT, TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.evaluation import EpisodeResult, failure_prediction_scores, rollout_policy
from lerobot_safari.experiments.plots import plot_uncertainty_by_outcome
from lerobot_safari.experiments.stats import auroc, defined_mean, mean_and_se, paired_summary
from lerobot_safari.experiments.workers import cpu_kernels, init_worker
from lerobot_safari.quiet import worker_pool
from lerobot_safari.record.loop import record_expert_episodes, record_features
from lerobot_safari.training import (
    calibrate_policy,
    load_frames,
    load_transitions,
    make_policy_for_dataset,
    train_policy,
)

REPO_ID = "local/safari_quickstart"


@dataclass
class QuickstartConfig:
    # Everything (dataset, policies, results, plot) goes here.
    output_dir: Path = Path("outputs/quickstart")
    # The task; its perturb_steps apply to the test episodes only (demos start from the nominal reset).
    env: SafariFetchPickPlaceEnv = field(default_factory=lambda: SafariFetchPickPlaceEnv(perturb_steps=10))
    policy: SafariConfig = field(default_factory=lambda: SafariConfig(device="cpu"))
    # Training demos per seed: 20 is where BC is far from saturated on this task (platform.md: ~60-70 percent).
    n_demos: int = 20
    # Held-out demos per seed, never trained on, for calibrating the thresholds.
    n_heldout: int = 4
    # Sized to fit ~5 min on 2 cores (docs/results/quickstart/); every comparison is paired on the same
    # networks and starts, so fewer steps lower both sides alike. Table I's sizes are in configs/.
    n_seeds: int = 3
    n_test: int = 40
    train_steps: int = 2000
    batch_size: int = 64
    seed: int = 0
    # The active round: half of the n_demos asked for by the robot (SAFARI's gate) vs all passive, and the
    # ZERO control (the expert takes over at step 0 of a perturbed start), on the same test starts.
    active_round: bool = True
    # The active round's gate policy: trained for active_train_steps on the initial demos and retrained after
    # every active_retrain_every new demos (10 = once, on the 10 initial ones); then each method's final policy
    # (active_final_train_steps), as Table I does.
    active_train_steps: int = 1500
    active_final_train_steps: int = 2000
    active_retrain_every: int = 10
    # Worker processes (one training seed each, one torch thread each): 2 uses both cores of a small machine.
    workers: int = 2

    def __post_init__(self):
        for name in ("n_demos", "n_heldout", "n_seeds", "n_test", "train_steps", "batch_size", "workers"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.n_seeds * self.n_test > TEST_SEED_COUNT:
            raise ValueError(
                f"n_seeds x n_test = {self.n_seeds * self.n_test} test starts exceed the {TEST_SEED_COUNT} reserved "
                "test seeds (each training seed has its own test set)"
            )


def record_quickstart_demos(cfg: QuickstartConfig, root: Path, k: int) -> None:
    """Training seed k's n_demos + n_heldout expert episodes from nominal starts, seeds
    cfg.seed + k (n_demos + n_heldout) onwards (the episodes one dataset for all seeds would give seed k)."""
    if root.exists():
        shutil.rmtree(root)
    per_seed = cfg.n_demos + cfg.n_heldout
    demo_env = SafariFetchPickPlaceEnv(episode_length=cfg.env.episode_length)
    dataset = LeRobotDataset.create(REPO_ID, demo_env.fps, record_features(demo_env), root, demo_env.type)
    try:  # a throw-away dataset, remade by every run: saved as LeRobot saves, finalized once
        record_expert_episodes(
            demo_env,
            dataset,
            make_expert(demo_env.type),
            per_seed,
            seeds=range(cfg.seed + k * per_seed, TEST_SEED_START),
            task="Pick up the cube and place it at the goal.",
            durable=False,
        )
    finally:
        dataset.finalize()


def run_seed(cfg: QuickstartConfig, k: int, test_seeds: list[int]) -> dict:
    """Record the demos of training seed k, train, calibrate, save and evaluate (hybrid and BC) its policy."""
    root = cfg.output_dir / "datasets" / f"seed{k}"
    record_quickstart_demos(cfg, root, k)
    train_eps = list(range(cfg.n_demos))
    heldout_eps = list(range(cfg.n_demos, cfg.n_demos + cfg.n_heldout))
    meta = LeRobotDatasetMetadata(REPO_ID, root=root)
    # Normalization stats from the training episodes only.
    policy, pre, post = make_policy_for_dataset(cfg.policy, meta, seed=cfg.seed + k, train_episodes=train_eps)
    data = load_transitions(REPO_ID, root, train_eps, cfg.policy, pre)
    history = train_policy(
        policy, data, cfg.train_steps, cfg.batch_size, seed=cfg.seed + k, progress=cfg.workers == 1
    )
    calibration = calibrate_policy(
        policy,
        load_frames(REPO_ID, root, train_eps, cfg.policy, pre),
        load_frames(REPO_ID, root, heldout_eps, cfg.policy, pre),
    )
    policy_dir = cfg.output_dir / f"policy_seed{k}"
    policy.save_pretrained(policy_dir)
    pre.save_pretrained(policy_dir)
    post.save_pretrained(policy_dir)
    runs = {
        method: rollout_policy(policy, pre, post, cfg.env, test_seeds, progress=False, beta=beta)
        for method, beta in (("hybrid", policy.config.beta), ("bc", 0.0))
    }
    return {
        "seed": k,
        "train_episodes": train_eps,
        "heldout_episodes": heldout_eps,
        "final_losses": history[-1],
        "calibration": calibration,
        "policy_dir": str(policy_dir),
        "episodes": {m: [r.to_dict() for r in rs] for m, rs in runs.items()},
        "success": {m: float(np.mean([r.success for r in rs])) for m, rs in runs.items()},
        "failure_prediction": {m: failure_prediction_scores(rs) for m, rs in runs.items()},
        "auroc_max_u": {
            m: auroc([max(r.uncertainty) for r in rs], [not r.success for r in rs]) for m, rs in runs.items()
        },
    }


def seed_result(cfg: QuickstartConfig, k: int) -> dict:
    """Training seed k on its own test starts (hybrid and BC share them: the comparison is paired)."""
    test_seeds = list(range(TEST_SEED_START + k * cfg.n_test, TEST_SEED_START + (k + 1) * cfg.n_test))
    result = run_seed(cfg, k, test_seeds)
    return {**result, "test_seeds": [test_seeds[0], test_seeds[-1]], "beta": cfg.policy.beta}


def _seed_in_worker(cfg: QuickstartConfig, k: int) -> dict:
    init_worker(logging.WARNING)
    return seed_result(cfg, k)


def results_table(seeds: list[dict]) -> str:
    lines = [
        "| method | success (mean ± SE over seeds) | predicted failures | actual failures | F1 | AUROC max-u |",
        "|---|---|---|---|---|---|",
    ]
    for method in ("hybrid", "bc"):
        mean, se = mean_and_se([100 * s["success"][method] for s in seeds])
        predicted = sum(s["failure_prediction"][method]["predicted_failures"] for s in seeds)
        failures = sum(s["failure_prediction"][method]["failures"] for s in seeds)
        f1 = defined_mean([s["failure_prediction"][method]["f1"] for s in seeds])
        roc = defined_mean([s["auroc_max_u"][method] for s in seeds])
        label = f"hybrid (beta={seeds[0]['beta']})" if method == "hybrid" else "BC (beta=0)"
        lines.append(
            f"| {label} | {mean:.1f} ± {se:.1f} % | {predicted} | {failures} | {f1:.2f} | {roc:.2f} |"
        )
    return "\n".join(lines)


def active_round_config(cfg: QuickstartConfig):
    """A small Table I (experiments.demos): pl, zero and al at N = n_demos, half of them asked for."""
    from lerobot_safari.experiments.demos import ExperimentConfig

    n_heldout = min(2, cfg.n_demos // 2 - 1) if cfg.n_demos >= 4 else 1
    return ExperimentConfig(
        env=cfg.env, policy=cfg.policy, methods=["pl", "zero", "al"], n_demos=cfg.n_demos,
        initial_demos=max(n_heldout + 2, cfg.n_demos // 2), n_heldout=n_heldout,
        retrain_every=cfg.active_retrain_every, train_steps=cfg.active_train_steps,
        final_train_steps=cfg.active_final_train_steps, n_seeds=cfg.n_seeds, n_test=cfg.n_test,
        output_dir=cfg.output_dir / "active_round", work_dir=cfg.output_dir / "active_round_work",
    )  # fmt: skip


def _active_seed_in_worker(experiment, k: int, made_by: str) -> int:
    from lerobot_safari.experiments.demos.run import run_and_save_seed

    init_worker(logging.WARNING)
    return run_and_save_seed(experiment, k, made_by)


def run_all_seeds(cfg: QuickstartConfig, made_by: str) -> tuple[list[dict], dict | None]:
    """Every seed of both parts as jobs of one pool of `workers` processes, the longest (the active round's)
    first, so that both cores stay busy to the end; each seed's result is the same in or out of a worker.
    Then the active round's table from its seed files (`run_experiment` finds every seed done)."""
    from lerobot_safari.experiments.demos import run_experiment

    experiment = active_round_config(cfg) if cfg.active_round else None
    if cfg.workers == 1:
        seeds = [seed_result(cfg, k) for k in tqdm(range(cfg.n_seeds), desc="seeds", unit="seed")]
    else:
        with worker_pool(cfg.workers) as pool:
            jobs = (  # the longest first
                [pool.submit(_active_seed_in_worker, experiment, k, made_by) for k in range(cfg.n_seeds)]
                if experiment is not None
                else []
            )
            futures = [pool.submit(_seed_in_worker, cfg, k) for k in range(cfg.n_seeds)]
            for job in tqdm(as_completed([*jobs, *futures]), total=len(jobs) + len(futures), desc="seeds"):
                job.result()
            seeds = [f.result() for f in futures]
    if experiment is None:
        return seeds, None
    print("Active round: half of the demos asked for by the robot (al) vs all passive (pl) vs ZERO")
    return seeds, run_experiment(experiment, made_by=made_by)


def run_quickstart(cfg: QuickstartConfig) -> dict:
    start = time.time()
    cfg.output_dir.mkdir(parents=True, exist_ok=True)
    seeds, active = run_all_seeds(cfg, " ".join(["safari-quickstart", *sys.argv[1:]]))
    paired = paired_summary(
        [100 * s["success"]["hybrid"] for s in seeds], [100 * s["success"]["bc"] for s in seeds]
    )
    summary = {
        "command": " ".join(["safari-quickstart", *sys.argv[1:]]),
        "config": {
            "n_demos": cfg.n_demos,
            "n_heldout": cfg.n_heldout,
            "n_seeds": cfg.n_seeds,
            "n_test": cfg.n_test,
            "train_steps": cfg.train_steps,
            "perturb_steps": cfg.env.perturb_steps,
            "beta": cfg.policy.beta,
            "planner": cfg.policy.planner,
            "threshold_reference": cfg.policy.threshold_reference,
            "heldout_quantile": cfg.policy.heldout_quantile,
            "failure_factor": cfg.policy.failure_factor,
        },
        "hybrid_minus_bc_points": paired,
        "cpu_kernels": cpu_kernels(),
        "seeds": seeds,
        "wall_s": time.time() - start,
    }
    (cfg.output_dir / "results.json").write_text(json.dumps(summary, indent=2))
    plot_uncertainty_by_outcome(
        [
            ([EpisodeResult(**e) for e in s["episodes"]["bc"]], s["calibration"]["failure_threshold"])
            for s in seeds
        ],
        cfg.output_dir / "uncertainty.png",
        f"SAFARI on Fetch pick-and-place, BC acting, {cfg.n_seeds} seeds x {cfg.n_test} test starts "
        f"({cfg.n_demos} demos)",
    )
    table = results_table(seeds)
    (cfg.output_dir / "results.md").write_text(table + "\n")
    print(table)
    print(
        f"hybrid - BC: {paired['mean_diff']:+.1f} ± {paired['se']:.1f} points "
        f"(95% CI {paired['ci95_low']:+.1f} .. {paired['ci95_high']:+.1f}; "
        f"{paired['wins']} wins / {paired['ties']} ties / {paired['losses']} losses over {cfg.n_seeds} seeds)"
    )
    if active is not None:
        summary["active_round"] = active
        (cfg.output_dir / "results.json").write_text(json.dumps(summary, indent=2))
        print(f"where the robot asked for help: {cfg.output_dir / 'active_round' / 'query_steps.png'}")
    print(f"results: {cfg.output_dir / 'results.json'}")
    print(f"plot: {cfg.output_dir / 'uncertainty.png'}")
    print(f"made by: {summary['command']}  ({summary['wall_s']:.0f} s)")
    logging.info("quickstart done in %.0f s", summary["wall_s"])
    return summary
