"""The MPC planner of eq. (1): action sequences through the learned dynamics that minimize uncertainty.

Every setting is read from `SafariConfig` under its own name (`planner`, `plan_horizon`, `planner_mode`, ...).

Two readings of what is planned (`planner_mode`):
- "paper" (literal eq. 1): candidates are whole action sequences a_p; the dynamics is rolled out on a_p alone
  (s_{k+1} = s_k + d(s_k, a_k)) although the robot executes f(s_t) + beta * a_p0, so the states judged are not
  the states the robot will visit;
- "residual" (consistent): candidates are residuals delta; the imagined actions are those the hybrid policy
  would take, a_k = f(s_k) + beta * delta_k, and the robot executes f(s_t) + beta * delta_0.
"""

import torch
from torch import Tensor

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.imagination import denoising_error, fail_safe, imagined_uncertainty
from lerobot_safari.networks import SafariDenoisingAutoencoder, SafariDynamicsNet, SafariPolicyNet


def plan_rollout(
    policy: SafariPolicyNet,
    dynamics: SafariDynamicsNet,
    dae: SafariDenoisingAutoencoder,
    state: Tensor,
    candidates: Tensor,
    config: SafariConfig,
    policy_action: Tensor | None = None,
    pair_dae: SafariDenoisingAutoencoder | None = None,
) -> tuple[Tensor, Tensor | None, Tensor | None]:
    """The planned states of every candidate, all candidates and batch elements in one pass.

    Args:
        state: (B, state_dim) normalized current states.
        candidates: (N, B, H, action_dim) normalized action sequences ("paper") or residuals ("residual").
        policy_action: (B, action_dim) f(s_t) when the caller already has it (residual mode), else computed.
        pair_dae: the state-action DAE (needed with `planner_action_familiarity` > 0).

    Returns:
        (N, B, state_dim) the last planned state s_hat_{t+H}; (N, B, H) the denoising error of each planned
        state s_hat_{t+1..t+H} ("trajectory" objective; None for "final"); and (N, B, H) the penalty of
        each planned step (None when both are off): `planner_pessimism` x the dynamics ensemble's disagreement
        on the transition plus `planner_action_familiarity` x the state-action DAE's error on (s_hat_k, a_k).
    """
    n, batch, horizon, action_dim = candidates.shape
    # Candidates and batch elements flattened into one (N * B) batch: plain matrix products, no views per layer.
    flat = candidates.reshape(n * batch, horizon, action_dim)
    s = state.repeat(n, 1)  # (N * B, state_dim)
    base = None
    if config.planner_mode == "residual":  # f(s_t): the same for every candidate, computed once
        base = (policy(state) if policy_action is None else policy_action).repeat(n, 1)  # (N * B, action_dim)
    pessimism, familiarity = config.planner_pessimism > 0, config.planner_action_familiarity > 0
    if familiarity and pair_dae is None:
        raise ValueError(
            "planner_action_familiarity > 0 needs the policy's state-action DAE (state_action_dae=true)"
        )
    planned, disagreements, pairs = [], [], []
    for k in range(horizon):
        action = flat[:, k]  # (N * B, action_dim)
        if base is not None:  # what the hybrid policy would do there
            action = (base if k == 0 else policy(s)) + config.beta * action
        if familiarity:
            pairs.append(torch.cat([s, action], dim=-1))  # (N * B, state_dim + action_dim)
        if pessimism:
            s, disagreement = dynamics.step_with_disagreement(s, action)  # (N * B, state_dim), (N * B,)
            disagreements.append(disagreement)
        else:
            s = dynamics.step(s, action)  # (N * B, state_dim)
        planned.append(s)
    last = s.view(n, batch, -1)  # (N, B, state_dim)
    penalty = None
    if pessimism:
        penalty = config.planner_pessimism * torch.stack(disagreements, dim=-1)  # (N * B, H)
    if familiarity:  # every planned pair through the state-action autoencoder in one pass
        pair_error = config.planner_action_familiarity * denoising_error(pair_dae, torch.stack(pairs, dim=1))
        penalty = pair_error if penalty is None else penalty + pair_error
    penalty = penalty.view(n, batch, horizon) if penalty is not None else None
    if config.planner_objective != "trajectory":
        return last, None, penalty
    # Every planned state of every candidate through the autoencoder in one pass.
    errors = denoising_error(dae, torch.stack(planned, dim=1))  # (N * B, H)
    return last, errors.view(n, batch, horizon), penalty


def plan_cost(
    policy: SafariPolicyNet,
    dynamics: SafariDynamicsNet,
    dae: SafariDenoisingAutoencoder,
    state: Tensor,
    candidates: Tensor,
    config: SafariConfig,
    pair_dae: SafariDenoisingAutoencoder | None = None,
) -> Tensor:
    """Uncertainty of candidate sequences (`plan_rollout`), all candidates and batch elements in one pass.

    "final" (eq. 1): u(s_hat_{t+H}), the imagined uncertainty of the last planned state.
    "trajectory": the mean denoising error over the H planned states.
    Either plus the mean penalty of the H planned steps (pessimism, action familiarity; `plan_rollout`).

    Returns:
        (N, B) the cost of each candidate.
    """
    rollout = plan_rollout(policy, dynamics, dae, state, candidates, config, pair_dae=pair_dae)
    return rollout_cost(policy, dynamics, dae, *rollout, config)


def rollout_cost(
    policy, dynamics, dae, last: Tensor, errors: Tensor | None, penalty: Tensor | None, config: SafariConfig
) -> Tensor:
    """The objective from a `plan_rollout`: mean error over the planned states, or u of the last one, plus
    the mean penalty of the planned steps; (N, B)."""
    if errors is not None:
        cost = errors.mean(dim=-1)
    else:
        cost = imagined_uncertainty(policy, dynamics, dae, last, config.imagination_horizon)
    if penalty is not None:
        cost = cost + penalty.mean(dim=-1)
    return cost


def plan_gives_uncertainty(config: SafariConfig) -> bool:
    """Whether the sampling planner's rollouts contain u(s_t): residual plans scored on the trajectory over
    the imagination horizon, so that the zero residual's planned states are exactly the policy's imagined
    rollout (planner "gradient" has no zero candidate)."""
    return (
        config.planner != "gradient"
        and config.planner_mode == "residual"
        and config.planner_objective == "trajectory"
        and config.plan_horizon == config.imagination_horizon
    )


@torch.no_grad()
def plan_familiar_actions(
    policy: SafariPolicyNet,
    dynamics: SafariDynamicsNet,
    dae: SafariDenoisingAutoencoder,
    state: Tensor,
    warm_start: Tensor | None,
    config: SafariConfig,
    policy_action: Tensor | None = None,
    pair_dae: SafariDenoisingAutoencoder | None = None,
) -> tuple[Tensor, Tensor | None]:
    """a_p (or delta) = argmin u(planned states): CEM, random shooting or gradient descent, batched.

    The first sampled population holds the current mean (the warm start) and, in residual mode, the zero
    residual (plain BC). When `plan_gives_uncertainty(config)`, the zero residual's planned states are the
    policy's imagined rollout, so u(s_t) comes out of the same pass instead of a rollout of its own.

    Args:
        state: (B, state_dim) normalized current states.
        warm_start: (B, H, action_dim) the previous plan shifted by one step, or None to start from zero.
        policy_action: (B, action_dim) f(s_t) when the caller already computed it (saves one policy pass).
        pair_dae: the state-action DAE (needed with `planner_action_familiarity` > 0).

    Returns:
        (B, H, action_dim) the best plan found for each batch element (execute its first element only), and
        (B,) u(s_t) when the planner computed it (else None).
    """
    batch, action_dim = state.shape[0], config.action_dim
    shape = (batch, config.plan_horizon, action_dim)
    mean = torch.zeros(shape, device=state.device, dtype=state.dtype) if warm_start is None else warm_start
    if config.planner == "gradient":
        return gradient_plan(policy, dynamics, dae, state, mean, config, pair_dae), None
    std = torch.full(shape, config.planner_init_std, device=state.device, dtype=state.dtype)
    iterations = config.planner_iterations if config.planner == "cem" else 1
    best_actions, best_cost = mean.clone(), torch.full((batch,), float("inf"), device=state.device)
    uncertainty = None
    for it in range(iterations):
        # Sample. Candidate 0 is the current mean itself, so a warm start is never lost; candidate 1 (first
        # population, residual mode) is the zero residual, i.e. plain BC.
        noise = torch.randn((config.planner_samples, *shape), device=state.device, dtype=state.dtype)
        noise[0] = 0.0
        clip = config.planner_action_clip
        candidates = (mean + std * noise).clamp(-clip, clip)  # (N, B, H, A)
        if it == 0 and config.planner_mode == "residual":
            candidates[1] = 0.0
        # Score.
        last, errors, penalty = plan_rollout(
            policy, dynamics, dae, state, candidates, config, policy_action, pair_dae
        )
        cost = rollout_cost(policy, dynamics, dae, last, errors, penalty, config)  # (N, B)
        if it == 0 and plan_gives_uncertainty(config):
            # u(s_t) = mean of e over s_t and the zero residual's H planned states (eq. of `imagined_uncertainty`).
            u = (denoising_error(dae, state) + errors[1].sum(dim=-1)) / (config.plan_horizon + 1)  # (B,)
            uncertainty = fail_safe(u)
        cost = torch.nan_to_num(cost, nan=float("inf"))
        # Select: keep the best sequence seen so far for each batch element.
        it_cost, it_idx = cost.min(dim=0)  # (B,)
        it_best = candidates.gather(0, it_idx[None, :, None, None].expand(1, -1, *shape[1:]))[0]  # (B, H, A)
        improved = it_cost < best_cost
        best_actions = torch.where(improved[:, None, None], it_best, best_actions)
        best_cost = torch.where(improved, it_cost, best_cost)
        # Refit (CEM): move the sampling distribution to the elites.
        if it + 1 < iterations:
            elite_idx = cost.topk(config.planner_elites, dim=0, largest=False).indices  # (K, B)
            elites = candidates.gather(
                0, elite_idx[..., None, None].expand(-1, -1, *shape[1:])
            )  # (K, B, H, A)
            mean = elites.mean(dim=0)
            if config.planner_elites > 1:
                std = elites.std(dim=0, unbiased=False).clamp_min(config.planner_min_std)
    return best_actions, uncertainty


def gradient_plan(
    policy: SafariPolicyNet,
    dynamics: SafariDynamicsNet,
    dae: SafariDenoisingAutoencoder,
    state: Tensor,
    init: Tensor,
    config: SafariConfig,
    pair_dae: SafariDenoisingAutoencoder | None = None,
) -> Tensor:
    """Gradient descent on the plan through the differentiable dynamics and DAE (`planner_iterations` Adam
    steps of size `planner_lr` from the warm start plus N(0, planner_min_std^2), clamped to
    +-planner_action_clip); keeps the best plan seen per element.

    Args:
        init: (B, H, action_dim) the starting plan (warm start or zeros).

    Returns:
        (B, H, action_dim).
    """
    clip = config.planner_action_clip
    # A little noise (planner_min_std) so that no ReLU of the networks starts exactly at its kink (zero grad).
    plan = (init + config.planner_min_std * torch.randn_like(init)).clamp(-clip, clip).requires_grad_(True)
    best, best_cost = plan.detach().clone(), torch.full(init.shape[:1], float("inf"), device=init.device)
    optimizer = torch.optim.Adam([plan], lr=config.planner_lr)
    with torch.enable_grad():
        for step in range(config.planner_iterations + 1):
            cost = plan_cost(policy, dynamics, dae, state, plan[None], config, pair_dae)[0]  # (B,)
            cost_now = torch.nan_to_num(cost.detach(), nan=float("inf"))
            improved = cost_now < best_cost
            best[improved], best_cost[improved] = plan.detach()[improved], cost_now[improved]
            if step == config.planner_iterations:
                break
            # Elements are independent: one backward pass for the whole batch, into the plan only (the
            # networks' parameters get no gradient).
            (plan.grad,) = torch.autograd.grad(cost.sum(), [plan])
            optimizer.step()
            with torch.no_grad():
                plan.clamp_(-clip, clip)
    return best


def shift_plan(plan: Tensor) -> Tensor:
    """Warm start for the next step: drop the executed first action, repeat the last one.

    Args:
        plan: (B, H, action_dim).

    Returns:
        (B, H, action_dim).
    """
    return torch.cat([plan[:, 1:], plan[:, -1:]], dim=1)
