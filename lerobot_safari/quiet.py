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
