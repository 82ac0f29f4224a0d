"""Per seed (resumable: a seed with a traces file is not simulated again): its own demos from perturbed starts,
the LeRobot actor and the SAFARI judge trained on the same demos, scored rollouts of each actor on the seed's
own test and validation starts, and each failure's point of no return; then the metrics from the traces."""

import json
import logging
import time
from functools import partial
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import make_env
from lerobot_safari.experiments.judge.actor import train_lerobot_policy
from lerobot_safari.experiments.judge.config import VALIDATION_SEED_START, JudgeStudyConfig
from lerobot_safari.experiments.judge.report import (
    analyze_seed,
    pooled_choice,
    tuning_choice,
    tuning_summary,
    write_report,
)
from lerobot_safari.experiments.judge.rollout import (
    expert_budget,
    expert_recovers,
    point_of_no_return,
    replay_env,
    scored_rollouts,
)
from lerobot_safari.experiments.judge.scores import SCORES
from lerobot_safari.experiments.judge.through_lerobot import guarded_through_lerobot
from lerobot_safari.experiments.launch import run_seeds
from lerobot_safari.experiments.made_by import made_by
from lerobot_safari.experiments.seeds import seed_policy
from lerobot_safari.experiments.workers import cpu_kernels, init_worker
from lerobot_safari.hub import write_policy_folder
from lerobot_safari.judge import RandomNetworkDistillation
from lerobot_safari.record.roles import Actor, BCHeadActor
from lerobot_safari.seeds import experiment_test_starts
from lerobot_safari.training import load_frames

REPO_ID = "local/safari_judge"


def starts(cfg: JudgeStudyConfig, k: int) -> tuple[list[int], list[int]]:
    """Seed k's own test starts and validation starts (the conformal stop's rollouts)."""
    validation = cfg.offset + VALIDATION_SEED_START + k * cfg.n_validation
    return experiment_test_starts(k, cfg.n_test, cfg.offset), list(
        range(validation, validation + cfg.n_validation)
    )


def padded(rows: list[list[float]]) -> np.ndarray:
    """Episodes of different lengths as one (episodes, longest) array, NaN past each episode's end."""
    out = np.full((len(rows), max(len(r) for r in rows)), np.nan, dtype=np.float32)
    for i, row in enumerate(rows):
        out[i, : len(row)] = row
    return out


def monotone_recovery(env, env_cfg, result: dict, recovery_steps: int | None) -> bool:
    """Whether the expert's recoverability along one failed episode is monotone (checked at every step)."""
    expert = make_expert(env_cfg.type)
    ok = [
        expert_recovers(env, env_cfg.type, expert, result["seed"], result["actions"], t,
                        expert_budget(env_cfg, t, recovery_steps))
        for t in range(len(result["actions"]) + 1)
    ]  # fmt: skip
    return all(a >= b for a, b in zip(ok[:-1], ok[1:], strict=True))


def episode_traces(prefix: str, results: list[dict]) -> dict[str, np.ndarray]:
    """Success, length and every score's per-step trace (NaN past each episode's end) of some rollouts."""
    out = {
        f"{prefix}_success": np.array([r["success"] for r in results]),
        f"{prefix}_length": np.array([r["length"] for r in results]),
    }
    for score in SCORES:
        out[f"{prefix}_{score}"] = padded([r["scores"][score] for r in results])
    return out


def failure_traces(cfg: JudgeStudyConfig, name: str, results: list[dict], replay) -> dict[str, np.ndarray]:
    """Per test episode its point of no return (-1: solved; -2: failed, but the expert recovers from its last
    state: no point of no return reached), and the monotonicity check of the first failures."""
    no_return = []
    for r in results:
        if r["success"]:
            no_return.append(-1)
            continue
        step = point_of_no_return(cfg.env, r["seed"], r["actions"], cfg.recovery_steps, replay)
        no_return.append(-2 if step is None else step)
    checked = [r for r in results if not r["success"]][: cfg.monotone_checks]
    return {
        f"{name}_test_no_return": np.array(no_return),
        f"{name}_monotone_checked": np.array(len(checked)),
        f"{name}_monotone_ok": np.array(
            sum(monotone_recovery(replay, cfg.env, r, cfg.recovery_steps) for r in checked)
        ),
    }


def fit_rnd(cfg: JudgeStudyConfig, train_states, seed: int) -> RandomNetworkDistillation:
    """The rnd score's networks for one seed, fit on its judge's training states."""
    rnd = RandomNetworkDistillation(train_states.shape[-1], cfg.rnd_hidden_dims, cfg.rnd_out_dim, seed=seed)
    rnd.fit(train_states, cfg.rnd_steps, cfg.rnd_batch_size, cfg.rnd_lr, seed=seed)
    return rnd


def simulate_seed(cfg: JudgeStudyConfig, k: int) -> dict[str, np.ndarray]:
    """Train seed k's actor and judge, roll out every actor with every score, and return the traces."""
    from lerobot_safari.modeling_safari_guard import load_part

    start = time.time()
    root = cfg.seed_work(k)
    demo_seeds = range(cfg.offset + 20_000 + k * 1000, 2**31 - 1)
    trained = seed_policy(
        cfg.env, cfg.judge, root / "demos", REPO_ID, cfg.n_demos, cfg.n_heldout, demo_seeds, cfg.judge_steps, seed=k
    )  # fmt: skip
    judge, judge_pre = trained.policy, trained.preprocessor
    # kept as a LeRobot policy folder: `safari-guard --judge.path=` takes it with the actor's folder
    write_policy_folder(judge, judge_pre, trained.postprocessor, root / "judge")
    t_judge = time.time() - start
    train_frames = load_frames(REPO_ID, root / "demos", trained.train_episodes, judge.config, judge_pre)
    train_states = judge.policy_state(train_frames).detach()
    rnd = fit_rnd(cfg, train_states, seed=k)
    out: dict[str, np.ndarray] = {}
    actors = {}
    if "actor" in cfg.actors:
        folder, losses = train_lerobot_policy(
            cfg.actor_type, cfg.actor_fields, REPO_ID, root / "demos", trained.train_episodes, cfg.actor_steps,
            cfg.actor_batch_size, seed=k, output_dir=root / "actor",
        )  # fmt: skip
        out["actor_loss"] = np.array(losses, dtype=np.float32)
        actors["actor"] = Actor(*load_part(folder))
    if "bc" in cfg.actors:
        actors["bc"] = BCHeadActor(judge, trained.preprocessor, trained.postprocessor)
    t_actor = time.time() - start - t_judge
    test_starts, validation_starts = starts(cfg, k)
    envs = [make_env(cfg.env) for _ in range(max(cfg.n_test, cfg.n_validation))]  # reused by every rollout
    replay = replay_env(cfg.env, cfg.recovery_steps)
    try:
        for name, actor in actors.items():
            for split, seeds in (("test", test_starts), ("validation", validation_starts)):
                results = scored_rollouts(
                    actor, judge, judge_pre, train_states, cfg.env, seeds, envs, rnd, cfg.spread_samples
                )
                out.update(episode_traces(f"{name}_{split}", results))
                if split == "test":
                    out.update(failure_traces(cfg, name, results, replay))
    finally:
        for env in [*envs, replay]:
            env.close()
    out["test_starts"] = np.array(test_starts)
    out["validation_starts"] = np.array(validation_starts)
    out["seconds"] = np.array(
        [t_judge, t_actor, time.time() - start - t_judge - t_actor]
    )  # judge, actor, rollouts
    return out


def traces_path(cfg: JudgeStudyConfig, k: int) -> Path:
    return cfg.output_dir / f"traces_seed{k}.npz"


def save_seed(cfg: JudgeStudyConfig, k: int) -> int:
    """Simulate seed k unless its traces exist; write them atomically."""
    path = traces_path(cfg, k)
    if not path.exists():
        traces = simulate_seed(cfg, k)
        tmp = path.with_name(path.stem + ".tmp.npz")
        np.savez_compressed(tmp, **traces)
        tmp.replace(path)
    return k


def _seed_in_worker(cfg: JudgeStudyConfig, k: int) -> int:
    init_worker(logging.WARNING)  # one torch thread, in this process or a worker's
    return save_seed(cfg, k)


def run_judge_study(cfg: JudgeStudyConfig) -> dict:
    """Every seed (`workers` processes, one thread each), then the metrics and the report from the traces."""
    cfg.output_dir.mkdir(parents=True, exist_ok=True)
    todo = [k for k in cfg.seeds() if not traces_path(cfg, k).exists()]
    workers = 1 if len(todo) <= 1 else cfg.workers
    jobs = run_seeds(partial(_seed_in_worker, cfg), todo, cfg.launcher, workers, cfg.submitit, "judge")
    for _, result in tqdm(jobs, total=len(todo), desc="judge study seeds", unit="seed"):
        result()
    seeds = []
    for k in cfg.seeds():
        with np.load(traces_path(cfg, k)) as stored:
            result = analyze_seed(cfg, k, dict(stored))
        (cfg.output_dir / f"seed{k}.json").write_text(json.dumps(result, indent=2))
        seeds.append(result)
    through = []
    for k in cfg.lerobot_eval_seeds if "actor" in cfg.actors else []:
        path = cfg.output_dir / f"lerobot_eval_seed{k}.json"
        if not path.exists():
            path.write_text(json.dumps(guarded_through_lerobot(cfg, k, starts(cfg, k)[0]), indent=2))
        through.append(json.loads(path.read_text()))
    summary = write_report(cfg, seeds, made_by(), cpu_kernels(), through)
    # a tuning run: the committed rules' picks, the judge and the stop rule (`tuning_choice`)
    if cfg.tune and "actor" in cfg.actors:
        choice = tuning_choice(seeds, cfg.false_stop_rate)
        (cfg.output_dir / "choice.json").write_text(json.dumps(choice, indent=2))
        pooled = pooled_choice(cfg.output_dir.parent, cfg.false_stop_rate)  # every task's tuning run so far
        (cfg.output_dir.parent / "choice.json").write_text(json.dumps(pooled, indent=2))
    if cfg.tune:  # every actor config tried on tuning seeds, side by side (one folder per run)
        (cfg.output_dir.parent / "results.md").write_text(tuning_summary(cfg.output_dir.parent))
    return summary
