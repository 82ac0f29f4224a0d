"""safari-train-encoder: the frozen 32x32 vision autoencoder of the camera task, from random interaction.

safari-train-encoder --env.type=safari_sawyer_push_vision --output_dir=outputs/vision_encoder
lerobot-train --policy.type=safari --policy.vision_encoder_path=outputs/vision_encoder ...
"""

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import torch
from lerobot.configs import parser
from lerobot.envs.configs import EnvConfig

from lerobot_safari.cli.errors import run_with_clean_errors
from lerobot_safari.envs.configs import SafariSawyerPushVisionEnv
from lerobot_safari.record.random_frames import collect_random_frames
from lerobot_safari.vision import train_conv_autoencoder


@dataclass
class TrainEncoderConfig:
    env: EnvConfig = field(default_factory=SafariSawyerPushVisionEnv)
    output_dir: Path = Path("outputs/vision_encoder")
    # Frames of random interaction (the paper used ~10 minutes of random movement on the real robot).
    num_frames: int = 4000
    latent_dim: int = 16
    steps: int = 3000
    batch_size: int = 64
    lr: float = 1e-3
    seed: int = 0

    def __post_init__(self):
        for name in ("num_frames", "latent_dim", "steps", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")


def train_encoder(cfg: TrainEncoderConfig) -> Path:
    frames = torch.from_numpy(collect_random_frames(cfg.env, cfg.num_frames, cfg.seed))
    model, losses = train_conv_autoencoder(
        frames, cfg.latent_dim, cfg.steps, cfg.batch_size, cfg.lr, cfg.seed
    )
    model.save(cfg.output_dir)
    summary = {
        "frames": len(frames),
        "first_loss": losses[0],
        "final_loss": float(sum(losses[-50:]) / len(losses[-50:])),
        "env": cfg.env.type,
    }
    (cfg.output_dir / "training_summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    print(f"vision encoder written to {cfg.output_dir}")
    return cfg.output_dir


@parser.wrap()
def train_encoder_cli(cfg: TrainEncoderConfig) -> None:
    train_encoder(cfg)


def main() -> None:
    logging.basicConfig(level=logging.INFO)
    run_with_clean_errors("safari-train-encoder", train_encoder_cli)


if __name__ == "__main__":
    main()
