"""The three SAFARI heads, all built by one `mlp()` builder and all acting on normalized tensors."""

import torch
from torch import Tensor, nn
from torch.nn.functional import linear


class MLP(nn.Sequential):
    """Linear / ReLU layers, evaluated without a module call per layer.

    The planner calls these small networks ~15 times per control step; at batch 1 the per-layer module calls
    of `nn.Sequential` cost more than the arithmetic. Same parameters and state-dict keys as nn.Sequential.
    """

    def forward(self, x: Tensor) -> Tensor:
        for layer in self:
            x = linear(x, layer.weight, layer.bias) if isinstance(layer, nn.Linear) else torch.relu(x)
        return x


def mlp(in_dim: int, hidden_dims: list[int], out_dim: int) -> MLP:
    """Feed-forward ReLU network in_dim -> hidden_dims... -> out_dim with a linear output layer."""
    layers: list[nn.Module] = []
    for width in hidden_dims:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return MLP(*layers)


class SafariPolicyNet(nn.Module):
    """f_theta(s) -> a, the behaviour-cloning policy."""

    def __init__(self, state_dim: int, action_dim: int, hidden_dims: list[int]):
        super().__init__()
        self.net = mlp(state_dim, hidden_dims, action_dim)

    def forward(self, state: Tensor) -> Tensor:
        return self.net(state)  # (..., action_dim)


class SafariDynamicsNet(nn.Module):
    """d_gamma(s, a) -> delta s, so that s_{t+1} = s_t + d_gamma(s_t, a_t) (Nagabandi et al. 2018)."""

    def __init__(self, state_dim: int, action_dim: int, hidden_dims: list[int]):
        super().__init__()
        self.net = mlp(state_dim + action_dim, hidden_dims, state_dim)

    def forward(self, state: Tensor, action: Tensor) -> Tensor:
        return self.net(torch.cat([state, action], dim=-1))  # (..., state_dim)

    def step(self, state: Tensor, action: Tensor) -> Tensor:
        """One imagined transition s + d(s, a)."""
        return state + self(state, action)  # (..., state_dim)


class SafariDenoisingAutoencoder(nn.Module):
    """g_phi: a denoising autoencoder (Vincent et al. 2010) whose reconstruction error scores familiarity."""

    def __init__(self, state_dim: int, hidden_dims: list[int], latent_dim: int):
        super().__init__()
        self.encoder = mlp(state_dim, hidden_dims, latent_dim)
        self.decoder = mlp(latent_dim, list(reversed(hidden_dims)), state_dim)

    def forward(self, state: Tensor) -> Tensor:
        return self.decoder(torch.relu(self.encoder(state)))  # (..., state_dim)
