"""Where a study's seeds run: in this process, in a pool of worker processes on this machine (`local`), or as
jobs of a cluster engine (`submitit`: Slurm, or submitit's local executor, which runs the same jobs as
processes here). Every seed writes its own result file, so a study resumes per seed whatever ran it.

    safari-experiment --config_path=configs/table1_pick_place.yaml --launcher=submitit \
        --submitit.partition=cpu --submitit.timeout_min=240 --submitit.cpus_per_task=1
"""

import logging
from collections.abc import Callable, Iterator
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path

from lerobot_safari.quiet import worker_pool

LAUNCHERS = ("local", "submitit")


@dataclass
class SubmititConfig:
    """Each seed as one job of submitit (used with launcher=submitit)."""

    # "slurm", "local" (submitit's local executor: the same jobs as processes on this machine), or None: Slurm
    # where `sbatch` is on PATH, the local executor elsewhere.
    cluster: str | None = None
    folder: Path = Path("outputs/submitit")  # job scripts, pickled jobs and their logs
    partition: str | None = None  # Slurm partition (None: the cluster's default)
    timeout_min: int = 240  # per seed; the longest seeds here (nut-peg Table I) take ~25 min on one core
    cpus_per_task: int = 1  # every seed runs one torch thread
    mem_gb: float = 8.0
    array_parallelism: int = 64  # Slurm: at most this many seeds at once
    poll_s: float = 5.0  # how often the launcher looks for finished jobs

    def __post_init__(self):
        self.folder = Path(self.folder)
        if self.cluster not in (None, "slurm", "local"):
            raise ValueError(f"submitit.cluster must be 'slurm', 'local' or null, got {self.cluster!r}")
        for name in ("timeout_min", "cpus_per_task", "array_parallelism"):
            if getattr(self, name) < 1:
                raise ValueError(f"submitit.{name} must be >= 1, got {getattr(self, name)}")


def check_launcher(launcher: str) -> None:
    if launcher not in LAUNCHERS:
        raise ValueError(f"launcher must be one of {list(LAUNCHERS)}, got {launcher!r}")


def submitit_executor(cfg: SubmititConfig, name: str):
    import submitit

    executor = submitit.AutoExecutor(folder=cfg.folder / name, cluster=cfg.cluster)
    params = {"timeout_min": cfg.timeout_min, "cpus_per_task": cfg.cpus_per_task, "mem_gb": cfg.mem_gb}
    params |= {"name": name, "slurm_array_parallelism": cfg.array_parallelism}
    if cfg.partition is not None:
        params["slurm_partition"] = cfg.partition
    executor.update_parameters(**params)
    return executor


def run_seeds(
    job: Callable[[int], object],
    seeds: list[int],
    launcher: str,
    workers: int,
    submitit: SubmititConfig,
    name: str,
) -> Iterator[tuple[int, Callable]]:
    """Run `job(k)` for every seed k (a picklable callable: a module-level function or a `functools.partial` of
    one) and yield (k, result) as each finishes, where `result()` returns what the job returned or raises what
    it raised, so that the caller decides whether one failed seed stops the others. local: in this process
    when workers == 1, else a pool of `workers` spawned processes."""
    check_launcher(launcher)
    if launcher == "submitit":
        from submitit.helpers import as_completed as jobs_completed

        executor = submitit_executor(submitit, name)
        jobs = executor.map_array(job, seeds)
        by_id = {job.job_id: k for job, k in zip(jobs, seeds, strict=True)}
        logging.info(
            "%d seeds submitted as jobs %s (logs: %s)", len(jobs), list(by_id), submitit.folder / name
        )
        for done in jobs_completed(jobs, poll_frequency=submitit.poll_s):
            yield by_id[done.job_id], done.result
    elif workers == 1:
        for k in seeds:
            yield k, lambda k=k: job(k)
    else:
        with worker_pool(workers) as pool:
            futures = {pool.submit(job, k): k for k in seeds}
            for future in as_completed(futures):
                yield futures[future], future.result
