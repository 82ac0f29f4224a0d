"""In-process training and calibration of SAFARI on a LeRobotDataset (used by the experiments).

`lerobot-train --policy.type=safari` trains the same `SafariPolicy.forward` through LeRobot's DataLoader.
For the many small trainings of an experiment this module instead materializes the dataset's items once
(LeRobotDataset with the policy's delta timestamps, so padding and episode boundaries are LeRobot's own),
normalizes them with the policy's preprocessor, and samples minibatches from memory.
"""

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from lerobot.configs.types import FeatureType
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.datasets.compute_stats import aggregate_stats
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.io_utils import load_nested_dataset
from lerobot.datasets.utils import EPISODES_DIR
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.feature_utils import dataset_to_policy_features
from torch import Tensor
from tqdm import trange

from lerobot_safari.calibration import OUT_OF_SCALE_STD, in_scale_frames, out_of_scale_dims
from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.modeling_safari import OBS_STATE_IS_PAD, SAFARI_STATE, SafariPolicy
from lerobot_safari.normalization import instance_floored_stats
from lerobot_safari.processor_safari import make_safari_pre_post_processors
from lerobot_safari.quiet import in_worker


def policy_features_from_meta(meta: LeRobotDatasetMetadata) -> tuple[dict, dict]:
    """Input and output PolicyFeatures of a dataset, as lerobot-train derives them."""
    features = dataset_to_policy_features(meta.features)
    for key in (OBS_STATE, ACTION):
        if key not in features:
            raise ValueError(f"dataset {meta.repo_id} lacks the feature '{key}'; has {sorted(meta.features)}")
    outputs = {k: ft for k, ft in features.items() if ft.type is FeatureType.ACTION}
    return {k: ft for k, ft in features.items() if k not in outputs}, outputs


STAT_NAMES = ("min", "max", "mean", "std", "count")


def episodes_stats(meta: LeRobotDatasetMetadata, episodes: list[int], keys: list[str]) -> dict[str, dict]:
    """Normalization statistics of `keys` over the given episodes only: LeRobot's per-episode statistics
    (stored in meta/episodes when each episode is saved) aggregated with LeRobot's `aggregate_stats`.

    `meta.stats` aggregates every episode of the dataset, held-out calibration episodes included; a policy
    must not see those, not even through its normalization.
    """
    if not episodes:
        raise ValueError("normalization statistics need at least one training episode, got none")
    table = load_nested_dataset(Path(meta.root) / EPISODES_DIR).with_format("numpy")
    index = {int(e): row for row, e in enumerate(table["episode_index"])}
    missing = sorted(set(episodes) - set(index))
    if missing:
        raise ValueError(f"episodes {missing} are not in {meta.root} (it has {meta.total_episodes} episodes)")
    per_episode = []
    for ep in episodes:
        row = table[index[ep]]
        per_episode.append(
            {key: {stat: np.asarray(row[f"stats/{key}/{stat}"]) for stat in STAT_NAMES} for key in keys}
        )
    return aggregate_stats(per_episode)


def make_policy_for_dataset(
    config: SafariConfig,
    meta: LeRobotDatasetMetadata,
    seed: int,
    train_episodes: list[int] | None = None,
    instance_std: dict | None = None,
    instance_dims: str = "barely_varied",
):
    """A fresh SafariPolicy and its processors, with features from the dataset and normalization statistics
    from `train_episodes` (default: every episode, as lerobot-train does); `instance_std` (the spread of each
    state dim over task instances' initial states) floors the state scales (`instance_floored_stats`)."""
    config.input_features, config.output_features = policy_features_from_meta(meta)
    keys = [*config.input_features, ACTION]
    if train_episodes is None:
        stats = {k: meta.stats[k] for k in keys}
    else:
        stats = episodes_stats(meta, train_episodes, keys)
    stats = instance_floored_stats(config, stats, instance_std, instance_dims)
    config.set_dataset_feature_metadata(meta.features)
    torch.manual_seed(seed)
    policy = SafariPolicy(config, dataset_stats=stats)
    preprocessor, postprocessor = make_safari_pre_post_processors(config, dataset_stats=stats)
    return policy, preprocessor, postprocessor


@dataclass
class TransitionData:
    """All training items of some episodes, normalized: every policy input with its (s_t, s_{t+1}) time axis
    (e.g. observation.state (n, 2, D)), the next-state pad mask (n, 2) and the actions (n, 1, A)."""

    inputs: dict[str, Tensor]
    is_pad: Tensor
    actions: Tensor

    def __len__(self) -> int:
        return self.actions.shape[0]

    @property
    def states(self) -> Tensor:
        return self.inputs[OBS_STATE]

    def batch(self, idx: Tensor) -> dict[str, Tensor]:
        return {
            **{k: v[idx] for k, v in self.inputs.items()},
            OBS_STATE_IS_PAD: self.is_pad[idx],
            ACTION: self.actions[idx],
        }

    @torch.no_grad()
    def encoded(self, policy: SafariPolicy, chunk: int = 1024) -> "TransitionData":
        """The same items with SAFARI's state s computed once (camera frames through the frozen encoder), so
        that training does not re-encode every frame at every step. Without cameras: unchanged."""
        if not policy.config.image_keys:
            return self
        n = len(self)
        states = torch.cat(
            [
                policy.policy_state({k: v[i : i + chunk] for k, v in self.inputs.items()})
                for i in range(0, n, chunk)
            ]
        )  # (n, 2, state_dim)
        return TransitionData({SAFARI_STATE: states}, self.is_pad, self.actions)


def stack_items(dataset: LeRobotDataset, keys: list[str], image_size: int | None = None) -> dict[str, Tensor]:
    """Every item of a LeRobotDataset (decoded by LeRobot), the given keys stacked along a new first axis;
    with `image_size`, camera frames are resized as they are read (a 480x640 recording is not held at full
    size in memory)."""
    from lerobot_safari.processor_safari import resize_frames

    def read(i: int) -> dict:
        item = dataset[i]
        if image_size is not None:
            for key in dataset.meta.camera_keys:
                if key in item:
                    item[key] = resize_frames(item[key], image_size)
        return item

    items = [
        read(i)
        for i in trange(
            len(dataset), desc="reading frames", leave=False, disable=len(dataset) < 5000 or in_worker()
        )
    ]
    return {key: torch.stack([item[key] for item in items]) for key in keys}


def check_dataset_matches(config: SafariConfig, meta: LeRobotDatasetMetadata) -> None:
    """The dataset must carry every policy input and the action with the shapes the policy was built for."""
    have = dataset_to_policy_features(meta.features)  # as lerobot-train maps them (images channel-first)
    for key, ft in {**config.input_features, **config.output_features}.items():
        if key not in have:
            raise ValueError(
                f"dataset {meta.repo_id} ({meta.root}) lacks the feature '{key}' that the policy needs; it has "
                f"{sorted(have)}"
            )
        if tuple(have[key].shape) != tuple(ft.shape):
            raise ValueError(
                f"feature '{key}' has shape {tuple(have[key].shape)} in dataset {meta.repo_id}, the policy "
                f"expects {tuple(ft.shape)}: this dataset is not the one the policy was built for"
            )


def normalizer_stats(preprocessor) -> dict:
    """The statistics of the normalizer step of a preprocessor pipeline (numpy arrays)."""
    from lerobot.processor import NormalizerProcessorStep

    for step in preprocessor.steps:
        if isinstance(step, NormalizerProcessorStep):
            return {k: {n: np.asarray(v) for n, v in d.items()} for k, d in (step.stats or {}).items()}
    raise ValueError("the preprocessor has no normalizer step (normalizer_processor)")


def check_same_dataset(
    preprocessor, meta: LeRobotDatasetMetadata, train_episodes: list[int], key: str
) -> None:
    """Calibration must use the dataset the policy was trained on: the policy's normalization statistics of
    `key` must equal the dataset's (all episodes, as lerobot-train computes them, or the training episodes,
    as our in-process training does)."""
    mean = normalizer_stats(preprocessor).get(key, {}).get("mean")
    if mean is None:
        return
    candidates = [np.asarray(meta.stats[key]["mean"])]
    if train_episodes:
        candidates.append(episodes_stats(meta, train_episodes, [key])[key]["mean"])
    if not any(c.shape == mean.shape and np.allclose(c, mean, rtol=1e-4, atol=1e-6) for c in candidates):
        raise ValueError(
            f"dataset {meta.repo_id} ({meta.root}) is not the dataset this policy was trained on: its '{key}' "
            "statistics differ from the policy's normalization; calibrate on the training dataset"
        )


def load_transitions(
    repo_id: str, root, episodes: list[int], config: SafariConfig, preprocessor
) -> TransitionData:
    """Every frame of `episodes` as a training item (s_t, s_{t+1}, a_t), normalized by `preprocessor`."""
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    check_dataset_matches(config, meta)
    delta_timestamps = resolve_delta_timestamps(config, meta)
    dataset = LeRobotDataset(repo_id, root=root, episodes=episodes, delta_timestamps=delta_timestamps)
    input_keys = list(config.input_features)
    items = stack_items(dataset, [*input_keys, OBS_STATE_IS_PAD, ACTION], config.vision_image_size)
    batch = preprocessor(items)
    return TransitionData({k: batch[k] for k in input_keys}, batch[OBS_STATE_IS_PAD], batch[ACTION])


def load_frames(
    repo_id: str, root, episodes: list[int], config: SafariConfig, preprocessor
) -> dict[str, Tensor]:
    """The policy inputs of every frame of `episodes`, normalized: e.g. observation.state (n, D)."""
    check_dataset_matches(config, LeRobotDatasetMetadata(repo_id, root=root))
    dataset = LeRobotDataset(repo_id, root=root, episodes=episodes)
    keys = list(config.input_features)
    batch = preprocessor(stack_items(dataset, keys, config.vision_image_size))
    return {key: batch[key] for key in keys}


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
    data = data.encoded(policy)  # the encoder is frozen: encode each frame once
    optimizer_cfg = policy.config.get_optimizer_preset()
    optimizer = optimizer_cfg.build(policy.get_optim_params())
    policy.train()
    history = []
    for _ in trange(steps, desc="training", leave=False, disable=not progress or in_worker()):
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
    policy: SafariPolicy,
    train_frames: dict[str, Tensor],
    heldout_frames: dict[str, Tensor],
    batch_size: int = 2048,
    state_names: list[str] | None = None,
) -> dict[str, float]:
    """Compute u on training and held-out frames (normalized batches, `load_frames`) and store err_train and
    the held-out quantiles in the policy. `state_names` (`state_dim_names`) name the dims the report lists."""
    policy.eval()

    def states(frames: dict[str, Tensor]) -> Tensor:
        n = next(iter(frames.values())).shape[0]
        chunks = [{k: v[i : i + batch_size] for k, v in frames.items()} for i in range(0, n, batch_size)]
        return torch.cat([policy.policy_state(chunk) for chunk in chunks])

    def uncertainty(s: Tensor) -> Tensor:
        return torch.cat(
            [policy.imagined_uncertainty(s[i : i + batch_size]) for i in range(0, len(s), batch_size)]
        )

    heldout_states = states(heldout_frames)
    u_train, u_heldout = uncertainty(states(train_frames)), uncertainty(heldout_states)
    keep = in_scale_frames(heldout_states, policy.config.calibration_outlier_std)
    if keep.any() and not keep.all():
        logging.warning(
            "calibration leaves out %d of %d held-out frames: a state dim lies over %g training stds out there "
            "(an odd held-out demo; held-out u q90 with them %.3g, without %.3g)",
            int((~keep).sum()), len(keep), policy.config.calibration_outlier_std,
            float(u_heldout.quantile(0.9)), float(u_heldout[keep].quantile(0.9)),
        )  # fmt: skip
        u_heldout = u_heldout[keep]
    policy.set_calibration(u_train, u_heldout)
    summary = {
        "err_train": float(policy.err_train),
        "heldout_median": float(u_heldout.median()),
        "heldout_over_train": float(u_heldout.median() / policy.err_train),
        "query_threshold": policy.query_threshold,
        "failure_threshold": policy.failure_threshold,
        "out_of_scale_dims": out_of_scale_dims(heldout_states),
        "heldout_frames_left_out": int((~keep).sum()) if keep.any() else 0,
    }
    names = state_names or state_dim_names(policy.config)
    summary["out_of_scale_dim_names"] = [names[d] for d in summary["out_of_scale_dims"]]
    logging.info("calibration: %s", summary)
    if summary["out_of_scale_dims"]:
        logging.warning(
            "calibration is dominated by SAFARI state dims %s: held-out values lie "
            "over %g training standard deviations from the training mean (those dims barely varied in the "
            "training episodes), so u and its thresholds measure only them (held-out median u %.3g vs err_train "
            "%.3g). Train on more varied episodes.",
            summary["out_of_scale_dim_names"], OUT_OF_SCALE_STD, summary["heldout_median"], summary["err_train"],
        )  # fmt: skip
    return summary


def state_dim_names(config: SafariConfig, features: dict | None = None) -> list[str]:
    """A name for every dim of SAFARI's state s (`config.state_layout` order): the dataset's per-dim names
    (`features`: meta.features) where it has them (`gripper_pos.x`, `goal.z`), else `<feature>[i]`; camera
    codes are `<camera>.code[i]`."""
    names = []
    for key, width in config.state_layout:
        given = ((features or {}).get(key) or {}).get("names")
        if key in config.image_keys:
            names += [f"{key}.code[{i}]" for i in range(width)]
        elif isinstance(given, list) and len(given) == width and all(isinstance(n, str) for n in given):
            names += given
        else:
            names += [f"{key}[{i}]" for i in range(width)]
    return names


@dataclass
class TrainedSafari:
    """A trained and calibrated SAFARI policy with its processors and what it was trained on."""

    policy: SafariPolicy
    preprocessor: object
    postprocessor: object
    train_episodes: list[int]
    heldout_episodes: list[int]
    calibration: dict


def train_and_calibrate(
    config: SafariConfig,
    repo_id: str,
    root,
    train_episodes: list[int],
    heldout_episodes: list[int],
    steps: int,
    batch_size: int = 64,
    seed: int = 0,
    progress: bool = True,
    instance_std: dict | None = None,
    instance_dims: str = "barely_varied",
) -> TrainedSafari:
    """A fresh SAFARI policy trained on `train_episodes` (normalization from those episodes only, state scales
    floored by `instance_std` where given) and calibrated on `heldout_episodes`, which it never sees."""
    overlap = sorted(set(train_episodes) & set(heldout_episodes))
    if overlap:
        raise ValueError(f"held-out episodes must not be trained on; both lists contain {overlap}")
    if not heldout_episodes:
        raise ValueError("calibration needs at least one held-out episode, got none")
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    policy, pre, post = make_policy_for_dataset(
        config, meta, seed=seed, train_episodes=train_episodes, instance_std=instance_std,
        instance_dims=instance_dims,
    )  # fmt: skip
    data = load_transitions(repo_id, root, train_episodes, config, pre)
    train_policy(policy, data, steps, batch_size, seed=seed, progress=progress)
    calibration = calibrate_policy(
        policy,
        load_frames(repo_id, root, train_episodes, config, pre),
        load_frames(repo_id, root, heldout_episodes, config, pre),
        state_names=state_dim_names(policy.config, meta.features),
    )
    return TrainedSafari(policy, pre, post, list(train_episodes), list(heldout_episodes), calibration)
