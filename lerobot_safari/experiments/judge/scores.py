"""The judge's scores of a foreign actor at one step, batched over the episodes running in lock-step.

u_bc      u(s_t): the judge's imagined uncertainty along its own BC head (T steps), the guard's score
u_now     e(s_t): the denoising error of the current state alone (T = 0)
u_intent  the denoising error along the actor's own predicted action chunk (its first T actions) imagined
          through the judge's dynamics: what the actor intends, not what the judge's BC head would do
knn       the distance from s_t to the nearest training state (judge-normalized): a reviewer's control
ensemble  the disagreement of the judge's dynamics ensemble on the actor's action (sum over state dims of
          the members' variance): the other control
"""

import torch
from torch import Tensor

from lerobot_safari.imagination import denoising_error, imagined_uncertainty, intent_uncertainty
from lerobot_safari.modeling_safari import SafariPolicy

SCORES = ("u_bc", "u_now", "u_intent", "knn", "ensemble")


def nearest_distance(states: Tensor, reference: Tensor, chunk: int = 4096) -> Tensor:
    """The Euclidean distance from each state (B, D) to its nearest reference state (N, D), (B,)."""
    return torch.cat(
        [torch.cdist(states, reference[i : i + chunk]).min(dim=-1).values[:, None]
         for i in range(0, len(reference), chunk)], dim=1,
    ).min(dim=1).values  # fmt: skip


@torch.no_grad()
def judge_scores(
    judge: SafariPolicy,
    state: Tensor,
    action: Tensor,
    intent: Tensor | None,
    train_states: Tensor,
) -> dict[str, Tensor]:
    """Every score of `SCORES` at s_t, each (B,), NaN-free (an overflow is inf).

    Args:
        state: (B, state_dim) the judge's s_t.
        action: (B, A) the actor's raw action at s_t.
        intent: (B, H, A) the actor's raw predicted chunk at s_t (its first T = imagination_horizon actions are
            imagined), or None when the actor is the judge's own BC head (then u_intent is u_bc).
        train_states: (N, state_dim) the judge's states of its training frames.
    """
    m, horizon = judge.model, judge.config.imagination_horizon
    u_bc = imagined_uncertainty(m.policy, m.dynamics, m.dae, state, horizon)
    if intent is None:
        u_intent = u_bc
    else:
        u_intent = intent_uncertainty(m.dynamics, m.dae, state, judge.normalized_action(intent[:, :horizon]))
    if m.dynamics.peers:
        _, ensemble = m.dynamics.step_with_disagreement(state, judge.normalized_action(action))
        ensemble = torch.nan_to_num(ensemble, nan=float("inf"))
    else:  # a judge of one dynamics network has no disagreement: NaN marks the score as absent
        ensemble = torch.full_like(u_bc, float("nan"))
    return {
        "u_bc": u_bc,  # imagined_uncertainty and intent_uncertainty are NaN-free already
        "u_now": torch.nan_to_num(denoising_error(m.dae, state), nan=float("inf")),
        "u_intent": u_intent,
        "knn": torch.nan_to_num(nearest_distance(state, train_states), nan=float("inf")),
        "ensemble": ensemble,
    }
