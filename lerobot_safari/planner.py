"""The MPC planner of eq. (1): action sequences through the learned dynamics that minimize uncertainty."""

from dataclasses import dataclass

import torch
from torch import Tensor

from lerobot_safari.imagination import denoising_error, imagined_uncertainty
from lerobot_safari.networks import SafariDenoisingAutoencoder, SafariDynamicsNet, SafariPolicyNet


@dataclass
class PlannerSettings:
    """The planner's share of `SafariConfig` (see its docstring for each field)."""

    method: str  # "cem" | "random_shooting"
    horizon: int
    samples: int
    iterations: int
    elites: int
    init_std: float
    min_std: float
    action_clip: float
    objective: str  # "final" | "trajectory"
    imagination_horizon: int


def plan_cost(
    policy: SafariPolicyNet,
    dynamics: SafariDynamicsNet,
    dae: SafariDenoisingAutoencoder,
    state: Tensor,
    actions: Tensor,
    settings: PlannerSettings,
) -> Tensor:
    """Uncertainty of candidate action sequences, all candidates and batch elements in one pass.

    "final" (eq. 1): u(s_hat_{t+H+1}), the imagined uncertainty of the last planned state.
    "trajectory": the mean denoising error over the H planned states.

    Args:
        state: (B, state_dim) normalized current states.
        actions: (N, B, H, action_dim) normalized candidate sequences.

    Returns:
        (N, B) the cost of each candidate.
    """
    s = state.unsqueeze(0).expand(actions.shape[0], -1, -1)  # (N, B, state_dim)
    errors = []
    for k in range(actions.shape[2]):
        s = dynamics.step(s, actions[:, :, k])  # (N, B, state_dim)
        if settings.objective == "trajectory":
            errors.append(denoising_error(dae, s))  # (N, B)
    if settings.objective == "trajectory":
        return torch.stack(errors).mean(dim=0)  # (N, B)
    return imagined_uncertainty(policy, dynamics, dae, s, settings.imagination_horizon)  # (N, B)


@torch.no_grad()
def plan_familiar_actions(
    policy: SafariPolicyNet,
    dynamics: SafariDynamicsNet,
    dae: SafariDenoisingAutoencoder,
    state: Tensor,
    warm_start: Tensor | None,
    settings: PlannerSettings,
) -> Tensor:
    """a_p = argmin_a u(planned states): CEM or random shooting over the learned dynamics, batched.

    Args:
        state: (B, state_dim) normalized current states.
        warm_start: (B, H, action_dim) mean of the sampling distribution (the previous plan shifted by one
            step), or None to start from zero (the normalized mean action).

    Returns:
        (B, H, action_dim) the best plan found for each batch element; execute its first action only.
    """
    batch, action_dim = state.shape[0], policy.net[-1].out_features
    shape = (batch, settings.horizon, action_dim)
    mean = torch.zeros(shape, device=state.device, dtype=state.dtype) if warm_start is None else warm_start
    std = torch.full(shape, settings.init_std, device=state.device, dtype=state.dtype)
    iterations = settings.iterations if settings.method == "cem" else 1
    best_actions, best_cost = mean.clone(), torch.full((batch,), float("inf"), device=state.device)
    for _ in range(iterations):
        # Sample. Candidate 0 is the current mean itself, so a warm start is never lost.
        noise = torch.randn((settings.samples, *shape), device=state.device, dtype=state.dtype)
        noise[0] = 0.0
        actions = (mean + std * noise).clamp(-settings.action_clip, settings.action_clip)  # (N, B, H, A)
        # Score.
        cost = plan_cost(policy, dynamics, dae, state, actions, settings)  # (N, B)
        cost = torch.nan_to_num(cost, nan=float("inf"))
        # Select: keep the best sequence seen so far for each batch element.
        it_cost, it_idx = cost.min(dim=0)  # (B,)
        it_best = actions[it_idx, torch.arange(batch, device=state.device)]  # (B, H, A)
        improved = it_cost < best_cost
        best_actions[improved], best_cost[improved] = it_best[improved], it_cost[improved]
        # Refit (CEM): move the sampling distribution to the elites.
        elite_idx = cost.topk(settings.elites, dim=0, largest=False).indices  # (K, B)
        elites = actions.gather(0, elite_idx[..., None, None].expand(-1, -1, *shape[1:]))  # (K, B, H, A)
        mean = elites.mean(dim=0)
        std = elites.std(dim=0, unbiased=False).clamp_min(settings.min_std) if settings.elites > 1 else std
    return best_actions


def shift_plan(plan: Tensor) -> Tensor:
    """Warm start for the next step: drop the executed first action, repeat the last one.

    Args:
        plan: (B, H, action_dim).

    Returns:
        (B, H, action_dim).
    """
    return torch.cat([plan[:, 1:], plan[:, -1:]], dim=1)
