"""Worker processes of the studies: one torch thread each, quiet logging, no per-episode "Map" bars."""

import logging
import os

from lerobot_safari_launch import PINNED_KERNELS  # set by the studies' console scripts before torch starts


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


def init_worker(level: int = logging.INFO) -> None:
    """Set up a (spawned) worker process as the main command sets up itself."""
    import torch

    torch.set_num_threads(1)
    logging.basicConfig(level=level)
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)  # the torchcodec fallback notice
    silence_dataset_progress()


def cpu_kernels() -> dict:
    """What chose this process's CPU kernels (stored with study results)."""
    import torch

    return {
        **{k: os.environ.get(k) for k in PINNED_KERNELS},
        "torch": torch.backends.cpu.get_cpu_capability(),
    }
