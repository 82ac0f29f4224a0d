"""The three SAFARI heads, all built by one `mlp()` builder and all acting on normalized tensors."""

import numpy as np
import torch
from torch import Tensor, nn


class MLP(nn.Sequential):
    """Linear / ReLU layers, with a fast path for acting.

    The planner calls these small networks ~20 times per control step, where at batch 1-32 the per-call
    overhead of `nn.Linear` (a transpose per call, module dispatch) costs more than the arithmetic. Without
    gradients the forward pass runs on cached, pre-transposed weights (rebuilt whenever a parameter changes:
    an optimizer step, `load_state_dict`, `.to()`); with gradients (training, the gradient planner) it is the
    plain layer-by-layer pass. Parameters made under `torch.inference_mode()` carry no version counter, so they
    are read directly, uncached. Same parameters and state-dict keys as nn.Sequential.
    """

    def forward(self, x: Tensor) -> Tensor:
        if torch.is_grad_enabled():
            for layer in self:
                x = layer(x)
            return x
        layers = self._acting_layers()
        shape = x.shape
        x = x.reshape(-1, shape[-1])
        last = len(layers) - 1
        for i, (weight_t, bias) in enumerate(layers):
            x = torch.addmm(bias, x, weight_t)
            if i < last:
                x = x.relu_()
        return x.view(*shape[:-1], x.shape[-1])

    def numpy_forward(self, x: np.ndarray) -> np.ndarray:
        """The acting pass on a float32 array (..., in_dim) on the CPU, with the same cached weights: numpy's
        per-op cost at batch 1-32 (~1 us) is a fraction of torch's dispatch (~5-10 us), which dominates
        these small networks there (the guard's per-step budget, scripts/bench_guard.py)."""
        return numpy_mlp(self.numpy_layers(), x)

    def numpy_layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The acting cache's (W^T, b) as numpy arrays over the same memory (rebuilt with it)."""
        layers = self._acting_layers()
        cache = self.__dict__.get("_numpy_cache")
        if cache is None or cache[0] is not layers:
            views = [(w.detach().cpu().numpy(), b.detach().cpu().numpy()) for w, b in layers]
            cache = self.__dict__["_numpy_cache"] = (layers, views)
        return cache[1]

    def _acting_layers(self) -> list[tuple[Tensor, Tensor]]:
        first = self._modules["0"]._parameters["weight"]  # plain dict lookups: this runs ~20 times a step
        if first.is_inference():  # built or loaded under torch.inference_mode(): no version counter to key on
            return [(m.weight.t(), m.bias) for m in self if isinstance(m, nn.Linear)]
        cache = self.__dict__.get("_acting_cache")
        params = cache[1] if cache is not None and cache[0] is first else list(self.parameters())
        # In-place changes (optimizer steps, load_state_dict) bump a tensor's version; .to() moves the data.
        key = (first.data_ptr(), *[p._version for p in params])
        if cache is None or cache[0] is not first or cache[2] != key:
            linears = [layer for layer in self if isinstance(layer, nn.Linear)]
            with torch.inference_mode(False):  # ordinary tensors, usable in and out of inference mode
                layers = [(m.weight.detach().t().contiguous(), m.bias.detach()) for m in linears]
            cache = self.__dict__["_acting_cache"] = (first, params, key, layers)
        return cache[3]


def numpy_mlp(layers: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
    """x through (W^T, b) layers with ReLU between them (`MLP.numpy_layers`)."""
    last = len(layers) - 1
    for i, (weight_t, bias) in enumerate(layers):
        x = x @ weight_t
        x += bias
        if i < last:
            np.maximum(x, 0.0, out=x)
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

    def __init__(self, state_dim: int, action_dim: int, hidden_dims: list[int], ensemble_size: int = 1):
        super().__init__()
        self.net = mlp(state_dim + action_dim, hidden_dims, state_dim)
        # Members 2..K of an ensemble: trained alongside, used only for their disagreement with this one.
        self.peers = nn.ModuleList(
            SafariDynamicsNet(state_dim, action_dim, hidden_dims) for _ in range(ensemble_size - 1)
        )

    def forward(self, state: Tensor, action: Tensor) -> Tensor:
        return self.net(torch.cat([state, action], dim=-1))  # (..., state_dim)

    def step(self, state: Tensor, action: Tensor) -> Tensor:
        """One imagined transition s + d(s, a)."""
        return state + self(state, action)  # (..., state_dim)

    def member_deltas(self, state: Tensor, action: Tensor) -> Tensor:
        """(K, ..., state_dim) the delta predicted by each of the K members (this network first)."""
        x = torch.cat([state, action], dim=-1)
        return torch.stack([self.net(x), *(peer.net(x) for peer in self.peers)])

    def step_with_disagreement(self, state: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        """(s + d_1(s, a), sum_i Var_k[d_k(s, a)_i]): the transition and the members' disagreement on it."""
        deltas = self.member_deltas(state, action)  # (K, ..., state_dim)
        return state + deltas[0], deltas.var(dim=0, unbiased=False).sum(dim=-1)


class SafariDenoisingAutoencoder(nn.Module):
    """g_phi: a denoising autoencoder (Vincent et al. 2010) whose reconstruction error scores familiarity."""

    def __init__(self, state_dim: int, hidden_dims: list[int], latent_dim: int):
        super().__init__()
        self.encoder = mlp(state_dim, hidden_dims, latent_dim)
        self.decoder = mlp(latent_dim, list(reversed(hidden_dims)), state_dim)

    def forward(self, state: Tensor) -> Tensor:
        return self.decoder(torch.relu(self.encoder(state)))  # (..., state_dim)
