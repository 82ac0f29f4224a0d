"""Run a demonstrations experiment: per seed, the initial passive demos, every method's extra demos, one final
BC policy per method, its test; seeds in parallel processes, resumable per seed and per method."""

import copy
import dataclasses
import json
import logging
import os
import shutil
import time
from functools import partial
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig
from tqdm import tqdm

from lerobot_safari.envs.experts import make_expert
from lerobot_safari.evaluation import rollout_policy
from lerobot_safari.experiments.demos.config import (
    METHODS,
    REPO_ID,
    ExperimentConfig,
    active_config,
    check_reusable,
    demo_seed_start,
    own_test_seeds,
    run_settings,
    seed_runs,
)
from lerobot_safari.experiments.demos.report import markdown, plot, plot_query_steps, summarize
from lerobot_safari.experiments.headline import seed_files
from lerobot_safari.experiments.launch import run_seeds
from lerobot_safari.experiments.made_by import made_by
from lerobot_safari.experiments.workers import init_worker
from lerobot_safari.record.active import run_sim_active
from lerobot_safari.record.durable import DurableRecorder
from lerobot_safari.record.loop import record_expert_episodes
from lerobot_safari.training import load_transitions, make_policy_for_dataset, train_policy


def nominal(env_cfg: EnvConfig) -> EnvConfig:
    return dataclasses.replace(env_cfg, perturb_steps=0)


def record_passive(env_cfg: EnvConfig, root: Path, n: int, seeds: range, mode: str = "passive") -> float:
    """Append n expert demos (nominal starts) to the dataset at `root` (created if absent); returns seconds."""
    started = time.perf_counter()
    recorder = DurableRecorder.open(REPO_ID, root, env_cfg)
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
    config.beta = 0.0  # a BC policy: it acts with its BC head
    meta = LeRobotDatasetMetadata(REPO_ID, root=root)
    episodes = list(range(meta.total_episodes))
    policy, pre, post = make_policy_for_dataset(config, meta, seed=seed, train_episodes=episodes)
    data = load_transitions(REPO_ID, root, episodes, config, pre)
    train_policy(policy, data, cfg.final_train_steps, cfg.batch_size, seed=seed, progress=False)
    return policy, pre, post


def final_train_seed(k: int, method: str) -> int:
    """The seed of method's final training in experiment seed k: one per seed, shifted by the method's
    "train_seed_offset" (the noise-floor control), so that methods of a seed differ only in their demos."""
    return 1000 * k + 7 + METHODS[method][1].get("train_seed_offset", 0)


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


def run_seed(cfg: ExperimentConfig, k: int) -> dict:
    """One experiment: shared initial demos, then every run of the seed; each run's result is kept on disk:
    in the work folder (with its demos, so an interrupted active phase goes on) and in the seed's partial file
    beside the results (so a fresh checkout, or another machine, goes on from the runs finished)."""
    torch.set_num_threads(1)
    work = cfg.work_dir / str(cfg.results_dir).strip("/").replace("/", "_") / f"seed_{k:03d}"
    work.mkdir(parents=True, exist_ok=True)
    runs = seed_runs(cfg)
    base = demo_seed_start(cfg, k)
    started = time.perf_counter()
    initial_record_s = 0.0
    # Runs already in the seed's partial file (an interrupted invocation: it holds every run the result file
    # holds, and more) or result file (an earlier invocation with fewer methods) are kept.
    kept = next((p for p in (partial_file(cfg, k), seed_file(cfg, k)) if p.exists()), None)
    previous = json.loads(kept.read_text()) if kept else {}
    methods = dict(previous.get("methods", {}))

    def so_far() -> dict:
        return {
            "seed": k,
            "test_seeds": [own_test_seeds(cfg, k)[0], own_test_seeds(cfg, k)[-1]],
            "demo_seed_start": base,
            "methods": dict(methods),
            "initial_record_s": initial_record_s + previous.get("initial_record_s", 0.0),
            "wall_s": time.perf_counter() - started + previous.get("wall_s", 0.0),
        }

    for name, method, n_initial in runs:
        done = work / f"{name}.json"
        if name in methods:
            check_reusable(methods[name], cfg, name, kept)
            continue
        if done.exists():
            methods[name] = check_reusable(json.loads(done.read_text()), cfg, name, done)
            write_json(partial_file(cfg, k), so_far())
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
        write_json(done, result)
        shutil.rmtree(work / name)  # the datasets and checkpoints are large; the result is what we keep
        methods[name] = result
        write_json(partial_file(cfg, k), so_far())
    return so_far()


def seed_file(cfg: ExperimentConfig, k: int) -> Path:
    return cfg.results_dir / f"seed_{k:03d}.json"


def partial_file(cfg: ExperimentConfig, k: int) -> Path:
    """The runs of seed k finished so far, while the seed is under way (no table reads it; commit it with the
    results, and a later invocation anywhere runs only the seed's other runs)."""
    return cfg.results_dir / "partial" / f"seed_{k:03d}.json"


def write_json(path: Path, data: dict) -> None:
    """Write a result file whole or not at all (a kill mid-write leaves the previous one)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)


def seed_done(cfg: ExperimentConfig, k: int, wanted: set[str]) -> bool:
    path = seed_file(cfg, k)
    return path.exists() and wanted <= set(json.loads(path.read_text())["methods"])


def run_and_save_seed(cfg: ExperimentConfig, k: int, made_by: str) -> int:
    """Experiment seed k in a worker process, its result file written (what run_experiment runs per seed)."""
    cfg.results_dir.mkdir(parents=True, exist_ok=True)
    init_worker()
    result = run_seed(cfg, k)
    result["command"] = made_by
    write_json(seed_file(cfg, k), result)
    partial = partial_file(cfg, k)
    partial.unlink(missing_ok=True)
    if partial.parent.exists() and not any(partial.parent.iterdir()):
        partial.parent.rmdir()
    return k


def command() -> str:
    return made_by()


def run_experiment(cfg: ExperimentConfig, made_by: str | None = None) -> dict:
    """Run the missing seeds (in `workers` processes), then table, summary and figures from every seed on disk.
    `made_by`: the command recorded with the results (default: this process's command line)."""
    made_by = made_by or command()
    out = cfg.results_dir
    out.mkdir(parents=True, exist_ok=True)
    wanted = {name for name, _, _ in seed_runs(cfg)}
    todo = [k for k in cfg.experiment_seeds() if not seed_done(cfg, k, wanted)]
    if todo:
        logging.info(
            "%d experiment seeds to run (%d already done)", len(todo), len(cfg.experiment_seeds()) - len(todo)
        )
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

            job = partial(run_and_save_seed, cfg, made_by=made_by)
            for k, result in run_seeds(job, todo, cfg.launcher, cfg.workers, cfg.submitit, cfg.experiment):
                finished(k, result)
        if failed:
            raise RuntimeError(f"experiment seeds failed: {failed}")
    seeds = [s for s in seed_files(out) if wanted <= set(s["methods"])]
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
    if cfg.experiment in ("fig5a", "table2"):
        figure = out / f"{cfg.experiment}.png"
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
