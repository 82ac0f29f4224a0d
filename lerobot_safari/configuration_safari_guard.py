"""SafariGuardConfig: any LeRobot policy acts, a calibrated SAFARI policy judges it and stops it in time.

A guarded policy is a LeRobot policy type of its own (`safari_guard`), so unpatched `lerobot-eval
--policy.path=G` and `lerobot-rollout --policy.path=G` run it. Its folder holds the actor (`actor/`, any
pretrained LeRobot policy with its processors) and the judge (`judge/`, a SAFARI policy with its processors);
`safari-guard` writes it.
"""

import math
from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig

SAFE_ACTIONS = ("zero", "hold")
GUARD_SCORES = (
    "u",
    "u_now",
    "intent",
    "ensemble",
    "chunk_shift",
    "chunk_spread",
    "learned",
)  # judge.STEP_SCORES and judge.LEARNED (this module stays torch-free)
# The scores in u's own units (the denoising error over states), where the judge's own query and failure levels
# apply when the guard has no calibrated level of its own; every other score needs one (safari-guard calibrates).
U_LEVEL_SCORES = ("u", "u_now", "intent")
SPREAD_SAMPLES = 8  # score "chunk_spread": the chunks sampled per step (SafariGuardConfig.spread_samples)


@PreTrainedConfig.register_subclass("safari_guard")
@dataclass
class SafariGuardConfig(PreTrainedConfig):
    # The actor and the judge, as folders relative to the guard's own folder (or absolute paths).
    actor_path: str = "actor"
    judge_path: str = "judge"
    actor_type: str = ""  # the actor's policy type (act, diffusion, safari, ...), for the card and checks
    # Once the judge predicts a failure, send the safe action until reset(): "zero" (the zero action, for delta
    # actions as in the SAFARI sims) or "hold" (the current position: absolute joint actions, action =
    # observation.state). false: the guard only scores u and flags predicted failures.
    stop_on_failure: bool = True
    safe_action: str = "zero"
    # The score's level that predicts a failure (u's, or the failure log-odds of "learned"): a conformal threshold from validation rollouts of this actor
    # (`safari-guard --validation_episodes=50`), else the judge's own failure threshold.
    stop_threshold: float | None = None
    # A time-varying stop level instead: one level of the score per step since reset (FAIL-Detect's functional
    # conformal band over this actor's successful validation episodes, `calibration.conformal_band`; past its
    # end, its last value), as `safari-guard --stop_rule=band` writes it. Set, the stop follows it, not stop_threshold.
    stop_band: list[float] | None = None
    # The u level at which the active loop asks for the expert with this guard (`safari-record --guard.path`):
    # u_thr x the judge's held-out quantile of u, over every frame of this actor's successful validation rollouts
    # (safari-guard --validation_episodes); null: the stop threshold. Asking earlier than stopping, it also
    # asks where one high validation episode lifted the conformal stop level.
    query_threshold: float | None = None
    # What the judge scores each step: "u" (u(s_t), imagined along the judge's own BC head) or "intent" (u along
    # the actor's own predicted action chunk imagined through the judge's dynamics; one more chunk prediction
    # per step), "u_now", "ensemble", "chunk_shift", "chunk_spread" (the spread of `spread_samples` chunks the
    # actor samples at s_t: a stochastic actor's, diffusion's; judge.STEP_SCORES), or "learned": the failure log-odds of
    # SAFARI's learned judge (`judge.FailurePredictor`) from every score so far, fit on this actor's labelled
    # calibration episodes (`failure_model`; its knn reference states and rnd networks in
    # failure_predictor.safetensors). The evidence for each: docs/results/judge*/ and docs/guard.md.
    score: str = "u"
    # score "learned": {"scores": the judge's scores it reads, "reference_states": [N, state_dim], "rnd":
    # {"hidden_dims", "out_dim"}, "models": the logistic fold models (`calibration.fold_models`)}; else null.
    failure_model: dict | None = None
    # score "chunk_spread": the chunks the actor samples each step (one batched pass, off its random stream,
    # seeded by `spread_seed`).
    spread_samples: int = SPREAD_SAMPLES
    spread_seed: int = 0
    # The robot's dims of the flat layout's observation.state (safari-guard --obs_layout=flat), or None. Set, the guard reads
    # the task's whole state as one `observation.state` (the only state LeRobot 0.6.1's lerobot-rollout hands a
    # policy) and hands the actor and the judge their split layout: `observation.state` = the dims marked true,
    # `observation.environment_state` = the others, in order.
    flat_robot_dims: list[bool] | None = None
    # What safari-guard measured (validation rollouts): successes, the conformal level, false stops.
    calibration: dict = field(default_factory=dict)
    # Identity: the actor and the judge normalize with their own processors inside the guard.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self):
        super().__post_init__()
        if self.safe_action not in SAFE_ACTIONS:
            raise ValueError(f"safe_action must be one of {SAFE_ACTIONS}, got {self.safe_action!r}")
        if self.flat_robot_dims is not None and (all(self.flat_robot_dims) or not any(self.flat_robot_dims)):
            raise ValueError(
                "flat_robot_dims marks the robot's dims of the flat observation.state: it needs both robot dims (true) "
                f"and environment dims (false), got {self.flat_robot_dims}"
            )
        if self.score not in GUARD_SCORES:
            raise ValueError(f"score must be one of {GUARD_SCORES}, got {self.score!r}")
        if self.spread_samples < 2:
            raise ValueError(
                f"spread_samples must be >= 2 (a spread needs two chunks), got {self.spread_samples}"
            )
        if self.score == "learned":
            missing = [
                k
                for k in ("scores", "reference_states", "rnd", "models")
                if k not in (self.failure_model or {})
            ]
            if missing:
                raise ValueError(
                    f"score 'learned' needs failure_model with {missing} (safari-guard --score=learned writes it), "
                    f"got {self.failure_model}"
                )
            if self.stop_threshold is not None and math.isnan(self.stop_threshold):
                raise ValueError("stop_threshold must be a failure log-odds level (or null), got nan")
        elif self.stop_threshold is not None and not self.stop_threshold >= 0:
            raise ValueError(f"stop_threshold must be a u level >= 0 (or null), got {self.stop_threshold}")
        if self.stop_band is not None and (
            not self.stop_band or not all(math.isfinite(x) and x > 0 for x in self.stop_band)
        ):
            raise ValueError(
                f"stop_band must be a non-empty list of finite score levels > 0, one per step (or null), got "
                f"{self.stop_band if self.stop_band is None or len(self.stop_band) < 8 else self.stop_band[:8]}"
            )
        if self.query_threshold is not None and not (
            math.isfinite(self.query_threshold) and self.query_threshold > 0
        ):
            raise ValueError(
                f"query_threshold must be a finite u level > 0 (or null), got {self.query_threshold}"
            )

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=0.0)  # nothing to train: train the actor and the judge on their own

    def get_scheduler_preset(self):
        return None

    def validate_features(self) -> None:
        if not self.output_features:
            raise ValueError("a guarded policy needs the actor's output features (safari-guard copies them)")

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None
