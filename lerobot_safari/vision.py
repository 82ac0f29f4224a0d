"""The vision front end of SAFARI's camera task: a convolutional autoencoder on 32x32 RGB frames.

Trained once on frames from random interaction and then frozen (paper, Sec. IV.A.2); its 16-d code,
standardized with statistics of its training frames, is concatenated with the robot state to form the state
s that the policy, the dynamics and the denoising autoencoder all work on.
"""

import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file
from torch import Tensor, nn
from tqdm import trange

from lerobot_safari.quiet import in_worker

ENCODER_WEIGHTS = "vision_encoder.safetensors"
ENCODER_CONFIG = "vision_encoder.json"


class SafariConvAutoencoder(nn.Module):
    """3xSxS frames in [0, 1] -> code (latent_dim) -> reconstructed frames, S divisible by 8 (default 32)."""

    def __init__(self, image_size: int = 32, latent_dim: int = 16, channels: int = 32):
        super().__init__()
        if image_size % 8 != 0:
            raise ValueError(f"image_size must be divisible by 8, got {image_size}")
        self.image_size, self.latent_dim, self.channels = image_size, latent_dim, channels
        side = image_size // 8
        c = channels
        self.encoder = nn.Sequential(
            nn.Conv2d(3, c, 4, 2, 1), nn.ReLU(),  # (c, S/2, S/2)
            nn.Conv2d(c, 2 * c, 4, 2, 1), nn.ReLU(),  # (2c, S/4, S/4)
            nn.Conv2d(2 * c, 2 * c, 4, 2, 1), nn.ReLU(),  # (2c, S/8, S/8)
            nn.Flatten(), nn.Linear(2 * c * side * side, latent_dim),
        )  # fmt: skip
        self.decoder = nn.Sequential(
            nn.Linear(latent_dim, 2 * c * side * side), nn.ReLU(), nn.Unflatten(1, (2 * c, side, side)),
            nn.ConvTranspose2d(2 * c, 2 * c, 4, 2, 1), nn.ReLU(),
            nn.ConvTranspose2d(2 * c, c, 4, 2, 1), nn.ReLU(),
            nn.ConvTranspose2d(c, 3, 4, 2, 1), nn.Sigmoid(),
        )  # fmt: skip
        self.register_buffer("code_mean", torch.zeros(latent_dim))
        self.register_buffer("code_std", torch.ones(latent_dim))

    def encode(self, frames: Tensor) -> Tensor:
        """Standardized codes of frames (..., 3, S, S) in [0, 1], shape (..., latent_dim)."""
        lead = frames.shape[:-3]
        if tuple(frames.shape[-3:]) != (3, self.image_size, self.image_size):
            raise ValueError(
                f"frames must be (..., 3, {self.image_size}, {self.image_size}) in [0, 1], got {tuple(frames.shape)}"
            )
        code = self.encoder(frames.reshape(-1, *frames.shape[-3:]))  # (n, latent_dim)
        return ((code - self.code_mean) / self.code_std).reshape(*lead, self.latent_dim)

    def forward(self, frames: Tensor) -> Tensor:
        return self.decoder(self.encoder(frames))  # (n, 3, S, S)

    def save(self, folder: Path) -> None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        save_file(self.state_dict(), str(folder / ENCODER_WEIGHTS))
        config = {"image_size": self.image_size, "latent_dim": self.latent_dim, "channels": self.channels}
        (folder / ENCODER_CONFIG).write_text(json.dumps(config, indent=2))

    @classmethod
    def load(cls, folder: Path) -> "SafariConvAutoencoder":
        folder = Path(folder)
        if not (folder / ENCODER_WEIGHTS).is_file():
            raise FileNotFoundError(
                f"{folder / ENCODER_WEIGHTS} not found (train one with safari-train-encoder)"
            )
        model = cls(**json.loads((folder / ENCODER_CONFIG).read_text()))
        model.load_state_dict(load_file(str(folder / ENCODER_WEIGHTS)))
        return model.eval()


def train_conv_autoencoder(
    frames: Tensor,
    latent_dim: int = 16,
    steps: int = 3000,
    batch_size: int = 64,
    lr: float = 1e-3,
    seed: int = 0,
    progress: bool = True,
) -> tuple[SafariConvAutoencoder, list[float]]:
    """Train the autoencoder (MSE reconstruction) on frames (N, 3, S, S) in [0, 1]; set its code statistics.

    Returns:
        The trained, frozen (eval, no grad) model and the per-step losses.
    """
    if frames.dim() != 4 or frames.shape[1] != 3:
        raise ValueError(f"frames must be (N, 3, S, S), got {tuple(frames.shape)}")
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    model = SafariConvAutoencoder(frames.shape[-1], latent_dim)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    losses = []
    for _ in trange(
        steps, desc="training the vision autoencoder", leave=False, disable=not progress or in_worker()
    ):
        batch = frames[torch.randint(len(frames), (batch_size,), generator=generator)]
        loss = nn.functional.mse_loss(model(batch), batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    with torch.no_grad():
        codes = torch.cat([model.encoder(chunk) for chunk in frames.split(1024)])
        model.code_mean.copy_(codes.mean(0))
        model.code_std.copy_(codes.std(0).clamp_min(1e-6))
    model.eval().requires_grad_(False)
    return model, losses
