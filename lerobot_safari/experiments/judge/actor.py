"""A LeRobot policy (ACT, diffusion, ...) trained in-process as `lerobot-train` trains it: the policy built by
LeRobot's `make_policy` from the dataset's features, LeRobot's processors, the policy's own optimizer and
scheduler presets, gradient clipping, `policy.forward` on preprocessed batches of the dataset's items (with the
policy's own action chunks and padding masks). Two differences, both for the study: normalization statistics
from the training episodes only (lerobot-train uses every episode of the dataset), and the dataset's items are
read once and sampled uniformly from memory (lerobot-train's data loader costs ~0.08 s per step here)."""

from pathlib import Path

import torch
from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.utils.constants import ACTION
from tqdm import trange

from lerobot_safari.quiet import in_worker
from lerobot_safari.training import episodes_stats, stack_items


def lerobot_policy_config(policy_type: str, fields: dict) -> PreTrainedConfig:
    """A LeRobot policy config of a registered type with the given fields (as `--policy.type=... --policy.x=`)."""
    from lerobot.policies.factory import make_policy_config

    known = set(PreTrainedConfig.get_choice_class(policy_type).__dataclass_fields__) if policy_type in (
        PreTrainedConfig.get_known_choices()) else None  # fmt: skip
    if known is None:
        raise ValueError(f"actor_type {policy_type!r} is not a registered LeRobot policy type")
    unknown = sorted(set(fields) - known)
    if unknown:
        raise ValueError(f"actor_fields {unknown} are not fields of LeRobot's {policy_type!r} config")
    fields = dict(fields)
    if "normalization_mapping" in fields:  # from a config file or the command line: names of the modes
        fields["normalization_mapping"] = {
            k: NormalizationMode(v) for k, v in fields["normalization_mapping"].items()
        }
    return make_policy_config(policy_type, device="cpu", push_to_hub=False, **fields)


def train_lerobot_policy(
    policy_type: str,
    fields: dict,
    repo_id: str,
    root: Path,
    episodes: list[int],
    steps: int,
    batch_size: int,
    seed: int,
    output_dir: Path,
    progress: bool = False,
    init_from: Path | None = None,
) -> tuple[Path, list[float]]:
    """Train a fresh policy on `episodes` (or, with `init_from`, fine-tune that pretrained folder's policy, as
    `lerobot-train --policy.path=` does: its config and weights, a fresh optimizer, normalization statistics
    from these episodes) and save it with its processors as a LeRobot pretrained folder.

    Returns (the folder, the loss of every step)."""
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    if init_from is None:
        config = lerobot_policy_config(policy_type, fields)
    else:
        config = PreTrainedConfig.from_pretrained(init_from)
        config.pretrained_path = Path(init_from)
    torch.manual_seed(seed)
    policy = make_policy(config, ds_meta=meta)  # features from the dataset, as lerobot-train builds it
    keys = [*config.input_features, ACTION]
    stats = episodes_stats(meta, episodes, keys)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=stats)
    dataset = LeRobotDataset(
        repo_id, root=root, episodes=episodes, delta_timestamps=resolve_delta_timestamps(config, meta)
    )
    pads = [k for k in dataset[0] if k.endswith("_is_pad")]
    items = stack_items(dataset, [*keys, *pads])
    optimizer = config.get_optimizer_preset().build(policy.get_optim_params())
    scheduler_cfg = config.get_scheduler_preset()
    scheduler = scheduler_cfg.build(optimizer, steps) if scheduler_cfg is not None else None
    clip = config.get_optimizer_preset().grad_clip_norm
    generator = torch.Generator().manual_seed(seed)
    n = next(iter(items.values())).shape[0]
    policy.train()
    losses = []
    for _ in trange(steps, desc=f"training {policy_type}", leave=False, disable=not progress or in_worker()):
        idx = torch.randint(n, (batch_size,), generator=generator)
        batch = preprocessor({k: v[idx] for k, v in items.items()})
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), clip)
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
        losses.append(loss.item())
    policy.eval()
    output_dir = Path(output_dir)
    policy.save_pretrained(output_dir)
    preprocessor.save_pretrained(output_dir)
    postprocessor.save_pretrained(output_dir)
    return output_dir, losses
