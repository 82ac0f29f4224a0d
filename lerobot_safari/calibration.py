"""Calibration of the uncertainty scale: err_train and held-out quantiles of u, stored in the checkpoint.

err_train (paper, Sec. IV.A) is the mean imagined uncertainty on the training states after training. With
few demonstrations the autoencoder memorizes those states, so held-out episodes (never trained on) give the
scale that a fresh episode actually sees; thresholds can be set on either (`SafariConfig.threshold_reference`).
"""

import math

import numpy as np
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


def per_step_reference(u: np.ndarray, steps: np.ndarray, window: int, q: float) -> np.ndarray:
    """The u typical at each point of an episode: r(t) = the q-quantile of u over the held-out frames whose step
    lies in [t - window, t + window], for t = 0 .. the last held-out step (shape (last + 1,))."""
    u, steps = np.asarray(u, dtype=np.float64).ravel(), np.asarray(steps).ravel()
    if u.size == 0 or u.size != steps.size:
        raise ValueError(
            f"per-step reference needs one step per held-out u, got {u.size} u and {steps.size} steps"
        )
    if window < 0:
        raise ValueError(f"window must be >= 0, got {window}")
    out = np.empty(int(steps.max()) + 1)
    for t in range(len(out)):
        near = u[np.abs(steps - t) <= window]
        # a step no held-out frame reaches within the window (a gap): the nearest frames' level
        out[t] = np.quantile(near, q) if near.size else u[np.argmin(np.abs(steps - t))]
    return out


def traces_step_reference(traces: list, window: int, q: float) -> np.ndarray | None:
    """`per_step_reference` of whole episodes' u traces (each frame's step is its index in its trace); None
    when no trace has a frame."""
    kept = [np.asarray(u, dtype=np.float64).ravel() for u in traces if len(u)]
    if not kept:
        return None
    steps = np.concatenate([np.arange(len(u)) for u in kept])
    return per_step_reference(np.concatenate(kept), steps, window, q)


def solved_reference_level(u_solved: np.ndarray, q: float) -> float:
    """The u typical of the policy's own successes: the q-quantile of u over the frames of the episodes it
    solved without asking (active.solved_reference)."""
    u = np.asarray(u_solved, dtype=np.float64).ravel()
    if u.size == 0 or not np.isfinite(u).all():
        raise ValueError(
            f"the solved episodes' reference needs finite u on at least one frame, got {u.size} values"
        )
    return float(np.quantile(u, q))


def level(factor, reference):
    """A threshold as a rule times a reference: factor x reference. The query level is u_thr x the reference u,
    the paper's stop failure_factor x it, a gate's scale multiplies in the same way. Every "factor x reference"
    threshold of the project is made here (elementwise for arrays of references)."""
    return factor * reference


# A held-out state this many training standard deviations from the training mean means a dimension that barely
# varied in the training episodes (e.g. the goal, constant within an episode, with one training demo).
OUT_OF_SCALE_STD = 100.0


def out_of_scale_dims(normalized_states: Tensor, limit: float = OUT_OF_SCALE_STD) -> list[int]:
    """State dimensions whose normalized held-out values exceed `limit` training standard deviations. Their
    squared errors dwarf every other dimension's, so u (and any threshold calibrated on it) measures only them."""
    flat = normalized_states.reshape(-1, normalized_states.shape[-1])
    return torch.nonzero(flat.abs().amax(dim=0) > limit).flatten().tolist()


def in_scale_frames(normalized_states: Tensor, limit: float) -> Tensor:
    """Which frames (..., state_dim) -> (...,) have every state dim within `limit` training stds; limit 0
    keeps every frame."""
    if limit <= 0:
        return torch.ones(normalized_states.shape[:-1], dtype=torch.bool)
    return normalized_states.abs().amax(dim=-1) <= limit


def conformal_threshold(max_u_successes, alpha: float) -> float:
    """Split-conformal stop threshold: the k-th smallest episode-max u of n successful validation episodes,
    k = ceil((n + 1)(1 - alpha)), so that a new successful episode exceeds it with probability <= alpha.

    Returns inf (never stop) when n is too small for that guarantee (k > n).
    """
    scores = sorted(float(v) for v in max_u_successes)
    k = math.ceil((len(scores) + 1) * (1 - alpha))
    return scores[k - 1] if 0 < k <= len(scores) else float("inf")


def log_score(x, dtype=np.float64) -> np.ndarray:
    """log of a non-negative score, floored at 1e-12 (a zero score stays finite), as `dtype` (None: x's own)."""
    return np.log(np.maximum(np.asarray(x, dtype=dtype), 1e-12))


def band_statistics(success_traces, min_episodes: int = 5, floor: float = 0.05):
    """Per step t the mean m_t and std s_t (at least `floor`) of log u over the successful episodes still running
    then (`conformal_band`'s shape), each (T,): steps where fewer than `min_episodes` still run keep the last
    values; None when the successes are too few for one step's statistics."""
    logs = [log_score(t) for t in success_traces if len(t)]
    horizon = max((len(t) for t in logs), default=0)
    if len(logs) < min_episodes:
        return None
    mean, std = np.full(horizon, np.nan), np.full(horizon, np.nan)
    for step in range(horizon):
        x = [t[step] for t in logs if len(t) > step]
        if len(x) >= min_episodes:
            mean[step], std[step] = np.mean(x), max(float(np.std(x)), floor)
    last = int(np.flatnonzero(~np.isnan(mean))[-1])
    mean[last + 1 :], std[last + 1 :] = mean[last], std[last]
    return mean, std


def band_z(trace, statistics) -> np.ndarray:
    """A trace's per-step z = (log u_t - m_t) / s_t against `band_statistics` (its last values past their end)."""
    mean, std = statistics
    log = log_score(trace)
    pad = max(0, len(log) - len(mean))
    mean, std = np.concatenate([mean, np.full(pad, mean[-1])]), np.concatenate([std, np.full(pad, std[-1])])
    return (log - mean[: len(log)]) / std[: len(log)]


def band_level(success_traces, statistics, alpha: float) -> float:
    """c of the band: the split-conformal level (`conformal_threshold`) of each success's largest z."""
    return conformal_threshold([np.max(band_z(t, statistics)) for t in success_traces if len(t)], alpha)


def split_successes(success_traces) -> tuple[list, list]:
    """The successful episodes as (shape, level) halves, every other episode: the band's shape is fit on one
    half and its c set on the other (FAIL-Detect's split), for a c set on the episodes the shape was fit on sits
    inside them and runs low: that band stopped 0.17 of new successes at a nominal 0.1 (docs/guard.md)."""
    traces = [t for t in success_traces if len(t)]
    return traces[0::2], traces[1::2]


def conformal_band(
    success_traces, alpha: float, min_episodes: int = 5, floor: float = 0.05, split: bool = True
) -> np.ndarray:
    """A time-varying stop level (FAIL-Detect's functional conformal band, on log u), one level per step (T,):
    exp(m_t + c s_t), m_t and s_t the mean and std (at least `floor`) of log u at step t over the successful
    episodes still running then (`band_statistics`), c the split-conformal level of each success's largest
    (log u - m_t) / s_t (`band_level`), so that a new successful episode crosses the band with probability <=
    alpha. `split`: m, s from half the successes and c from the other half (`split_successes`; false: both from
    all, the first fresh test's rule). Steps where fewer than `min_episodes` successes still run keep the last
    band value; all inf (never stop) when the successes are too few for the guarantee or for one step's
    statistics."""
    shape, calibration = split_successes(success_traces) if split else (success_traces, success_traces)
    statistics = band_statistics(shape, min_episodes, floor)
    horizon = max((len(t) for t in success_traces), default=0)
    if statistics is None:
        return np.full(max(horizon, 1), np.inf)
    c = band_level(calibration, statistics, alpha)
    mean, std = statistics
    return np.exp(mean + c * std) if np.isfinite(c) else np.full(len(mean), np.inf)


def frames_threshold(traces, u_thr: float, q: float) -> float:
    """u_thr x the q-quantile of u over every frame of these (successful) episodes: the judge's own query rule
    (u_thr x its held-out quantile) with an actor's successful rollouts in place of the held-out demos, which one
    high episode moves little and which needs no minimum count of episodes; inf without a frame."""
    import numpy as np

    frames = [np.asarray(t, dtype=float).ravel() for t in traces]
    frames = [f for f in frames if f.size]
    if not frames:
        return float("inf")
    return float(level(u_thr, np.quantile(np.concatenate(frames), q)))


# A learned failure predictor (Fig. 5B): logistic regression on features of the u trace so far, fitted on
# validation rollouts of both outcomes. "step" lets it weigh u against how far the episode is.
FAILURE_FEATURES = ("log_u", "running_max_log_u", "running_mean_log_u", "step")


def failure_features(u, columns: tuple[str, ...] = FAILURE_FEATURES):
    """The features at every step of one episode's u trace, (steps, len(columns)); each uses u_0..u_t only,
    so the predictor can run online."""
    log_u = log_score(u)
    step = np.arange(len(log_u), dtype=np.float64)
    every = {
        "log_u": log_u,
        "running_max_log_u": np.maximum.accumulate(log_u),
        "running_mean_log_u": np.cumsum(log_u) / (step + 1),
        "step": step,
    }
    unknown = set(columns) - set(every)
    if unknown:
        raise ValueError(f"unknown failure features {sorted(unknown)}; known: {list(every)}")
    return np.stack([every[c] for c in columns], axis=1)


def fit_failure_model(traces, failed, columns: tuple[str, ...] = FAILURE_FEATURES, l2: float = 1e-3) -> dict:
    """P(episode fails | u trace up to t): `fit_logistic` on the `failure_features` of every step."""
    if len(traces) != len(failed) or not len(traces):
        raise ValueError(f"need one outcome per trace, got {len(traces)} traces and {len(failed)} outcomes")
    return {
        "columns": list(columns),
        **fit_logistic([failure_features(u, columns) for u in traces], failed, l2),
    }


def fit_logistic(features, failed, l2: float) -> dict:
    """Logistic regression of each episode's outcome on every step's features (one (steps, F) array per
    episode, every step labelled with its episode's outcome); standardized features, L2 penalty, L-BFGS from
    zero (deterministic)."""
    if len(features) != len(failed) or not len(features):
        raise ValueError(
            f"need one outcome per episode, got {len(features)} episodes and {len(failed)} outcomes"
        )
    if len({bool(f) for f in failed}) < 2:
        raise ValueError("fitting a failure model needs validation episodes of both outcomes, got one")
    x = np.concatenate(features)
    y = np.concatenate([np.full(len(f), float(o)) for f, o in zip(features, failed, strict=True)])
    mean, std = x.mean(0), x.std(0) + 1e-6
    xt = torch.tensor((x - mean) / std)
    yt = torch.tensor(y)
    w = torch.zeros(xt.shape[1], dtype=torch.float64, requires_grad=True)
    b = torch.zeros(1, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([w, b], max_iter=500, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(xt @ w + b, yt) + l2 * w.pow(2).sum()
        loss.backward()
        return loss

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the same reduction order in any process: the same model to the last bit
    try:
        opt.step(closure)
    finally:
        torch.set_num_threads(threads)
    return {
        "mean": mean.tolist(),
        "std": std.tolist(),
        "weights": w.detach().tolist(),
        "bias": float(b.detach()),
    }


def logistic_logits(model: dict, x: np.ndarray) -> np.ndarray:
    """A `fit_logistic` model's log-odds of failure at every row of x (steps, F), (steps,)."""
    return (x - np.asarray(model["mean"])) / np.asarray(model["std"]) @ np.asarray(model["weights"]) + model[
        "bias"
    ]


# The judge's learned failure predictor (issue: a predictor trained on the actor's own labelled rollouts): per
# score, its log and the running max of its log so far, and the step; fixed before any run: clip, L2, folds.
SCORE_FEATURE_CLIP = (1e-6, 1e6)
FAILURE_PREDICTOR_L2 = 1e-2
FAILURE_PREDICTOR_FOLDS = 2


def score_features(traces: list[np.ndarray]) -> np.ndarray:
    """The features at every step of one episode from its score traces (each (steps,)), (steps, 2 x scores + 1):
    per score log x_t and max_{t'<=t} log x_t' (x clipped to `SCORE_FEATURE_CLIP`: a 0 or an overflow stays
    finite), then t. Each uses steps 0..t only, so the predictor runs online."""
    logs = [np.log(np.clip(np.asarray(t, dtype=np.float64), *SCORE_FEATURE_CLIP)) for t in traces]
    columns = [c for x in logs for c in (x, np.maximum.accumulate(x))]
    return np.stack([*columns, np.arange(len(logs[0]), dtype=np.float64)], axis=1)


def folds_fittable(failed, folds: int = FAILURE_PREDICTOR_FOLDS) -> bool:
    """Whether every fold's complement (episode i in fold i mod `folds`) holds both outcomes: `fold_models` can
    fit each fold's model."""
    failed = np.asarray(failed, dtype=bool)
    fold = np.arange(len(failed)) % folds
    return all(len(set(failed[fold != f].tolist())) == 2 for f in range(folds))


def fold_models(
    validation: list[np.ndarray],
    failed,
    l2: float = FAILURE_PREDICTOR_L2,
    folds: int = FAILURE_PREDICTOR_FOLDS,
) -> list[dict] | None:
    """The failure predictor's fold models on validation episodes (`score_features` arrays, outcomes `failed`):
    episode i falls in fold i mod `folds`, and model f is `fit_logistic` on every episode outside fold f; None
    when some fold's complement lacks an outcome (no model can be fit)."""
    failed = np.asarray(failed, dtype=bool)
    if len(failed) != len(validation):
        raise ValueError(
            f"need one outcome per episode, got {len(validation)} episodes and {len(failed)} outcomes"
        )
    if not folds_fittable(failed, folds):
        return None
    fold = np.arange(len(validation)) % folds
    return [
        fit_logistic([validation[i] for i in np.flatnonzero(fold != f)], failed[fold != f], l2)
        for f in range(folds)
    ]


def mean_logits(models: list[dict], x: np.ndarray) -> np.ndarray:
    """The fold models' mean log-odds of failure at every row of x (steps, F): the predictor of an episode that
    none of them was fit on."""
    out = np.zeros(len(x))
    for model in models:
        out += logistic_logits(model, x) / len(models)
    return out


def cross_fit_failure_logits(
    validation: list[np.ndarray],
    failed,
    tests: list[np.ndarray],
    l2: float = FAILURE_PREDICTOR_L2,
    folds: int = FAILURE_PREDICTOR_FOLDS,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """A failure predictor fit on validation episodes (`fold_models`), scored on episodes it was not fit on: each
    validation episode's logits come from the model fit on the other folds (so a level set on them is a conformal
    level on unseen episodes), and a test episode's logits are the fold models' mean (`mean_logits`). Returns
    (validation logits, test logits); all inf (never a level) when some fold's complement lacks an outcome."""
    models = fold_models(validation, failed, l2, folds)
    if models is None:
        return [np.full(len(v), np.inf) for v in validation], [np.full(len(t), np.inf) for t in tests]
    return out_of_fold_logits(models, validation), [mean_logits(models, t) for t in tests]


def out_of_fold_logits(models: list[dict], validation: list[np.ndarray]) -> list[np.ndarray]:
    """Each validation episode's log-odds by the fold model not fit on it (episode i in fold i mod len(models))."""
    return [logistic_logits(models[i % len(models)], v) for i, v in enumerate(validation)]


def failure_logits(model: dict, u):
    """The model's log-odds of failure at every step of a u trace, (steps,)."""
    return logistic_logits(model, failure_features(u, tuple(model["columns"])))


def best_alarm_threshold(scores, failed) -> float:
    """The alarm level c maximizing the F1 of "some step's score > c" against the outcomes, over these
    (validation) episodes; ties go to the highest c (fewest alarms)."""
    failed = np.asarray(failed, dtype=bool)
    peaks = np.array([float(np.max(s)) for s in scores])
    candidates = np.unique(np.concatenate([peaks, [peaks.min() - 1.0]]))
    # "some step > c" is "peak > c": F1 over every distinct peak (just below it, the episode alarms).
    alarms = peaks[None, :] > candidates[:, None]  # (candidates, episodes)
    f1 = 2 * (alarms & failed).sum(1) / np.maximum(alarms.sum(1) + failed.sum(), 1)
    best = np.flatnonzero(f1 == f1.max())[-1]  # candidates ascend: ties go to the highest c
    return float(candidates[best])
