"""Calibration of the uncertainty scale: err_train and held-out quantiles of u, stored in the checkpoint.

err_train (paper, Sec. IV.A) is the mean imagined uncertainty on the training states after training. With
few demonstrations the autoencoder memorizes those states, so held-out episodes (never trained on) give the
scale that a fresh episode actually sees; thresholds can be set on either (`SafariConfig.threshold_reference`).
"""

import torch
from torch import Tensor

from lerobot_safari.configuration_safari import SafariConfig

# The held-out distribution of u is stored as its quantiles at 0, 1/(n-1), ..., 1.
N_QUANTILE_LEVELS = 101


def err_train(u_train: Tensor) -> Tensor:
    """err_train = mean of u over the training states (a 0-d tensor)."""
    if u_train.numel() == 0:
        raise ValueError("err_train needs at least one training state, got none")
    return u_train.mean()


def heldout_quantiles(u_heldout: Tensor) -> Tensor:
    """The quantiles of u on held-out states at N_QUANTILE_LEVELS evenly spaced levels, shape (levels,)."""
    if u_heldout.numel() == 0:
        raise ValueError("held-out calibration needs at least one held-out state, got none")
    levels = torch.linspace(0.0, 1.0, N_QUANTILE_LEVELS, dtype=torch.float64)
    return torch.quantile(u_heldout.double().flatten(), levels).to(u_heldout.dtype)


def interpolate_quantile(quantiles: Tensor, q: float) -> Tensor:
    """The q-quantile of the held-out distribution, linearly interpolated between stored levels."""
    position = q * (quantiles.numel() - 1)
    low = int(position)
    high = min(low + 1, quantiles.numel() - 1)
    return quantiles[low] + (position - low) * (quantiles[high] - quantiles[low])


def reference_level(config: SafariConfig, err_train_value: Tensor, quantiles: Tensor) -> Tensor:
    """The uncertainty that thresholds are multiples of: err_train, or a held-out quantile of u."""
    if config.threshold_reference == "err_train":
        return err_train_value
    return interpolate_quantile(quantiles, config.heldout_quantile)


def query_threshold(config: SafariConfig, err_train_value: Tensor, quantiles: Tensor) -> Tensor:
    """u above which the robot asks for a demonstration: u_thr x reference."""
    return config.u_thr * reference_level(config, err_train_value, quantiles)


def failure_threshold(config: SafariConfig, err_train_value: Tensor, quantiles: Tensor) -> Tensor:
    """u above which a failure is predicted and execution stops: failure_factor x reference."""
    return config.failure_factor * reference_level(config, err_train_value, quantiles)


# A held-out state this many training standard deviations from the training mean means a dimension that barely
# varied in the training episodes (e.g. the goal, constant within an episode, with one training demo).
OUT_OF_SCALE_STD = 100.0


def out_of_scale_dims(normalized_states: Tensor, limit: float = OUT_OF_SCALE_STD) -> list[int]:
    """State dimensions whose normalized held-out values exceed `limit` training standard deviations. Their
    squared errors dwarf every other dimension's, so u (and any threshold calibrated on it) measures only them."""
    flat = normalized_states.reshape(-1, normalized_states.shape[-1])
    return torch.nonzero(flat.abs().amax(dim=0) > limit).flatten().tolist()


def conformal_threshold(max_u_successes, alpha: float) -> float:
    """Split-conformal stop threshold: the k-th smallest episode-max u of n successful validation episodes,
    k = ceil((n + 1)(1 - alpha)), so that a new successful episode exceeds it with probability <= alpha.

    Returns inf (never stop) when n is too small for that guarantee (k > n).
    """
    import math

    scores = sorted(float(v) for v in max_u_successes)
    k = math.ceil((len(scores) + 1) * (1 - alpha))
    return scores[k - 1] if 0 < k <= len(scores) else float("inf")
