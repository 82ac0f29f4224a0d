"""Which state dimensions make u large? Per episode, the step of peak u and the dims with the largest DAE errors
there, against the same dims' errors on held-out demos (a diagnosis for a gate that fires on every episode)."""

import numpy as np
import torch
from lerobot.datasets import LeRobotDatasetMetadata
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import OBS_STATE

from lerobot_safari import SafariConfig
from lerobot_safari.evaluation import rollout_policy
from lerobot_safari.training import load_frames, state_dim_names, train_and_calibrate


def dae_error_per_dim(policy, states: torch.Tensor) -> torch.Tensor:
    """(s_i - g(s)_i)^2 for every dimension i of (N, state_dim) normalized states: e(s) before its sum."""
    with torch.no_grad():
        return (states - policy.model.dae(states)).pow(2)


def u_dims_report(
    root,
    repo_id: str,
    env_cfg: EnvConfig,
    n_train: int,
    n_heldout: int,
    steps: int,
    starts: list[int],
    top: int = 4,
) -> dict:
    """Train on the first n_train episodes of the dataset, calibrate on the next n_heldout, run BC on `starts`."""
    torch.manual_seed(0)
    trained = train_and_calibrate(
        SafariConfig(device="cpu"), repo_id, root, list(range(n_train)),
        list(range(n_train, n_train + n_heldout)), steps, progress=False,
    )  # fmt: skip
    policy = trained.policy
    results = rollout_policy(
        policy,
        trained.preprocessor,
        trained.postprocessor,
        env_cfg,
        starts,
        progress=False,
        record_states=True,
    )
    held = load_frames(repo_id, root, trained.heldout_episodes, policy.config, trained.preprocessor)[
        OBS_STATE
    ]
    names = state_dim_names(policy.config, LeRobotDatasetMetadata(repo_id, root=root).features)
    held_q99 = torch.quantile(dae_error_per_dim(policy, held), 0.99, dim=0)
    with torch.no_grad():
        u_held = policy.imagined_uncertainty(held)
    episodes = []
    for start, r in zip(starts, results, strict=True):
        states = torch.tensor(r.states, dtype=torch.float32)
        with torch.no_grad():
            u = policy.imagined_uncertainty(states).numpy()
        peak = int(np.argmax(u))
        err = dae_error_per_dim(policy, states[peak : peak + 1])[0]
        dims = torch.argsort(err, descending=True)[:top].tolist()
        episodes.append({
            "start": start, "success": bool(r.success), "peak_step": peak, "peak_u": float(u[peak]),
            "peak_dae_error": float(err.sum()), "top_dims": dims, "top_dim_names": [names[d] for d in dims], "top_dim_errors": [float(err[d]) for d in dims],
            "heldout_q99_of_top_dims": [float(held_q99[d]) for d in dims],
        })  # fmt: skip
    return {
        "heldout_u_q90": float(torch.quantile(u_held, 0.9)),
        "query_threshold": policy.query_threshold,
        "imagination_horizon": policy.config.imagination_horizon,
        "episodes": episodes,
    }
