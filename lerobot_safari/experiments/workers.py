"""Worker processes of the studies: one torch thread each, quiet logging, no per-episode "Map" bars."""

import logging
import os

from lerobot_safari.kernels import PINNED_KERNELS  # set by the studies' console scripts before torch starts
from lerobot_safari.quiet import silence_dataset_progress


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
