"""Configuration of the SAFARI policy: every hyperparameter of the method lives here."""

import math
from dataclasses import dataclass, field

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

# The planner settings chosen on tuning starts (docs/results/hybrid/): the default of the five fields below.
MEASURED_PLANNER = {
    "planner_mode": "residual",
    "planner_objective": "trajectory",
    "planner_init_std": 0.1,
    "planner_min_std": 0.02,
    "planner_action_clip": 0.3,
}
# The paper's planner (eq. 1 read literally, wide sampling): what `paper_planner=true` sets.
PAPER_PLANNER = {
    "planner_mode": "paper",
    "planner_objective": "final",
    "planner_init_std": 1.0,
    "planner_min_std": 0.05,
    "planner_action_clip": 2.0,
}
PLANNERS = ("cem", "random_shooting", "gradient")
PLANNER_MODES = ("paper", "residual")
PLANNER_OBJECTIVES = ("final", "trajectory")
THRESHOLD_REFERENCES = ("err_train", "heldout_quantile")
SAFE_ACTIONS = ("zero", "hold")
FAILURE_RULES = ("auto", "factor", "conformal")
# The vector features of SAFARI's state, in this order after the camera codes.
VECTOR_FEATURES = (OBS_STATE, OBS_ENV_STATE)


@PreTrainedConfig.register_subclass("safari")
@dataclass
class SafariConfig(PreTrainedConfig):
    """SAFARI: a BC policy, a learned dynamics model and a denoising autoencoder trained jointly.

    Defaults follow the paper (Di Palo & Johns, "SAFARI: Safe and Active Robot Imitation Learning with
    Imagination") where it gives a value and the measured reference implementation where it does not.

    Thresholds. The paper queries the expert when u > u_thr * err_train and stops when
    u > failure_factor * err_train. With 10-20 demos the autoencoder memorizes its training states and
    held-out expert states score 20-160x err_train, so both thresholds can instead be expressed against
    `heldout_quantile` of u on held-out episodes (`threshold_reference="heldout_quantile"`, the default).
    Both statistics are computed after training (`lerobot_safari.calibration`) and stored in the checkpoint.
    """

    n_obs_steps: int = 1

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
        }
    )

    # A state dim that barely varied in the training episodes (std below this fraction of the median std of its
    # feature's varying dims: the goal or a resting object with one demo, a joint that never moved) is scaled
    # by that median instead. Otherwise any change of it at test time reads as 100-1e15 training stds to the
    # networks, the gate and the stop, and u measures only that dim. 0 = LeRobot's plain mean/std.
    state_std_floor: float = 0.05
    # Such a dim named `<vector>.<x|y|z>` (a position, a goal) takes instead the median std of its sibling axes
    # that did vary: the same quantity in the same units, where the feature median mixes in velocities 10x
    # smaller (the goal height of 4 demos whose goals lay on the table, a cube never lifted in them). Applied
    # from the dataset's feature names (`state_names`). Chosen on tuning seeds (docs/calibration.md): false is
    # the feature median alone, as before.
    state_std_floor_axes: bool = True
    # One name per dim of each state feature, from the dataset (LeRobot's make_policy hands its features to
    # `set_dataset_feature_metadata`; in-process training sets them too): what `state_std_floor_axes` reads.
    state_names: dict[str, list[str]] = field(default_factory=dict)

    # Policy. f_theta(s) -> a, trained with behaviour cloning (MSE).
    policy_hidden_dims: list[int] = field(default_factory=lambda: [128, 128, 128])
    policy_loss_weight: float = 1.0

    # Dynamics. d_gamma(s, a) -> delta s, s' = s + delta s (normalized units).
    dynamics_hidden_dims: list[int] = field(default_factory=lambda: [128, 128])
    dynamics_loss_weight: float = 1.0
    # Members of a dynamics ensemble (PETS, Chua et al. 2018): 1 = one network. Every member is trained on
    # the same transitions from its own initialization; the first one predicts (imagination, planning), the
    # spread of all of them measures where the model is not to be trusted (`planner_pessimism`).
    dynamics_ensemble_size: int = 1

    # DAE. g_phi: s + N(0, sigma^2) -> s; e(s) = sum_i (s_i - g(s)_i)^2.
    dae_hidden_dims: list[int] = field(default_factory=lambda: [64])
    dae_latent_dim: int = 16
    dae_noise_std: float = 0.1
    dae_loss_weight: float = 1.0
    # A second DAE on the pair [s, a] (same sizes, noise and weight): how familiar an action is *at* a state,
    # which the state DAE cannot tell (`planner_action_familiarity`).
    state_action_dae: bool = False

    # State. s = [code of each camera (sorted by key), observation.state, observation.environment_state]
    # for whatever subset the dataset has (observation.state is required). Camera frames of any size are
    # resized to vision_image_size x vision_image_size (processor step `safari_resize_images`) and encoded
    # by one frozen conv autoencoder shared by all cameras: one artifact to train and ship, trained on the
    # frames of every camera, one batched encoder call per step. Its standardized code is part of s.
    # The autoencoder is trained beforehand (safari-train-encoder, from a sim or a dataset's own frames); its
    # weights are copied into the policy, so a saved policy no longer needs this folder.
    vision_encoder_path: str | None = None
    vision_image_size: int = 32
    vision_latent_dim: int = 16
    vision_channels: int = 32

    # Imagination. u(s_t) = mean of e over s_t and T imagined states under the policy and the dynamics.
    imagination_horizon: int = 5

    # Planner. Eq. (1): a_t = f(s_t) + beta * a_p0, a_p minimizing the uncertainty of the planned states.
    # Defaults: the variant chosen on tuning starts (docs/results/hybrid/); the paper's is `paper_planner=true`.
    beta: float = 0.2
    planner: str = "cem"
    plan_horizon: int = 5
    # One population around the warm start, zero residual (BC) included: 32 x 1 scored like CEM 128 x 3 at a
    # fifth of the cost (docs/results/hybrid_lean/).
    planner_samples: int = 32
    planner_iterations: int = 1
    planner_elites: int = 16
    # Trust region: sampling std at the start and its floor, and planned values clamped to +-planner_action_clip
    # (normalized action units, i.e. standard deviations). Paper-like: 1.0, 0.05, 2.0.
    # Unset (None): MEASURED_PLANNER's value, or PAPER_PLANNER's with paper_planner=true.
    planner_init_std: float | None = None
    planner_min_std: float | None = None
    planner_action_clip: float | None = None
    # "final": u of the final planned state (eq. 1); "trajectory": mean DAE error over the planned states.
    planner_objective: str | None = None
    # "paper": plan whole action sequences a_p and roll the dynamics on a_p alone (eq. 1 read literally);
    # "residual": plan residuals delta, imagined actions f(s_k) + beta * delta_k (what the robot will do).
    planner_mode: str | None = None
    # Pessimism (MOPO, Yu et al. 2020): weight of the ensemble's disagreement (sum over state dimensions of
    # the variance of the members' predicted deltas, normalized units) added to the cost of every planned
    # step, so that the plan avoids actions whose outcome the model cannot agree on. 0 = off; > 0 needs
    # dynamics_ensemble_size >= 2.
    planner_pessimism: float = 0.0
    # Weight of the state-action DAE's error on every planned pair (s_hat_k, a_k) added to the plan's cost:
    # a learned trust region around the actions the expert took in such states. 0 = off; > 0 needs
    # state_action_dae.
    planner_action_familiarity: float = 0.0
    # planner="gradient": Adam step size on the plan (normalized action units); planner_iterations steps.
    planner_lr: float = 0.1
    # Apply the plan's correction only where u(s_t) > hybrid_gate x the thresholds' reference (the held-out q90
    # of u by default; needs calibration), i.e. steer only where the state is unfamiliar and act as BC
    # elsewhere. 0 = always (eq. 1).
    hybrid_gate: float = 0.0
    # One flag for the paper's planner: the five fields of PAPER_PLANNER (planner_mode="paper",
    # planner_objective="final", init std 1.0, min std 0.05, clip 2.0); one of them set to another value as
    # well is refused, naming it.
    paper_planner: bool = False

    # Gating and stop.
    threshold_reference: str = "heldout_quantile"
    heldout_quantile: float = 0.9
    u_thr: float = 1.5
    failure_factor: float = 3.0
    # Held-out frames with a state dim beyond this many training stds are left out of the held-out quantiles
    # (one odd held-out demo set the stack's threshold 1e4 x too high: docs/results/table1/stack_outlier_check/).
    # If every held-out frame is that far out, all are kept. 0 = keep every frame.
    calibration_outlier_std: float = 100.0
    # Which threshold predicts a failure (and stops): "factor" = failure_factor x the reference (the paper's);
    # "conformal" = the episode-max u quantile of successful validation rollouts (`safari-calibrate
    # --validation_episodes=50 --false_stop_rate=0.1`); "auto" = conformal when calibrated so. Factor stopped 45 percent
    # of nominal successes, conformal 6 percent (docs/results/faults/).
    failure_rule: str = "auto"
    # Once a failure is predicted, output the safe action for the rest of the episode (until reset()):
    # "zero" = the zero action (delta actions, as in the SAFARI sims), "hold" = the current position
    # (absolute joint-position actions, as LeRobot's arms: action = observation.state, same dims).
    stop_on_failure: bool = False
    safe_action: str = "zero"

    # Training presets.
    optimizer_lr: float = 1e-3
    optimizer_weight_decay: float = 0.0
    optimizer_grad_clip_norm: float = 10.0

    def _save_pretrained(self, save_directory) -> None:
        """config.json with the planner fields that `resolve_planner` filled written as unset (null), so that a
        saved policy loaded with --policy.paper_planner=true (or false) takes that planner's values."""
        import copy

        source = PAPER_PLANNER if self.paper_planner else MEASURED_PLANNER
        saved = copy.copy(self)
        for name, value in source.items():
            if getattr(saved, name) == value:
                setattr(saved, name, None)
        PreTrainedConfig._save_pretrained(saved, save_directory)

    def resolve_planner(self) -> None:
        """Fill the unset planner fields from MEASURED_PLANNER, or PAPER_PLANNER with paper_planner=true; a
        field given another value than the paper's together with paper_planner=true is a ValueError naming it."""
        source = PAPER_PLANNER if self.paper_planner else MEASURED_PLANNER
        for name, value in source.items():
            given = getattr(self, name)
            if given is None:
                setattr(self, name, value)
            elif self.paper_planner and given != value:
                raise ValueError(
                    f"paper_planner=true sets {name}={value!r}, but {name}={given!r} was given: drop one of the two"
                )

    def __post_init__(self):
        super().__post_init__()
        self.resolve_planner()
        for name in ("beta", "dae_noise_std", "heldout_quantile", "u_thr", "failure_factor", "planner_init_std",
                     "planner_min_std", "planner_action_clip", "optimizer_lr"):  # fmt: skip
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be a finite number, got {getattr(self, name)}")
        if self.n_obs_steps != 1:
            raise ValueError(
                f"n_obs_steps must be 1 (SAFARI acts on the current state), got {self.n_obs_steps}"
            )
        for name in ("policy_hidden_dims", "dynamics_hidden_dims", "dae_hidden_dims"):
            dims = getattr(self, name)
            if any(d < 1 for d in dims):
                raise ValueError(f"{name} must contain positive widths, got {dims}")
        if self.dae_latent_dim < 1:
            raise ValueError(f"dae_latent_dim must be >= 1, got {self.dae_latent_dim}")
        if self.dae_noise_std < 0:
            raise ValueError(f"dae_noise_std must be >= 0, got {self.dae_noise_std}")
        if self.imagination_horizon < 0:
            raise ValueError(f"imagination_horizon must be >= 0, got {self.imagination_horizon}")
        if self.beta < 0:
            raise ValueError(f"beta must be >= 0 (0 = plain BC), got {self.beta}")
        if self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {self.planner!r}")
        if self.planner_objective not in PLANNER_OBJECTIVES:
            raise ValueError(
                f"planner_objective must be one of {PLANNER_OBJECTIVES}, got {self.planner_objective!r}"
            )
        if self.planner_mode not in PLANNER_MODES:
            raise ValueError(f"planner_mode must be one of {PLANNER_MODES}, got {self.planner_mode!r}")
        if not self.planner_lr > 0:
            raise ValueError(f"planner_lr must be > 0, got {self.planner_lr}")
        if self.plan_horizon < 1:
            raise ValueError(f"plan_horizon must be >= 1, got {self.plan_horizon}")
        if self.planner_samples < 2:
            raise ValueError(f"planner_samples must be >= 2, got {self.planner_samples}")
        if self.planner_iterations < 1:
            raise ValueError(f"planner_iterations must be >= 1, got {self.planner_iterations}")
        if not 1 <= self.planner_elites <= self.planner_samples:
            raise ValueError(
                f"planner_elites must be in [1, planner_samples={self.planner_samples}], got {self.planner_elites}"
            )
        if self.planner_init_std <= 0 or self.planner_min_std < 0 or self.planner_action_clip <= 0:
            raise ValueError(
                "planner_init_std and planner_action_clip must be > 0 and planner_min_std >= 0, got "
                f"{self.planner_init_std}, {self.planner_action_clip}, {self.planner_min_std}"
            )
        if self.threshold_reference not in THRESHOLD_REFERENCES:
            raise ValueError(
                f"threshold_reference must be one of {THRESHOLD_REFERENCES}, got {self.threshold_reference!r}"
            )
        if not 0.0 <= self.heldout_quantile <= 1.0:
            raise ValueError(f"heldout_quantile must be in [0, 1], got {self.heldout_quantile}")
        if self.vision_latent_dim < 1 or self.vision_channels < 1:
            raise ValueError(
                f"vision_latent_dim and vision_channels must be >= 1, got {self.vision_latent_dim}, "
                f"{self.vision_channels}"
            )
        if self.failure_rule not in FAILURE_RULES:
            raise ValueError(f"failure_rule must be one of {FAILURE_RULES}, got {self.failure_rule!r}")
        if self.safe_action not in SAFE_ACTIONS:
            raise ValueError(f"safe_action must be one of {SAFE_ACTIONS}, got {self.safe_action!r}")
        if self.dynamics_ensemble_size < 1:
            raise ValueError(f"dynamics_ensemble_size must be >= 1, got {self.dynamics_ensemble_size}")
        if self.planner_pessimism < 0 or (self.planner_pessimism > 0 and self.dynamics_ensemble_size < 2):
            raise ValueError(
                f"planner_pessimism must be >= 0, and > 0 only with an ensemble (dynamics_ensemble_size >= 2); "
                f"got planner_pessimism={self.planner_pessimism}, dynamics_ensemble_size={self.dynamics_ensemble_size}"
            )
        if self.planner_action_familiarity < 0 or (
            self.planner_action_familiarity > 0 and not self.state_action_dae
        ):
            raise ValueError(
                "planner_action_familiarity must be >= 0, and > 0 only with state_action_dae=true; got "
                f"planner_action_familiarity={self.planner_action_familiarity}, state_action_dae={self.state_action_dae}"
            )
        if not self.calibration_outlier_std >= 0:
            raise ValueError(
                f"calibration_outlier_std must be >= 0 (0 = keep every frame), got {self.calibration_outlier_std}"
            )
        if not 0.0 <= self.state_std_floor <= 1.0:
            raise ValueError(f"state_std_floor must be in [0, 1], got {self.state_std_floor}")
        if self.hybrid_gate < 0:
            raise ValueError(f"hybrid_gate must be >= 0 (0 = correct at every step), got {self.hybrid_gate}")
        if self.u_thr <= 0 or self.failure_factor <= 0:
            raise ValueError(f"u_thr and failure_factor must be > 0, got {self.u_thr}, {self.failure_factor}")

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(
            lr=self.optimizer_lr,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> None:
        return None

    def set_dataset_feature_metadata(self, features: dict) -> None:
        """LeRobot's hook (policies.factory.make_policy): keep the names of the state features' dims."""
        self.state_names = {
            key: [str(n) for n in ft["names"]]
            for key, ft in features.items()
            if key in (OBS_STATE, OBS_ENV_STATE) and isinstance(ft.get("names"), list)
        }

    def validate_features(self) -> None:
        inputs = self.input_features or {}
        state = inputs.get(OBS_STATE)
        if state is None:
            raise ValueError(
                f"SAFARI needs the input feature '{OBS_STATE}' (a 1-d state vector); "
                f"got input features {sorted(inputs)}"
            )
        for key, kind in ((OBS_STATE, FeatureType.STATE), (OBS_ENV_STATE, FeatureType.ENV)):
            ft = inputs.get(key)
            if ft is not None and (ft.type is not kind or len(ft.shape) != 1):
                raise ValueError(
                    f"'{key}' must be a {kind.value} feature of shape (dim,), got {ft.type} {ft.shape}"
                )
        images = self.image_features
        others = sorted(k for k in inputs if k not in VECTOR_FEATURES and k not in images)
        if others:
            raise ValueError(
                f"SAFARI reads {list(VECTOR_FEATURES)} and camera features (observation.images.*); the input "
                f"features {others} are neither: remove or rename them (e.g. with --rename_map)"
            )
        for key, image in images.items():
            if len(image.shape) != 3 or image.shape[0] != 3:
                raise ValueError(f"'{key}' must be an RGB image of shape (3, H, W), got {image.shape}")
        if images and self.vision_encoder_path is None:
            raise ValueError(
                f"{sorted(images)} are camera features: SAFARI encodes them with a frozen vision autoencoder. "
                "Train one on your frames (safari-train-encoder --dataset.repo_id=... --dataset.root=..., or from "
                "a sim with --env.type=...) and pass its folder as --policy.vision_encoder_path"
            )
        if self.vision_image_size % 8 != 0 or self.vision_image_size < 8:
            raise ValueError(
                f"vision_image_size must be a positive multiple of 8, got {self.vision_image_size}"
            )
        action = (self.output_features or {}).get(ACTION)
        if action is None or action.type is not FeatureType.ACTION or len(action.shape) != 1:
            raise ValueError(
                f"SAFARI needs the output feature '{ACTION}' of type ACTION and shape (action_dim,), "
                f"got output features {self.output_features}"
            )

    @property
    def image_keys(self) -> list[str]:
        return sorted(self.image_features)

    @property
    def vector_keys(self) -> list[str]:
        return [k for k in VECTOR_FEATURES if k in (self.input_features or {})]

    @property
    def state_layout(self) -> list[tuple[str, int]]:
        """(feature, width) of each block of SAFARI's state s, in order: camera codes, then the vectors."""
        codes = [(k, self.vision_latent_dim) for k in self.image_keys]
        return codes + [(k, self.input_features[k].shape[0]) for k in self.vector_keys]

    @property
    def state_dim(self) -> int:
        """Dimension of SAFARI's state s (all blocks of `state_layout`)."""
        return sum(width for _, width in self.state_layout)

    @property
    def action_dim(self) -> int:
        return self.output_features[ACTION].shape[0]

    @property
    def observation_delta_indices(self) -> list[int]:
        # The current state and the next one: the dynamics pair (s_t, a_t, s_{t+1}). LeRobot pads past an
        # episode's end and flags it in `observation.state_is_pad`, so no pair crosses an episode boundary.
        return [0, 1]

    @property
    def action_delta_indices(self) -> list[int]:
        return [0]

    @property
    def reward_delta_indices(self) -> None:
        return None
