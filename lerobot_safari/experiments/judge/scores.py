"""The judge's scores of a foreign actor at one step, as the studies store them (`SafariJudge`'s named scores).

Stored name -> the judge's score:
u_bc      u        u(s_t) along the judge's own BC head (T steps), the guard's default score
u_now     u_now    e(s_t) alone (T = 0)
u_intent  intent   u along the actor's own predicted action chunk imagined through the judge's dynamics
knn       knn      the distance from s_t to the nearest training state (judge-normalized): a reviewer's control
ensemble  ensemble the disagreement of the judge's dynamics ensemble on the actor's action: the other control
chunk_shift  chunk_shift  the actor's chunk at t against its chunk at t-1 over their overlap: a peer's action-side
          score (traces stored before it was added lack it; the report leaves it out there)
rnd       rnd      random network distillation on the judge-normalized s_t (networks fit on the training states):
          a peer's observation-side novelty (FIPER's observation key; likewise absent from older traces)
chunk_spread  chunk_spread  the spread of the actor's chunks sampled at s_t (`spread_samples` of them: FIPER's
          action key for a stochastic actor, diffusion); NaN where the study samples none (spread_samples 0)
"""

import torch
from torch import Tensor

from lerobot_safari.judge import LEARNED_SCORES, RandomNetworkDistillation
from lerobot_safari.modeling_safari import SafariPolicy

# The stored traces' names of the judge's scores (the raw files' schema, kept so that every stored study reads).
STORED_NAMES = {
    "u_bc": "u", "u_now": "u_now", "u_intent": "intent", "knn": "knn", "ensemble": "ensemble",
    "chunk_shift": "chunk_shift", "rnd": "rnd", "chunk_spread": "chunk_spread",
}  # fmt: skip
SCORES = tuple(STORED_NAMES)
# The stored scores the `learned` rule reads: the guard's learned judge's (judge.LEARNED_SCORES).
LEARNED_INPUTS = tuple(stored for stored, name in STORED_NAMES.items() if name in LEARNED_SCORES)


@torch.no_grad()
def judge_scores(
    judge: SafariPolicy,
    state: Tensor,
    action: Tensor,
    intent: Tensor | None,
    train_states: Tensor,
    previous_intent: Tensor | None = None,
    rnd: RandomNetworkDistillation | None = None,
    samples: Tensor | None = None,
) -> dict[str, Tensor]:
    """Every score of `SCORES` at s_t, each (B,), NaN-free (an overflow is inf; `ensemble` is NaN, absent, for a
    judge of one dynamics network; `chunk_shift` NaN for the judge's own BC head, which predicts no chunk; `rnd`
    NaN without its networks; `chunk_spread` NaN without sampled chunks).

    Args:
        state: (B, state_dim) the judge's s_t.
        action: (B, A) the actor's raw action at s_t.
        intent: (B, H, A) the actor's raw predicted chunk at s_t, or None when the actor is the judge's own BC
            head (then u_intent is u_bc).
        train_states: (N, state_dim) the judge's states of its training frames.
        previous_intent: (B, H, A) the actor's chunk of the step before (None at the episodes' first step).
        rnd: the rnd score's networks, fit on `train_states` (None: no rnd score).
        samples: (K, B, H, A) the actor's raw chunks sampled at s_t (None: no chunk_spread score).
    """
    inputs = {
        "action": action,
        "chunk": intent,
        "reference_states": train_states,
        "previous_chunk": previous_intent,
        "rnd": rnd,
        "samples": samples,
    }
    return {
        stored: torch.full(state.shape[:-1], float("nan"))
        if (name == "chunk_shift" and intent is None)
        or (name == "rnd" and rnd is None)
        or (name == "chunk_spread" and samples is None)
        else judge.judge.score(name, state, **inputs)
        for stored, name in STORED_NAMES.items()
    }
