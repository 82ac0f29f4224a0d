"""safari-train: `lerobot-train` at the speed of SAFARI's nets. The same flags, the same output folder.

    safari-train --policy.type=safari --dataset.repo_id=local/pp --dataset.root=DIR --output_dir=outputs/train/pp \\
        --steps=5000 --batch_size=64 --policy.device=cpu --policy.push_to_hub=false
    lerobot-train --config_path=outputs/train/pp/checkpoints/last/pretrained_model/train_config.json --resume=true

For a policy of small MLPs, lerobot-train waits on LeRobot's per-item loader (one `LeRobotDataset.__getitem__` per
sample, each batch collated again): ~140 ms of loading against ~5 ms of update per batch of 64 on two cores. This
command reads every frame once, exactly as lerobot-train's loader returns it (`LeRobotDataset.__getitem__`, delta
timestamps and padding flags included), into one in-memory table, then runs LeRobot's own training step
(`lerobot_train.update_policy`, its optimizer and scheduler presets, its `EpisodeAwareSampler` data order, the same
global-RNG draws per epoch) over batches indexed out of the table. It writes what lerobot-train writes
(`train_config.json`, `checkpoints/<step>/pretrained_model` and `training_state`, `checkpoints/last`), so
`lerobot-train --resume=true` continues it, safari-calibrate and lerobot-eval read it, and with the same seed and
data the weights are lerobot-train's (`tests/test_train_front_door.py`). `scripts/bench_train.py` measures both.

What it does not do (lerobot-train does): evaluation in an env during training, wandb, PEFT, reward models,
streaming datasets, several processes; it refuses them by name. `--resume=true` continues its own runs too.
"""

import logging
import time

import torch
from lerobot.configs import parser
from lerobot.configs.train import TrainPipelineConfig
from lerobot.policies import make_policy, make_pre_post_processors  # every policy type
from tqdm import tqdm

from lerobot_safari.cli.common import run_cli

# The most the frame table may hold before the command refuses (camera datasets belong to lerobot-train).
MAX_TABLE_BYTES = 8 * 2**30


class FrameTable(torch.utils.data.Dataset):
    """Every item of a LeRobotDataset as lerobot-train's loader collates it, read once: tensors stacked along the
    frame axis, anything else (task strings) as lists. `__getitems__` returns a whole batch by indexing."""

    def __init__(self, dataset, num_workers: int = 0, chunk: int = 256):
        from lerobot.utils.collate import lerobot_collate_fn

        collate = (
            lerobot_collate_fn if dataset.meta.has_language_columns else None
        )  # as lerobot-train collates
        loader = torch.utils.data.DataLoader(
            dataset, batch_size=chunk, shuffle=False, num_workers=num_workers, collate_fn=collate
        )
        parts: dict[str, list] = {}
        size = 0
        for batch in tqdm(loader, desc="reading frames", unit="chunk", leave=False):
            for key, value in batch.items():
                parts.setdefault(key, []).append(value)
                size += value.element_size() * value.nelement() if isinstance(value, torch.Tensor) else 0
            if size > MAX_TABLE_BYTES:
                raise ValueError(
                    f"the dataset's frames exceed {MAX_TABLE_BYTES / 2**30:.0f} GiB in memory: safari-train keeps "
                    "every frame in memory (small-MLP policies); train this dataset with lerobot-train"
                )
        self.columns = {
            k: torch.cat(v) if isinstance(v[0], torch.Tensor) else [x for part in v for x in part]
            for k, v in parts.items()
        }
        self.length = len(dataset)

    def __len__(self) -> int:
        return self.length

    def __getitems__(self, indices: list[int]) -> dict:
        rows = torch.as_tensor(indices, dtype=torch.long)
        return {
            k: v[rows] if isinstance(v, torch.Tensor) else [v[i] for i in indices]
            for k, v in self.columns.items()
        }


def refuse_unsupported(cfg: TrainPipelineConfig) -> None:
    """lerobot-train's features this front door leaves to lerobot-train, each a clear error."""
    refused = {
        "--env.type (evaluation during training)": cfg.env is not None and cfg.env_eval_freq > 0,
        "--wandb.enable=true": cfg.wandb.enable,
        "--peft.*": cfg.peft is not None,
        "--reward_model.*": cfg.is_reward_model_training,
        "--dataset.streaming=true": cfg.dataset.streaming,
        "--sample_weighting.*": cfg.sample_weighting is not None,
        "--eval_steps (held-out loss)": cfg.eval_steps > 0,
        "--job.*  (remote jobs)": cfg.job.is_remote,
    }
    named = [flag for flag, used in refused.items() if used]
    if named:
        raise ValueError(
            f"safari-train does not do {', '.join(named)}: run lerobot-train with the same flags"
        )


def train(cfg: TrainPipelineConfig) -> dict:
    """lerobot-train's loop (`lerobot.scripts.lerobot_train.train`, single process) over a `FrameTable`. Returns
    timings: samples/s, seconds reading the frames, and per-step data and update seconds."""
    from accelerate import Accelerator
    from accelerate.utils import DistributedDataParallelKwargs
    from lerobot.common.train_utils import (
        get_step_checkpoint_dir,
        load_training_batch_size,
        load_training_num_processes,
        load_training_state,
        save_checkpoint,
        should_save_checkpoint,
        update_last_checkpoint,
    )
    from lerobot.datasets import EpisodeAwareSampler, compute_sampler_state
    from lerobot.datasets.factory import make_train_eval_datasets
    from lerobot.optim.factory import make_optimizer_and_scheduler
    from lerobot.scripts.lerobot_train import update_policy
    from lerobot.utils.logging_utils import AverageMeter, MetricsTracker
    from lerobot.utils.random_utils import set_seed

    cfg.validate()
    refuse_unsupported(cfg)
    accelerator = Accelerator(
        step_scheduler_with_optimizer=False,
        kwargs_handlers=[DistributedDataParallelKwargs(find_unused_parameters=True)],
        cpu=cfg.policy.device == "cpu",
    )
    if accelerator.num_processes > 1:
        raise ValueError("safari-train runs one process: for several, run lerobot-train")
    if cfg.seed is not None:
        set_seed(cfg.seed, accelerator=accelerator)
    device = accelerator.device
    dataset, _ = make_train_eval_datasets(cfg)
    policy = make_policy(cfg=cfg.policy, ds_meta=dataset.meta, rename_map=cfg.rename_map)
    processor_kwargs = {}
    pretrained = cfg.policy.pretrained_path
    if not pretrained or not cfg.resume:
        processor_kwargs["dataset_stats"] = dataset.meta.stats
    if pretrained is not None:
        pre_overrides = {
            "device_processor": {"device": device.type},
            "normalizer_processor": {
                "features": {**policy.config.input_features, **policy.config.output_features},
                "norm_map": policy.config.normalization_mapping,
            },
            "rename_observations_processor": {"rename_map": cfg.rename_map},
        }
        post_overrides = {
            "unnormalizer_processor": {
                "features": policy.config.output_features, "norm_map": policy.config.normalization_mapping,
            },
        }  # fmt: skip
        if not cfg.resume:
            pre_overrides["normalizer_processor"]["stats"] = dataset.meta.stats
            post_overrides["unnormalizer_processor"]["stats"] = dataset.meta.stats
        processor_kwargs |= {
            "preprocessor_overrides": pre_overrides,
            "postprocessor_overrides": post_overrides,
        }
    preprocessor, postprocessor = make_pre_post_processors(
        policy_cfg=cfg.policy, pretrained_path=pretrained,
        pretrained_revision=getattr(cfg.policy, "pretrained_revision", None), **processor_kwargs,
    )  # fmt: skip
    optimizer, lr_scheduler = make_optimizer_and_scheduler(cfg, policy)
    step = 0
    if cfg.resume:
        step, optimizer, lr_scheduler = load_training_state(cfg.checkpoint_path, optimizer, lr_scheduler)
    sampler = EpisodeAwareSampler(
        dataset.meta.episodes["dataset_from_index"], dataset.meta.episodes["dataset_to_index"],
        episode_indices_to_use=dataset.episodes, drop_n_last_frames=getattr(cfg.policy, "drop_n_last_frames", 0),
        shuffle=True, seed=cfg.seed if cfg.seed is not None else 0,
        absolute_to_relative_idx=dataset.absolute_to_relative_idx,
    )  # fmt: skip
    if cfg.resume and step > 0:
        batch_size = load_training_batch_size(cfg.checkpoint_path) or cfg.batch_size
        processes = load_training_num_processes(cfg.checkpoint_path) or 1
        sampler.load_state_dict(compute_sampler_state(step, len(sampler), batch_size, processes))
    start = time.perf_counter()
    with torch.random.fork_rng(
        devices=[]
    ):  # reading the frames draws no random number lerobot-train would not
        table = FrameTable(dataset, num_workers=cfg.num_workers)
    read_s = time.perf_counter() - start
    # The loader lerobot-train builds (its sampler, batch size, drop_last=False), over the table: batches come
    # out already stacked, so there is nothing left to collate.
    dataloader = torch.utils.data.DataLoader(
        table, batch_size=cfg.batch_size, sampler=sampler, shuffle=False, drop_last=False, num_workers=0,
        collate_fn=lambda batch: batch,
    )  # fmt: skip
    policy, optimizer, dataloader, lr_scheduler = accelerator.prepare(
        policy, optimizer, dataloader, lr_scheduler
    )
    policy.train()
    metrics = {
        "loss": AverageMeter("loss", ":.3f"), "grad_norm": AverageMeter("grdn", ":.3f"),
        "lr": AverageMeter("lr", ":0.1e"), "update_s": AverageMeter("updt_s", ":.3f"),
        "dataloading_s": AverageMeter("data_s", ":.3f"), "samples_per_s": AverageMeter("smp/s", ":.0f"),
    }  # fmt: skip
    tracker = MetricsTracker(
        cfg.batch_size,
        dataset.num_frames,
        dataset.num_episodes,
        metrics,
        initial_step=step,
        accelerator=accelerator,
    )
    data_s = update_s = 0.0
    steps_run = cfg.steps - step
    iterator = iter(dataloader)
    loop_start = time.perf_counter()
    for _ in tqdm(range(step, cfg.steps), desc="training", unit="step", leave=False):
        t0 = time.perf_counter()
        try:
            batch = next(iterator)
        except StopIteration:  # lerobot-train's `cycle(dataloader)`: a new epoch, a new iterator
            iterator = iter(dataloader)
            batch = next(iterator)
        for key in dataset.meta.camera_keys:
            if key in batch and batch[key].dtype == torch.uint8:
                batch[key] = batch[key].to(dtype=torch.float32) / 255.0
        batch = preprocessor(batch)
        loaded = time.perf_counter() - t0
        tracker.dataloading_s = loaded
        data_s += loaded
        t1 = time.perf_counter()
        tracker, _ = update_policy(
            tracker, policy, batch, optimizer, cfg.optimizer.grad_clip_norm, accelerator=accelerator,
            lr_scheduler=lr_scheduler,
        )  # fmt: skip
        update_s += time.perf_counter() - t1
        step += 1
        tracker.step()
        if cfg.log_freq > 0 and step % cfg.log_freq == 0:
            logging.debug(tracker)
            tracker.reset_averages()
        if cfg.save_checkpoint and should_save_checkpoint(step, cfg.save_freq, cfg.steps):
            checkpoint_dir = get_step_checkpoint_dir(cfg.output_dir, cfg.steps, step)
            save_checkpoint(
                checkpoint_dir=checkpoint_dir, step=step, cfg=cfg, policy=accelerator.unwrap_model(policy),
                optimizer=optimizer, scheduler=lr_scheduler, preprocessor=preprocessor, postprocessor=postprocessor,
                num_processes=1, batch_size=cfg.batch_size,
            )  # fmt: skip
            update_last_checkpoint(checkpoint_dir)
    loop_s = time.perf_counter() - loop_start
    timings = {
        "steps": steps_run, "batch_size": cfg.batch_size, "frames": len(table), "read_frames_s": read_s,
        "data_s_per_step": data_s / max(steps_run, 1), "update_s_per_step": update_s / max(steps_run, 1),
        "samples_per_s": steps_run * cfg.batch_size / loop_s if loop_s > 0 else float("nan"),
        "samples_per_s_with_reading": steps_run * cfg.batch_size / (loop_s + read_s),
    }  # fmt: skip
    if cfg.policy.push_to_hub:
        accelerator.unwrap_model(policy).push_model_to_hub(cfg, dataset_meta=dataset.meta)
        preprocessor.push_to_hub(cfg.policy.repo_id)
        postprocessor.push_to_hub(cfg.policy.repo_id)
    return timings


@parser.wrap()
def train_cli(cfg: TrainPipelineConfig) -> None:
    timings = train(cfg)
    print(
        f"trained {timings['steps']} steps of {timings['batch_size']} in {cfg.output_dir}: "
        f"{timings['samples_per_s']:.0f} samples/s ({timings['data_s_per_step'] * 1e3:.1f} ms data, "
        f"{timings['update_s_per_step'] * 1e3:.1f} ms update per step; {timings['read_frames_s']:.1f} s reading "
        f"{timings['frames']} frames once)"
    )


def main() -> None:
    run_cli("safari-train", train_cli)


if __name__ == "__main__":
    main()
