"""safari-train-encoder: SAFARI's frozen vision autoencoder, from a sim's random interaction or a dataset's frames.

safari-train-encoder --env.type=safari_sawyer_push_vision --output_dir=outputs/vision_encoder
safari-train-encoder --dataset.repo_id=me/so101_pick --dataset.root=data/so101_pick --output_dir=outputs/enc
lerobot-train --policy.type=safari --policy.vision_encoder_path=outputs/vision_encoder ...

The folder it writes is the artifact (what `--push_to_hub=true --repo_id=...` uploads): the weights
(vision_encoder.safetensors) and config (vision_encoder.json), training_summary.json (losses, held-out
reconstruction error, encoder time per frame), reconstructions.png (held-out frames over their
reconstructions) and a model card (README.md). It loads offline with `SafariConvAutoencoder.load(folder)`.
"""

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig
from torch import nn

from lerobot_safari.cli.common import run_cli
from lerobot_safari.envs.configs import SafariSawyerPushVisionEnv
from lerobot_safari.processor_safari import resize_frames
from lerobot_safari.record.random_frames import collect_random_frames
from lerobot_safari.vision import (
    ENCODER_CONFIG,
    ENCODER_WEIGHTS,
    SafariConvAutoencoder,
    train_conv_autoencoder,
)

ARTIFACT_FILES = [
    ENCODER_WEIGHTS,
    ENCODER_CONFIG,
    "training_summary.json",
    "reconstructions.png",
    "README.md",
]


@dataclass
class EncoderDatasetConfig:
    """A LeRobotDataset whose camera frames train the encoder (a real robot's recordings)."""

    repo_id: str | None = None
    root: Path | None = None
    # Camera keys to read (default: every camera of the dataset; one shared encoder for all).
    camera_keys: list[str] | None = None


@dataclass
class TrainEncoderConfig:
    # Frames from random interaction in this sim (ignored when --dataset.repo_id is given).
    env: EnvConfig = field(default_factory=SafariSawyerPushVisionEnv)
    dataset: EncoderDatasetConfig = field(default_factory=EncoderDatasetConfig)
    output_dir: Path = Path("outputs/vision_encoder")
    # Training frames (the paper used ~10 minutes of random movement on the real robot); from a dataset: at
    # most this many, evenly spaced over its training episodes.
    num_frames: int = 4000
    # Sim: steps per random-interaction episode (shorter episodes: more object/goal layouts for the same frames).
    episode_steps: int = 20
    # Share of held-out frames (sim: a separate random-interaction run; dataset: its last episodes).
    heldout_fraction: float = 0.1
    image_size: int = 32
    latent_dim: int = 16
    steps: int = 3000
    batch_size: int = 64
    lr: float = 1e-3
    seed: int = 0
    push_to_hub: bool = False
    repo_id: str | None = None
    private: bool | None = None

    def __post_init__(self):
        for name in ("num_frames", "latent_dim", "steps", "batch_size", "image_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.episode_steps < 1:
            raise ValueError(f"episode_steps must be >= 1, got {self.episode_steps}")
        if not 0 < self.heldout_fraction < 1:
            raise ValueError(f"heldout_fraction must be in (0, 1), got {self.heldout_fraction}")
        if self.push_to_hub and not self.repo_id:
            raise ValueError(
                "push_to_hub=true needs --repo_id=<user>/<name> for the encoder's Hub repository"
            )
        if self.dataset.repo_id is not None and self.dataset.root is None:
            raise ValueError("--dataset.repo_id needs --dataset.root (the dataset's local folder)")


def dataset_frames(cfg: TrainEncoderConfig) -> tuple[torch.Tensor, torch.Tensor, dict]:
    """Training and held-out frames (n, 3, S, S) in [0, 1] of a dataset's cameras; held out: last episodes."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

    d = cfg.dataset
    meta = LeRobotDatasetMetadata(d.repo_id, root=d.root)
    keys = d.camera_keys or meta.camera_keys
    missing = sorted(set(keys) - set(meta.camera_keys))
    if not keys or missing:
        raise ValueError(
            f"dataset {d.repo_id} ({d.root}) has camera features {meta.camera_keys}; "
            + (f"--dataset.camera_keys {missing} are not among them" if missing else "it needs at least one")
        )
    n_eps = meta.total_episodes
    if n_eps < 2:
        raise ValueError(
            f"dataset {d.repo_id} has {n_eps} episode(s); need >= 2 (the last ones are held out)"
        )
    n_held = max(1, round(cfg.heldout_fraction * n_eps))
    splits = {"train": list(range(n_eps - n_held)), "heldout": list(range(n_eps - n_held, n_eps))}
    out = {}
    for name, episodes in splits.items():
        dataset = LeRobotDataset(d.repo_id, root=d.root, episodes=episodes)
        limit = cfg.num_frames if name == "train" else max(1, round(cfg.num_frames * cfg.heldout_fraction))
        per_camera = max(1, limit // len(keys))
        index = np.unique(np.linspace(0, len(dataset) - 1, min(per_camera, len(dataset))).round().astype(int))
        frames = []
        for i in index:
            item = dataset[int(i)]
            frames += [resize_frames(item[k], cfg.image_size) for k in keys]
        out[name] = torch.stack(frames)
    source = {"dataset": d.repo_id, "camera_keys": keys, "heldout_episodes": splits["heldout"]}
    return out["train"], out["heldout"], source


def sim_frames(cfg: TrainEncoderConfig) -> tuple[torch.Tensor, torch.Tensor, dict]:
    n_held = max(1, round(cfg.num_frames * cfg.heldout_fraction))
    train = torch.from_numpy(collect_random_frames(cfg.env, cfg.num_frames, cfg.seed, cfg.episode_steps))
    heldout = torch.from_numpy(collect_random_frames(cfg.env, n_held, cfg.seed + 1, cfg.episode_steps))
    train, heldout = resize_frames(train, cfg.image_size), resize_frames(heldout, cfg.image_size)
    return train, heldout, {"env": cfg.env.type, "heldout": f"random interaction with seed {cfg.seed + 1}"}


@torch.no_grad()
def reconstruction_error(model: SafariConvAutoencoder, frames: torch.Tensor) -> float:
    """Mean squared error per pixel and channel of the reconstructions."""
    return float(torch.cat([((model(c) - c) ** 2).flatten(1).mean(1) for c in frames.split(512)]).mean())


@torch.no_grad()
def encode_ms_per_frame(model: SafariConvAutoencoder, frame: torch.Tensor, repeats: int = 200) -> float:
    """Median wall time of encoding one frame (batch 1, this process's threads)."""
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        model.encode(frame[None])
        times.append(time.perf_counter() - started)
    return 1000 * float(np.median(times))


@torch.no_grad()
def save_reconstruction_grid(
    model: SafariConvAutoencoder, frames: torch.Tensor, path: Path, n: int = 8, zoom: int = 3
) -> None:
    """A PNG of n held-out frames (top row) over their reconstructions (bottom row), each frame `zoom` x
    enlarged (nearest neighbour) with a 2-pixel white gap."""
    from PIL import Image

    pick = frames[torch.linspace(0, len(frames) - 1, min(n, len(frames))).long()]
    rows = torch.stack([pick, model(pick).clamp(0, 1)])  # (2, n, 3, H, W)
    size, gap = pick.shape[-1] * zoom, 2
    grid = torch.ones(3, 2 * size + gap, len(pick) * (size + gap) - gap)
    for i in range(2):
        for j in range(len(pick)):
            img = rows[i, j].repeat_interleave(zoom, -1).repeat_interleave(zoom, -2)
            grid[
                :, i * (size + gap) : i * (size + gap) + size, j * (size + gap) : j * (size + gap) + size
            ] = img
    pixels = (grid.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
    Image.fromarray(pixels).save(path)


def encoder_card(summary: dict) -> str:
    source = summary["source"]
    data = (
        f"dataset `{source['dataset']}`, cameras {source['camera_keys']}"
        if "dataset" in source
        else (f"random interaction in `{source['env']}`")
    )
    return (
        "---\nlibrary_name: lerobot\ntags:\n- lerobot\n- safari\n- vision-encoder\n---\n\n"
        "# SAFARI vision autoencoder\n\n"
        f"Frozen convolutional autoencoder ({summary['image_size']}x{summary['image_size']} RGB -> "
        f"{summary['latent_dim']}-d standardized code) for the SAFARI LeRobot policy: pass this folder as "
        "`--policy.vision_encoder_path`; every camera frame is resized to its input size and encoded by it.\n\n"
        f"- Training data: {data}; {summary['frames']} frames, {summary['heldout_frames']} held out\n"
        f"- Held-out reconstruction MSE: {summary['heldout_mse']:.5f} (training {summary['train_mse']:.5f})\n"
        f"- Encoding: {summary['encode_ms_per_frame']:.3f} ms per frame (batch 1, CPU)\n"
    )


def train_encoder(cfg: TrainEncoderConfig) -> Path:
    from_dataset = cfg.dataset.repo_id is not None
    train, heldout, source = dataset_frames(cfg) if from_dataset else sim_frames(cfg)
    model, losses = train_conv_autoencoder(train, cfg.latent_dim, cfg.steps, cfg.batch_size, cfg.lr, cfg.seed)
    out = cfg.output_dir
    model.save(out)
    summary = {
        "source": source,
        "frames": len(train),
        "heldout_frames": len(heldout),
        "image_size": cfg.image_size,
        "latent_dim": cfg.latent_dim,
        "first_loss": losses[0],
        "final_loss": float(sum(losses[-50:]) / len(losses[-50:])),
        "train_mse": reconstruction_error(model, train),
        "heldout_mse": reconstruction_error(model, heldout),
        # What a frame's mean would score: the error of a useless (constant) reconstruction, for scale.
        "heldout_mse_of_mean_frame": float(nn.functional.mse_loss(train.mean(0).expand_as(heldout), heldout)),
        "encode_ms_per_frame": encode_ms_per_frame(model, heldout[0]),
        "threads": torch.get_num_threads(),
    }
    (out / "training_summary.json").write_text(json.dumps(summary, indent=2))
    save_reconstruction_grid(model, heldout, out / "reconstructions.png")
    (out / "README.md").write_text(encoder_card(summary))
    print(json.dumps(summary, indent=2))
    print(f"vision encoder written to {out}")
    if cfg.push_to_hub:
        print(f"uploaded: {push_encoder_to_hub(out, cfg.repo_id, cfg.private)}")
    return out


def push_encoder_to_hub(folder: Path, repo_id: str, private: bool | None = None) -> str:
    """Upload the encoder folder (ARTIFACT_FILES) to a Hub model repository in one commit; returns its URL."""
    from lerobot_safari.hub import upload_folder

    return upload_folder(folder, repo_id, "Upload SAFARI vision encoder", ARTIFACT_FILES, private)


@parser.wrap()
def train_encoder_cli(cfg: TrainEncoderConfig) -> None:
    train_encoder(cfg)


def main() -> None:
    run_cli("safari-train-encoder", train_encoder_cli)


if __name__ == "__main__":
    main()
