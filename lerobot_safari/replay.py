"""The judge on recorded episodes: replay a LeRobotDataset of an actor's own runs through a SAFARI policy or a guard,
frame by frame in order, and read each episode's outcome from what was recorded. No sim needed.

u needs only the recorded observations; a score along the actor's chunk (`--score=intent`) runs the actor over the
frames in order, as it ran when they were recorded. An episode's outcome comes from (in this order of precedence)
an explicit list of failed episodes, a per-frame success column (solved if any frame says so, as lerobot-eval
counts `is_success`), or LeRobot's per-frame `intervention` column (`lerobot-rollout --strategy.type=dagger`,
safari-record's rollouts): a human takeover marks the episode as not solved alone, and its first intervention
frame as the step the person saw trouble; the replay then stops there (what follows is the person's, not the
actor's). Without any of them the outcome is unknown: the replay still shows where the judge would fire.
"""

from dataclasses import dataclass, field

import numpy as np
import torch
from lerobot.datasets import LeRobotDataset
from tqdm import tqdm

from lerobot_safari.evaluation import EpisodeResult, record_scores

INTERVENTION = "intervention"  # LeRobot's DAgger column (TeleopEvents.IS_INTERVENTION), one bool per frame


@dataclass
class RecordedOutcome:
    """What the recording says of one episode: solved (None: unknown) and the first frame a person took over."""

    episode: int
    solved: bool | None
    trouble_step: int | None = None
    frames: int = 0


@dataclass
class OutcomeSource:
    """Where outcomes come from: `failed` episode indices (every other episode solved), a per-frame `success_key`
    (e.g. `next.success`), or the per-frame `intervention_key` column; see the module docstring."""

    failed: list[int] | None = None
    success_key: str | None = None
    intervention_key: str = INTERVENTION
    episodes: list[int] | None = field(default=None)  # a subset of the dataset's episodes (default: all)


def frame_column(dataset: LeRobotDataset, key: str) -> np.ndarray:
    """One per-frame column of the dataset as a flat numpy array, in frame order."""
    if key not in dataset.meta.features:
        raise KeyError(f"the dataset has no column {key!r}; its features are {sorted(dataset.meta.features)}")
    return np.asarray(dataset.hf_dataset.with_format("numpy")[key]).reshape(len(dataset.hf_dataset), -1)[:, 0]


def episode_rows(dataset: LeRobotDataset) -> dict[int, np.ndarray]:
    """Frame rows of each episode, in order."""
    index = frame_column(dataset, "episode_index").astype(int)
    return {int(e): np.flatnonzero(index == e) for e in np.unique(index)}


def recorded_outcomes(dataset: LeRobotDataset, source: OutcomeSource) -> list[RecordedOutcome]:
    """Each chosen episode's outcome as the recording gives it (`OutcomeSource`)."""
    rows = episode_rows(dataset)
    chosen = sorted(rows) if source.episodes is None else list(source.episodes)
    unknown = sorted(set(chosen) - set(rows)) + sorted(set(source.failed or []) - set(rows))
    if unknown:
        raise ValueError(f"episodes {unknown} are not in the dataset (it has episodes 0..{max(rows)})")
    success = frame_column(dataset, source.success_key) if source.success_key else None
    has_intervention = source.intervention_key in dataset.meta.features
    intervention = frame_column(dataset, source.intervention_key) if has_intervention else None
    outcomes = []
    for episode in chosen:
        r = rows[episode]
        took_over = np.flatnonzero(intervention[r]) if intervention is not None else np.array([], dtype=int)
        trouble = int(took_over[0]) if len(took_over) else None
        if source.failed is not None:
            solved = episode not in source.failed
        elif success is not None:
            solved = bool(np.any(success[r])) and trouble is None
        elif intervention is not None:
            solved = trouble is None
        else:
            solved = None
        outcomes.append(RecordedOutcome(episode, solved, trouble, len(r)))
    return outcomes


def frame_batch(item: dict, keys) -> dict[str, torch.Tensor]:
    """The policy inputs of one dataset item as a batch of one (as lerobot-eval hands them to a policy)."""
    missing = [k for k in keys if k not in item]
    if missing:
        raise KeyError(f"the policy reads {missing}, which the dataset does not hold (it has {sorted(item)})")
    return {k: item[k].unsqueeze(0) for k in keys}


@torch.no_grad()
def replay(
    policy, preprocessor, dataset: LeRobotDataset, outcomes: list[RecordedOutcome], progress: bool = True
):
    """Each episode's per-step score, from its recorded frames fed in order to `policy` (a SAFARI policy or a guard,
    no stop): a list of `EpisodeResult` (seed = the episode index, success = solved alone, length = frames
    replayed: up to the first intervention). An episode of unknown outcome has success False: use `outcomes`."""
    rows = episode_rows(dataset)
    keys = list(policy.config.input_features)
    results = []
    for outcome in tqdm(outcomes, desc="replaying", unit="episode", leave=False, disable=not progress):
        policy.reset()
        end = outcome.trouble_step if outcome.trouble_step is not None else outcome.frames
        result = EpisodeResult(outcome.episode, bool(outcome.solved), 0, None, False)
        for row in rows[outcome.episode][:end]:
            batch = preprocessor(frame_batch(dataset[int(row)], keys))
            policy.select_action(batch, stop=False)
            result.uncertainty.append(float(policy.last_uncertainty[0]))
            record_scores(result, getattr(policy, "last_scores", None), 0)
        result.length = len(result.uncertainty)
        results.append(result)
    return results


def first_crossing(trace: list[float], level) -> int | None:
    """The first step whose score exceeds `level` (None: never, or no level): one level, or one per step (a
    band; past its end, its last value). An infinite level never fires."""
    if level is None:
        return None
    trace = np.asarray(trace, dtype=float)
    levels = np.asarray(level, dtype=float)
    if levels.ndim:
        if not len(levels):
            return None
        levels = np.concatenate([levels, np.full(max(0, len(trace) - len(levels)), levels[-1])])[: len(trace)]
    above = np.flatnonzero(trace > levels)
    return int(above[0]) if len(above) else None
