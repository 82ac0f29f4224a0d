"""The judge: how unfamiliar a state is (its scores), when to ask and when to stop (its levels), and the stop.

One home for everything that judges: `SafariPolicy` (its own query and stop), `SafariGuardPolicy` (any LeRobot
policy acts, a SAFARI policy judges), the record loop's gates, `safari-guard`, `safari-calibrate` and the studies
all read the scores, the levels and the sticky stop from here.

Scores of the current state s_t, each (B,) and NaN-free (an overflow is inf, the safe side of every level):
    u         u(s_t): e averaged over s_t and the T states imagined along the judge's BC head (Sec. III.B)
    u_now     e(s_t): the denoising error of the current state alone (T = 0)
    intent    e averaged along an actor's own predicted action chunk imagined through the judge's dynamics
    knn       the distance from s_t to the nearest training state (judge-normalized): a control
    ensemble  the judge's dynamics ensemble disagreeing on the actor's action: a control
    chunk_shift  the actor's chunk predicted at t against the one it predicted at t-1, over their overlap (action
              side: Sentinel's temporal consistency, FIPER's action key): a peer's score
    rnd       random network distillation on the judge-normalized s_t: a predictor fit to a frozen random
              network on the training states errs where states are novel (FIPER's observation key): a peer's score
    chunk_spread  the spread of a stochastic actor's chunks sampled at s_t (diffusion: FIPER's action key, the
              variance over samples in the judge's normalized action units): a peer's score; 0 for a
              deterministic actor (ACT at inference)

Levels: `level(factor, reference)` = factor x reference, the query (u_thr) and the paper's stop (failure_factor);
the conformal stop is `calibration.conformal_threshold` of validation episodes. Every threshold in the project is
made by one of the two.
"""

import logging

import numpy as np
import torch
from torch import Tensor, nn

from lerobot_safari.calibration import SCORE_FEATURE_CLIP, level, mean_logits, reference_level
from lerobot_safari.imagination import (
    denoising_error,
    fail_safe,
    imagined_uncertainty,
    imagined_uncertainty_cpu,
    intent_uncertainty,
)
from lerobot_safari.networks import mlp

__all__ = [
    "LEARNED",
    "LEARNED_SCORES",
    "SCORES",
    "STEP_SCORES",
    "FailurePredictor",
    "RandomNetworkDistillation",
    "SafariJudge",
    "StickyStop",
    "level",
    "safe_action",
]

SCORES = ("u", "u_now", "intent", "knn", "ensemble", "chunk_shift", "rnd", "chunk_spread")
# The scores a guard can stop on at every step with nothing but the judge's folder and the actor's outputs
# (knn needs the judge's training states and rnd a network fit on them: a guard holds them only for `learned`).
STEP_SCORES = ("u", "u_now", "intent", "ensemble", "chunk_shift", "chunk_spread")
# The scores SAFARI's learned judge reads: those of the judge studies' `learned` rule, chosen on them on tuning
# seeds (docs/results/judge_fresh2_tune/choice.json); chunk_spread came after and costs samples every step.
LEARNED_SCORES = ("u", "u_now", "intent", "knn", "ensemble", "chunk_shift", "rnd")
# SAFARI's learned judge (`FailurePredictor`): the failure log-odds from every score so far.
LEARNED = "learned"
# The rnd score's networks and their fit (the studies' and safari-guard's): hidden dims, outputs, Adam steps,
# batch size, learning rate.
RND_HIDDEN_DIMS = (128, 128)
RND_OUT_DIM = 32
RND_STEPS = 2000
RND_BATCH_SIZE = 256
RND_LR = 1e-3
SAFE_ACTIONS = ("zero", "hold")


def check_hold(safe_action: str, action_dim: int, position_dim: int, position_key: str) -> None:
    """safe_action='hold' sends the current position as the action: it needs action_dim <= the position's dims."""
    if safe_action not in SAFE_ACTIONS:
        raise ValueError(f"safe_action must be one of {SAFE_ACTIONS}, got {safe_action!r}")
    if safe_action == "hold" and action_dim > position_dim:
        raise ValueError(
            f"safe_action='hold' sends the current position as the action: it needs action_dim <= the "
            f"'{position_key}' dim, got {action_dim} > {position_dim} (use safe_action='zero' for delta actions)"
        )


def safe_action(kind: str, position: Tensor, action_dim: int) -> Tensor:
    """The raw action of a stop, (B, action_dim): zero (delta actions), or hold the current raw position (B, D)
    (absolute position actions, action = observation.state's first dims)."""
    if kind == "zero":
        return torch.zeros(position.shape[0], action_dim, dtype=position.dtype, device=position.device)
    return position[:, :action_dim]


def chunk_shift(chunk: Tensor, previous: Tensor) -> Tensor:
    """The mean squared difference between an actor's action chunk predicted at t (B, H, A) and the one it
    predicted at t-1 (B, H, A) over their H-1 overlapping steps (a_t[j] against a_{t-1}[j+1]), (B,)."""
    return ((chunk[:, :-1] - previous[:, 1:]) ** 2).mean(dim=(1, 2))


def chunk_spread(samples: Tensor) -> Tensor:
    """The spread of K action chunks sampled at one state (K, B, H, A): the variance over the samples of every
    step and action dim, averaged over steps and dims, (B,)."""
    if samples.ndim != 4 or samples.shape[0] < 2:
        raise ValueError(f"chunk_spread needs K >= 2 sampled chunks (K, B, H, A), got {tuple(samples.shape)}")
    return samples.var(dim=0, unbiased=False).mean(dim=(-2, -1))


def nearest_distance(states: Tensor, reference: Tensor, chunk: int = 4096) -> Tensor:
    """The Euclidean distance from each state (B, D) to its nearest reference state (N, D), (B,)."""
    return torch.cat(
        [torch.cdist(states, reference[i : i + chunk]).min(dim=-1).values[:, None]
         for i in range(0, len(reference), chunk)], dim=1,
    ).min(dim=1).values  # fmt: skip


def distillation_error(predictor: nn.Module, target: nn.Module, state: Tensor) -> Tensor:
    """Random network distillation's novelty: the squared error of the predictor against the frozen random
    target network at s_t (B, D), averaged over the target's outputs, (B,)."""
    return (predictor(state) - target(state)).pow(2).mean(dim=-1)


class RandomNetworkDistillation(nn.Module):
    """The rnd score's two networks on judge-normalized states: a frozen random `target` and a `predictor`
    trained to match it on the training states (`fit`); novel states keep a large error (Burda et al. 2019)."""

    def __init__(self, state_dim: int, hidden_dims: list[int], out_dim: int, seed: int):
        super().__init__()
        self.hidden_dims, self.out_dim = list(hidden_dims), out_dim
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.target = mlp(state_dim, hidden_dims, out_dim).requires_grad_(False)
            self.predictor = mlp(state_dim, hidden_dims, out_dim)

    def fit(self, states: Tensor, steps: int, batch_size: int, lr: float, seed: int) -> list[float]:
        """Train the predictor on the training states (N, D) by Adam; its losses, one per step."""
        generator = torch.Generator().manual_seed(seed)
        opt = torch.optim.Adam(self.predictor.parameters(), lr=lr)
        losses = []
        with torch.enable_grad():
            for _ in range(steps):
                batch = states[torch.randint(len(states), (batch_size,), generator=generator)]
                loss = distillation_error(self.predictor, self.target, batch).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                losses.append(float(loss.detach()))
        return losses

    @torch.no_grad()
    def forward(self, state: Tensor) -> Tensor:
        return distillation_error(self.predictor, self.target, state)

    @classmethod
    def fit_on(cls, states: Tensor, seed: int) -> "RandomNetworkDistillation":
        """Networks of the default size (RND_*) fit on training states (N, D) by the default fit."""
        rnd = cls(states.shape[-1], list(RND_HIDDEN_DIMS), RND_OUT_DIM, seed=seed)
        rnd.fit(states, RND_STEPS, RND_BATCH_SIZE, RND_LR, seed=seed)
        return rnd


class FailurePredictor(nn.Module):
    """SAFARI's learned judge (`learned`): the log-odds that the actor's episode fails given every judge score so
    far, the logistic fold models of `calibration.fold_models` on `calibration.score_features`, fit on the actor's
    own labelled calibration episodes (validation rollouts or recorded episodes: `safari-guard --score=learned`).
    It holds what two of its inputs need: the judge's training states (knn) and the rnd networks fit on them.

    Per step: `inputs` (the named scores, each (B,)), then `step_features` (their logs and running maxima since
    `reset()`, and the step: `score_features`'s row t, to the last bit), then `logits` (the fold models' mean).
    """

    def __init__(
        self,
        scores: list[str],
        reference_states: Tensor,
        rnd: RandomNetworkDistillation,
        models: list[dict] | None = None,
    ):
        super().__init__()
        unknown = sorted(set(scores) - set(SCORES))
        if unknown or not scores:
            raise ValueError(f"a failure predictor reads some of the judge's scores {SCORES}, got {scores}")
        if reference_states.ndim != 2 or not len(reference_states):
            raise ValueError(
                f"reference_states must be the judge's training states (N, state_dim), got {tuple(reference_states.shape)}"
            )
        self.scores = list(scores)
        self.register_buffer("reference_states", reference_states)
        self.rnd = rnd
        self.models = models
        self.reset()

    def reset(self) -> None:
        self._running_max: np.ndarray | None = None
        self._steps = 0

    @torch.no_grad()
    def inputs(
        self,
        judge: "SafariJudge",
        state: Tensor,
        action: Tensor,
        chunk: Tensor | None,
        previous: Tensor | None,
    ) -> dict[str, Tensor]:
        """Its scores at s_t, each (B,): `SafariJudge.score` with the actor's raw action and chunks."""
        return {
            name: judge.score(
                name, state, action=action, chunk=chunk, reference_states=self.reference_states,
                previous_chunk=previous, rnd=self.rnd,
            )
            for name in self.scores
        }  # fmt: skip

    def step_features(self, scores: dict[str, Tensor]) -> np.ndarray:
        """This step's features (B, 2 x scores + 1): per score log x_t and its running max since `reset()`, then t."""
        x = np.stack([scores[name].detach().cpu().numpy().astype(np.float64) for name in self.scores], axis=1)
        logs = np.log(np.clip(x, *SCORE_FEATURE_CLIP))
        if self._running_max is None or self._running_max.shape != logs.shape:
            self._running_max = logs
        else:
            self._running_max = np.maximum(self._running_max, logs)
        columns = [c for j in range(len(self.scores)) for c in (logs[:, j], self._running_max[:, j])]
        out = np.stack([*columns, np.full(len(logs), float(self._steps))], axis=1)
        self._steps += 1
        return out

    @property
    def is_fit(self) -> bool:
        return bool(self.models)

    def failure_model(self) -> dict:
        """Its description as a guard config stores it (`SafariGuardConfig.failure_model`; the tensors go to
        failure_predictor.safetensors)."""
        return {
            "scores": self.scores, "reference_states": list(self.reference_states.shape),
            "rnd": {"hidden_dims": self.rnd.hidden_dims, "out_dim": self.rnd.out_dim}, "models": self.models,
        }  # fmt: skip

    def logits(self, features: np.ndarray) -> Tensor:
        """The failure log-odds of each row of `features` (B, F), (B,) float64."""
        if not self.is_fit:
            raise RuntimeError(
                "this failure predictor has no fold models yet: safari-guard --score=learned fits them"
            )
        return torch.from_numpy(mean_logits(self.models, features))


def ensemble_disagreement(members: list, batch: dict) -> Tensor:
    """The ensemble gate's score: the variance of separately trained SAFARI members' normalized BC actions on a
    preprocessed batch, averaged over action dims, (B,)."""
    actions = torch.stack([m.model.policy(m.policy_state(batch)) for m in members])  # (M, B, A)
    return actions.var(dim=0, unbiased=False).mean(dim=-1)  # (B,)


class StickyStop:
    """Which episodes of a batch have predicted a failure since `reset()` (sticky), and the step each first did.

    `update(failed)` once per step; `apply(action, safe)` sends the safe action where the flag is up.
    """

    def __init__(self, who: str = "SAFARI"):
        self.who = who
        self.reset()

    def reset(self) -> None:
        self.steps_taken = 0
        self.flags: Tensor | None = None
        self.stop_steps: list[int | None] = []

    def update(self, failed: Tensor) -> list[int]:
        """Raise the flags of the episodes that predict a failure now (B,) bool; the newly raised indices."""
        if self.flags is None or self.flags.shape != failed.shape:
            self.flags = torch.zeros_like(failed)
            self.stop_steps = [None] * failed.shape[0]
        newly = []
        if bool(failed.any()):  # the common step predicts nothing: no mask arithmetic then
            newly = (failed & ~self.flags).nonzero().flatten().tolist()
            self.flags = self.flags | failed
        for i in newly:
            self.stop_steps[i] = self.steps_taken
        self.steps_taken += 1
        return newly

    @property
    def any(self) -> bool:
        return self.flags is not None and bool(self.flags.any())

    def apply(self, action: Tensor, safe: Tensor) -> Tensor:
        """The action (B, A) with the safe action (B, A) wherever a failure was predicted."""
        return torch.where(self.flags[:, None].to(action.device), safe.to(action), action)

    def warn(self, newly: list[int], scores: Tensor, threshold: float, safe_kind: str) -> None:
        logging.warning(
            "%s stopped episode(s) %s of the batch at step %d: failure predicted (score %s > %.4g); "
            "sending the safe action (%s) until reset",
            self.who, newly, self.steps_taken - 1, [round(float(scores[i]), 3) for i in newly], threshold,
            safe_kind,
        )  # fmt: skip


class SafariJudge:
    """The scores, levels and verdicts of one SAFARI policy (its heads and its calibration, read live from it,
    so that `.to(device)` and loading a checkpoint need nothing more)."""

    def __init__(self, owner):
        self._owner = owner  # the SafariPolicy: model heads, config, calibration and normalization buffers

    @property
    def config(self):
        return self._owner.config

    # Scores.

    @torch.no_grad()
    def u(self, state: Tensor, horizon: int | None = None, cpu: bool = False) -> Tensor:
        """u(s_t) of SAFARI states (..., state_dim) -> (...,). `cpu=True` on a CPU tensor: the same equations in
        numpy (at batch 1 a fraction of the torch pass, equal up to float32 rounding: scripts/bench_guard.py)."""
        m = self._owner.model
        horizon = self.config.imagination_horizon if horizon is None else horizon
        if cpu and state.device.type == "cpu":
            return imagined_uncertainty_cpu(m.policy, m.dynamics, m.dae, state, horizon).to(state.device)
        return imagined_uncertainty(m.policy, m.dynamics, m.dae, state, horizon)

    @torch.no_grad()
    def u_now(self, state: Tensor) -> Tensor:
        """e(s_t): the denoising error of the state alone, (...,)."""
        return fail_safe(denoising_error(self._owner.model.dae, state))

    @torch.no_grad()
    def intent(self, state: Tensor, chunk: Tensor) -> Tensor:
        """u along an actor's own predicted chunk (B, H, A) in raw units, its first T actions imagined through the
        judge's dynamics from s_t (B, state_dim), (B,). With the BC head's own actions it is u(s_t)."""
        actions = self._owner.normalized_action(chunk[:, : self.config.imagination_horizon])
        return intent_uncertainty(self._owner.model.dynamics, self._owner.model.dae, state, actions)

    @torch.no_grad()
    def knn(self, state: Tensor, reference_states: Tensor) -> Tensor:
        """The distance from s_t (B, state_dim) to the nearest of the judge's training states (N, state_dim)."""
        return fail_safe(nearest_distance(state, reference_states))

    @property
    def has_ensemble(self) -> bool:
        return len(self._owner.model.dynamics.peers) > 0

    @torch.no_grad()
    def ensemble(self, state: Tensor, action: Tensor) -> Tensor:
        """The dynamics ensemble's disagreement (sum over state dims of the members' variance) on the actor's raw
        action (B, A) at s_t, (B,); NaN (the score is absent) for a judge of one dynamics network."""
        if not self.has_ensemble:
            return torch.full(state.shape[:-1], float("nan"))
        _, spread = self._owner.model.dynamics.step_with_disagreement(
            state, self._owner.normalized_action(action)
        )
        return fail_safe(spread)

    @torch.no_grad()
    def chunk_shift(self, chunk: Tensor, previous_chunk: Tensor | None) -> Tensor:
        """`chunk_shift` of the actor's raw chunks at t and t-1 (B, H, A) in the judge's normalized action units,
        (B,); 0 without a previous chunk (an episode's first step) or for chunks of one step."""
        if previous_chunk is None or chunk.shape[1] < 2:
            return torch.zeros(chunk.shape[0])
        n = self._owner.normalized_action
        return fail_safe(chunk_shift(n(chunk), n(previous_chunk)))

    @torch.no_grad()
    def chunk_spread(self, samples: Tensor) -> Tensor:
        """`chunk_spread` of an actor's raw chunks sampled at s_t (K, B, H, A) in the judge's normalized action
        units, (B,)."""
        return fail_safe(chunk_spread(self._owner.normalized_action(samples)))

    @torch.no_grad()
    def rnd(self, state: Tensor, rnd: RandomNetworkDistillation) -> Tensor:
        """The rnd score of s_t (B, state_dim) by networks fit on the judge's training states, (B,)."""
        return fail_safe(rnd(state))

    def score(
        self,
        name: str,
        state: Tensor,
        *,
        action: Tensor | None = None,
        chunk: Tensor | None = None,
        reference_states: Tensor | None = None,
        previous_chunk: Tensor | None = None,
        rnd: RandomNetworkDistillation | None = None,
        samples: Tensor | None = None,
    ) -> Tensor:
        """One named score of `SCORES` at s_t, (B,). `action` / `chunk` (raw) are the actor's: `ensemble` needs the
        action, `intent` the chunk (None: the judge's own BC head acts, and intent is u), `chunk_shift` the chunk
        and the one before (`previous_chunk`, None at an episode's first step); `knn` needs the reference
        states, `rnd` its networks fit on them (`RandomNetworkDistillation`); `chunk_spread` the actor's chunks
        sampled at s_t (`samples`, raw (K, B, H, A): `modeling_safari_guard.sampled_chunks`)."""
        if name == "u":
            return self.u(state)
        if name == "u_now":
            return self.u_now(state)
        if name == "intent":
            return self.u(state) if chunk is None else self.intent(state, chunk)
        if name == "knn":
            if reference_states is None:
                raise ValueError("the knn score needs the judge's training states (reference_states=...)")
            return self.knn(state, reference_states)
        if name == "ensemble":
            if action is None:
                raise ValueError("the ensemble score needs the actor's action (action=...)")
            return self.ensemble(state, action)
        if name == "chunk_shift":
            if chunk is None:
                raise ValueError("the chunk_shift score needs the actor's predicted chunk (chunk=...)")
            return self.chunk_shift(chunk, previous_chunk)
        if name == "rnd":
            if rnd is None:
                raise ValueError("the rnd score needs networks fit on the judge's training states (rnd=...)")
            return self.rnd(state, rnd)
        if name == "chunk_spread":
            if samples is None:
                raise ValueError("the chunk_spread score needs the actor's sampled chunks (samples=...)")
            return self.chunk_spread(samples)
        raise ValueError(f"unknown score {name!r}; the judge's scores: {SCORES}")

    def scores(self, state: Tensor, **inputs) -> dict[str, Tensor]:
        """Every score of `SCORES` at s_t (knn only with reference_states, ensemble only with action, chunk_shift
        only with chunk, rnd only with rnd, chunk_spread only with samples)."""
        names = [
            n
            for n in SCORES
            if (n != "knn" or inputs.get("reference_states") is not None)
            and (n != "ensemble" or inputs.get("action") is not None)
            and (n != "chunk_shift" or inputs.get("chunk") is not None)
            and (n != "rnd" or inputs.get("rnd") is not None)
            and (n != "chunk_spread" or inputs.get("samples") is not None)
        ]
        return {n: self.score(n, state, **inputs) for n in names}

    # Levels.

    @property
    def is_calibrated(self) -> bool:
        o = self._owner
        return bool(torch.isfinite(o.err_train)) and bool(torch.isfinite(o.heldout_u_quantiles).all())

    def require_calibration(self, what: str) -> None:
        if not self.is_calibrated:
            raise RuntimeError(
                f"SAFARI cannot {what}: the policy is not calibrated (err_train and held-out u are unset). "
                "Run `safari-calibrate --policy_path=...` (or lerobot_safari.training.calibrate_policy) "
                "after training."
            )

    def reference(self) -> Tensor:
        """The u that the factor levels are multiples of: err_train or a held-out quantile (threshold_reference),
        a 0-d tensor."""
        self.require_calibration("set a level")
        o = self._owner
        return reference_level(self.config, o.err_train, o.heldout_u_quantiles)

    @property
    def query_level(self) -> float:
        """u above which the robot asks for an expert demonstration: u_thr x reference."""
        self.require_calibration("gate on uncertainty")
        return float(level(self.config.u_thr, self.reference()))

    @property
    def has_conformal_stop(self) -> bool:
        return not bool(torch.isnan(self._owner.conformal_stop_u))

    @property
    def failure_rule(self) -> str:
        """The rule in use: "conformal" or "factor" (failure_rule="auto" picks conformal when calibrated so)."""
        rule = self.config.failure_rule
        if rule == "auto":
            return "conformal" if self.has_conformal_stop else "factor"
        if rule == "conformal" and not self.has_conformal_stop:
            raise RuntimeError(
                "failure_rule='conformal' needs a stop threshold from validation rollouts: run `safari-calibrate "
                "--policy_path=... --env.type=<task> --validation_episodes=50` (or set failure_rule='factor')"
            )
        return rule

    def stop_level(self, rule: str | None = None) -> float:
        """u above which a failure is predicted: the conformal level, or failure_factor x reference. `rule`: one
        of "conformal", "factor" (None: the config's failure_rule)."""
        self.require_calibration("predict failures")
        rule = self.failure_rule if rule is None else rule
        if rule == "conformal":
            if not self.has_conformal_stop:
                raise RuntimeError("no conformal stop level: calibrate with validation rollouts first")
            return float(self._owner.conformal_stop_u)
        return float(level(self.config.failure_factor, self.reference()))

    def needs_expert(self, uncertainty: Tensor) -> Tensor:
        """The query: u > the query level, elementwise (bool)."""
        return uncertainty > self.query_level

    def predicts_failure(self, uncertainty: Tensor) -> Tensor:
        """The stop's test: u > the stop level, elementwise (bool)."""
        return uncertainty > self.stop_level()
