"""In-process training and calibration of SAFARI on a LeRobotDataset (used by the experiments).

`lerobot-train --policy.type=safari` trains the same `SafariPolicy.forward` through LeRobot's DataLoader.
For the many small trainings of an experiment this module instead materializes the dataset's items once
(LeRobotDataset with the policy's delta timestamps, so padding and episode boundaries are LeRobot's own),
normalizes them with the policy's preprocessor, and samples minibatches from memory.
"""

import logging
from dataclasses import dataclass

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor
from tqdm import trange

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.modeling_safari import OBS_STATE_IS_PAD, SafariPolicy
from lerobot_safari.processor_safari import make_safari_pre_post_processors


def policy_features_from_meta(meta: LeRobotDatasetMetadata) -> tuple[dict, dict]:
    """Input/output PolicyFeatures of a state-based dataset (observation.state -> action)."""
    for key in (OBS_STATE, ACTION):
        if key not in meta.features:
            raise ValueError(f"dataset {meta.repo_id} lacks the feature '{key}'; has {sorted(meta.features)}")
    state_shape = tuple(meta.features[OBS_STATE]["shape"])
    action_shape = tuple(meta.features[ACTION]["shape"])
    return (
        {OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=state_shape)},
        {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=action_shape)},
    )


def make_policy_for_dataset(config: SafariConfig, meta: LeRobotDatasetMetadata, seed: int):
    """A fresh SafariPolicy and its processors, with features and normalization stats from the dataset."""
    config.input_features, config.output_features = policy_features_from_meta(meta)
    torch.manual_seed(seed)
    policy = SafariPolicy(config)
    stats = {k: meta.stats[k] for k in (OBS_STATE, ACTION)}
    preprocessor, postprocessor = make_safari_pre_post_processors(config, dataset_stats=stats)
    return policy, preprocessor, postprocessor


@dataclass
class TransitionData:
    """All training items of some episodes, normalized: states (n, 2, D), pad mask (n, 2), actions (n, 1, A)."""

    states: Tensor
    is_pad: Tensor
    actions: Tensor

    def __len__(self) -> int:
        return self.states.shape[0]

    def batch(self, idx: Tensor) -> dict[str, Tensor]:
        return {OBS_STATE: self.states[idx], OBS_STATE_IS_PAD: self.is_pad[idx], ACTION: self.actions[idx]}


def load_transitions(
    repo_id: str, root, episodes: list[int], config: SafariConfig, preprocessor
) -> TransitionData:
    """Every frame of `episodes` as a training item (s_t, s_{t+1}, a_t), normalized by `preprocessor`."""
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    delta_timestamps = resolve_delta_timestamps(config, meta)
    dataset = LeRobotDataset(repo_id, root=root, episodes=episodes, delta_timestamps=delta_timestamps)
    items = [dataset[i] for i in range(len(dataset))]
    batch = {
        OBS_STATE: torch.stack([it[OBS_STATE] for it in items]),  # (n, 2, D)
        OBS_STATE_IS_PAD: torch.stack([it[OBS_STATE_IS_PAD] for it in items]),  # (n, 2)
        ACTION: torch.stack([it[ACTION] for it in items]),  # (n, 1, A)
    }
    batch = preprocessor(batch)
    return TransitionData(batch[OBS_STATE], batch[OBS_STATE_IS_PAD], batch[ACTION])


def load_states(repo_id: str, root, episodes: list[int], preprocessor) -> Tensor:
    """The normalized observation.state of every frame of `episodes`, shape (n, D)."""
    dataset = LeRobotDataset(repo_id, root=root, episodes=episodes)
    columns = dataset.hf_dataset.with_format("torch")
    keep = torch.isin(torch.as_tensor(list(columns["episode_index"])), torch.tensor(episodes))
    states = torch.stack(list(columns[OBS_STATE]))[keep]  # (n, D)
    return preprocessor({OBS_STATE: states})[OBS_STATE]


def train_policy(
    policy: SafariPolicy,
    data: TransitionData,
    steps: int,
    batch_size: int = 64,
    seed: int = 0,
    progress: bool = True,
) -> list[dict]:
    """Adam on SafariPolicy.forward with uniformly sampled minibatches; returns the per-step loss dicts."""
    generator = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    optimizer_cfg = policy.config.get_optimizer_preset()
    optimizer = optimizer_cfg.build(policy.get_optim_params())
    policy.train()
    history = []
    for _ in trange(steps, desc="training", leave=False, disable=not progress):
        idx = torch.randint(len(data), (batch_size,), generator=generator)
        loss, info = policy.forward(data.batch(idx))
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), optimizer_cfg.grad_clip_norm)
        optimizer.step()
        history.append(info)
    policy.eval()
    return history


@torch.no_grad()
def calibrate_policy(
    policy: SafariPolicy, train_states: Tensor, heldout_states: Tensor, batch_size: int = 4096
) -> dict[str, float]:
    """Compute u on training and held-out states (normalized) and store err_train and held-out quantiles."""
    policy.eval()
    u_train = torch.cat([policy.imagined_uncertainty(s) for s in train_states.split(batch_size)])
    u_heldout = torch.cat([policy.imagined_uncertainty(s) for s in heldout_states.split(batch_size)])
    policy.set_calibration(u_train, u_heldout)
    summary = {
        "err_train": float(policy.err_train),
        "heldout_median": float(u_heldout.median()),
        "heldout_over_train": float(u_heldout.median() / policy.err_train),
        "query_threshold": policy.query_threshold,
        "failure_threshold": policy.failure_threshold,
    }
    logging.info("calibration: %s", summary)
    return summary
