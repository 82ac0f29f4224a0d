"""Uncertainty of a state and of the states the policy is about to visit (paper, Sec. III.B)."""

import numpy as np
import torch
from torch import Tensor

from lerobot_safari.networks import SafariDenoisingAutoencoder, SafariDynamicsNet, SafariPolicyNet, numpy_mlp


def fail_safe(score: Tensor) -> Tensor:
    """A score with NaN and +inf as inf: a state so far out that the networks overflow is maximally unfamiliar.
    NaN would silently pass every threshold test (NaN > thr is False); inf fails safe (it queries the expert and
    predicts failure). (torch.nan_to_num alone would turn +inf into the largest float.)"""
    return torch.nan_to_num(score, nan=float("inf"), posinf=float("inf"))


def denoising_error(dae: SafariDenoisingAutoencoder, state: Tensor) -> Tensor:
    """e(s) = sum_i (s_i - g(s)_i)^2, the denoising autoencoder's error on a (normalized) state.

    Args:
        dae: the uncertainty network g_phi.
        state: (..., state_dim) normalized states.

    Returns:
        (...,) the squared reconstruction error of each state.
    """
    return (state - dae(state)).pow(2).sum(dim=-1)


def imagine_policy_rollout(
    policy: SafariPolicyNet, dynamics: SafariDynamicsNet, state: Tensor, horizon: int
) -> Tensor:
    """s_hat_0 = s_t, s_hat_{k+1} = s_hat_k + d(s_hat_k, f(s_hat_k)) for k < horizon.

    Args:
        state: (..., state_dim) normalized start states.
        horizon: T, the number of imagined steps.

    Returns:
        (T + 1, ..., state_dim) the start state followed by the T imagined states.
    """
    states = [state]
    for _ in range(horizon):
        states.append(dynamics.step(states[-1], policy(states[-1])))
    return torch.stack(states)


def imagined_uncertainty(
    policy: SafariPolicyNet,
    dynamics: SafariDynamicsNet,
    dae: SafariDenoisingAutoencoder,
    state: Tensor,
    horizon: int,
) -> Tensor:
    """u(s_t): the denoising error averaged over s_t and the T states imagined under the policy.

    T = 0 gives e(s_t) alone. Every leading dimension is a batch dimension (one pass for all of them). Never
    NaN: an overflow gives inf (the safe side of every threshold).

    Args:
        state: (..., state_dim) normalized states.
        horizon: T, the number of imagined steps.

    Returns:
        (...,) the imagined uncertainty of each state.
    """
    states = imagine_policy_rollout(policy, dynamics, state, horizon)  # (T + 1, ..., state_dim)
    u = denoising_error(dae, states).mean(dim=0)  # (...,)
    return fail_safe(u)


def imagined_uncertainty_cpu(
    policy: SafariPolicyNet,
    dynamics: SafariDynamicsNet,
    dae: SafariDenoisingAutoencoder,
    state: Tensor,
    horizon: int,
) -> Tensor:
    """`imagined_uncertainty` for acting on the CPU without gradients, the same equations in numpy
    (`MLP.numpy_forward`): at batch 1 it costs a fraction of the torch pass (scripts/bench_guard.py), equal to it
    up to float32 rounding (tests/test_imagination.py). (..., state_dim) -> (...,)."""
    s = state.detach().to(torch.float32).cpu().numpy()
    shape = s.shape
    s = s.reshape(-1, shape[-1])
    f, d = policy.net.numpy_layers(), dynamics.net.numpy_layers()  # fetched once per call, not per step
    states = [s]
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(horizon):
            s = s + numpy_mlp(d, np.concatenate([s, numpy_mlp(f, s)], axis=-1))
            states.append(s)
        x = np.stack(states)  # (T + 1, B, state_dim)
        code = np.maximum(dae.encoder.numpy_forward(x), 0.0)
        u = np.square(x - dae.decoder.numpy_forward(code)).sum(axis=-1).mean(axis=0)
    u = torch.from_numpy(u.reshape(shape[:-1]))
    return fail_safe(u)  # as imagined_uncertainty: an overflow fails safe


def imagine_action_sequence(dynamics: SafariDynamicsNet, state: Tensor, actions: Tensor) -> Tensor:
    """s_hat_0 = s_t, s_hat_{k+1} = s_hat_k + d(s_hat_k, a_k): a given action sequence (another policy's
    predicted chunk, its intent) imagined through the learned dynamics.

    Args:
        state: (B, state_dim) normalized start states.
        actions: (B, T, action_dim) normalized actions.

    Returns:
        (T + 1, B, state_dim) the start state followed by the T imagined states.
    """
    states = [state]
    for k in range(actions.shape[1]):
        states.append(dynamics.step(states[-1], actions[:, k]))
    return torch.stack(states)


def intent_uncertainty(
    dynamics: SafariDynamicsNet, dae: SafariDenoisingAutoencoder, state: Tensor, actions: Tensor
) -> Tensor:
    """u of an action sequence: the denoising error averaged over s_t and the states imagined under those
    actions (`imagine_action_sequence`), (B,). With the BC head's own actions it is u(s_t). inf, not NaN, on
    overflow."""
    u = denoising_error(dae, imagine_action_sequence(dynamics, state, actions)).mean(dim=0)
    return fail_safe(u)
