"""Quiet commands: no progress bar per committed or loaded episode (the datasets library's "Map" bars)."""


def silence_dataset_progress() -> None:
    """No "Map" progress bar per committed or loaded episode. `datasets.disable_progress_bars()` alone does not
    last: LeRobot's `SuppressProgressBars` re-enables the bars on exit. The datasets library's environment
    switch (HF_DATASETS_DISABLE_PROGRESS_BARS) has priority over both; it is read at import, so it is set here
    on the module that holds it."""
    import importlib
    import warnings

    import datasets

    hf_tqdm = importlib.import_module(
        "datasets.utils.tqdm"
    )  # the module (datasets.utils.tqdm is also a class)
    hf_tqdm.HF_DATASETS_DISABLE_PROGRESS_BARS = True
    datasets.disable_progress_bars()
    warnings.filterwarnings("ignore", message="Cannot enable progress bars")


# Set in the worker processes of a study's pool (`worker_pool`): their progress bars and progress lines stay off,
# so that the command shows one bar per job, its own (a bar given `disable=` explicitly asks `in_worker()`).
WORKER_ENV = {"TQDM_DISABLE": "1", "SAFARI_WORKER": "1"}


def in_worker() -> bool:
    """Whether this process is a worker of a study's pool (`worker_pool`): its bars and lines stay off."""
    import os

    return os.environ.get("SAFARI_WORKER") == "1"


def say(message: str) -> None:
    """A progress line for the user, written above any progress bar; silent in a study's worker process."""
    from tqdm import tqdm

    if not in_worker():
        tqdm.write(message)


def die_with_parent() -> None:
    """A pool worker's initializer: the kernel ends this process when the one that spawned it dies (Linux's
    PR_SET_PDEATHSIG), so that a study killed mid-run leaves no worker simulating on (and sharing the cores with
    the next run) until its seed ends. Elsewhere a no-op."""
    import ctypes
    import os
    import signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    parent = os.getppid()
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # 1: PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def worker_pool(workers: int):
    """A pool of `workers` spawned processes whose progress bars and lines are off (tqdm reads TQDM_DISABLE when
    a process imports it: the workers start with it set, this process keeps its own bars), each ended with this
    process (`die_with_parent`)."""
    import os
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    import tqdm  # noqa: F401  (imported here first, so this process's bars stay on)

    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=die_with_parent)
        # spawn the workers now, with the environment set (they start lazily on the first submit otherwise)
        for future in [pool.submit(os.getpid) for _ in range(workers)]:
            future.result()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return pool
