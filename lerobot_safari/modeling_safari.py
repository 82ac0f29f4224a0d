"""SAFARI policy: behaviour cloning with imagined-rollout uncertainty, hybrid MPC acting and failure stops.

Di Palo & Johns, "SAFARI: Safe and Active Robot Imitation Learning with Imagination". Everything in this
module works on normalized tensors; normalization lives in `processor_safari.py`.
"""

import math
from pathlib import Path

import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn

from lerobot_safari.calibration import N_QUANTILE_LEVELS, err_train, heldout_quantiles, level
from lerobot_safari.checkpoint import WEIGHTS_DIGEST, file_sha256, load_checked_state, write_digest  # noqa: F401
from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.inputs import check_finite, check_input  # noqa: F401  (check_finite: re-exported)
from lerobot_safari.judge import SafariJudge, StickyStop, check_hold, safe_action
from lerobot_safari.networks import SafariDenoisingAutoencoder, SafariDynamicsNet, SafariPolicyNet
from lerobot_safari.normalization import affine_normalization, floored_state_stats
from lerobot_safari.planner import plan_familiar_actions, shift_plan
from lerobot_safari.vision import ENCODER_WEIGHTS, SafariConvAutoencoder

OBS_STATE_IS_PAD = f"{OBS_STATE}_is_pad"
# SAFARI's state s, already computed (camera codes included): with a frozen encoder, in-process training encodes
# every frame once instead of at every gradient step (`training.train_policy`); policy_state passes it through.
SAFARI_STATE = "observation.safari_state"


class SafariPolicy(PreTrainedPolicy):
    """SAFARI as a LeRobot policy.

    After `select_action`, `last_uncertainty` holds u(s_t) for each batch element and, once calibrated,
    `failure_predicted` says which episodes have crossed the failure threshold since the last `reset()`.
    """

    config_class = SafariConfig
    name = "safari"

    def __init__(self, config: SafariConfig, dataset_stats: dict | None = None, **kwargs):
        if not isinstance(config, SafariConfig):
            kind = getattr(config, "type", type(config).__name__)
            raise TypeError(
                f"SafariPolicy needs a SafariConfig (policy type 'safari'), got a config of policy type {kind!r}: "
                "this checkpoint belongs to another policy (load it with that policy's class)"
            )
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.vision = make_frozen_vision_encoder(config) if config.image_keys else None
        self.model = SafariModel(config)
        self.judge = SafariJudge(self)  # scores, levels and the stop, read from these heads and buffers
        self.stop = StickyStop("SAFARI")
        # Calibration (lerobot_safari.calibration), saved with the weights. NaN = not calibrated.
        self.register_buffer("err_train", torch.tensor(float("nan")))
        self.register_buffer("heldout_u_quantiles", torch.full((N_QUANTILE_LEVELS,), float("nan")))
        # The conformal stop threshold from validation rollouts (`set_conformal_stop`); NaN = none.
        self.register_buffer("conformal_stop_u", torch.tensor(float("nan")))
        # Raw -> normalized maps (norm = (raw - shift) / scale) of the action and state, from the dataset
        # statistics the policy is built with: the safe action of a stop is defined in raw units.
        a, d = config.action_dim, config.input_features[OBS_STATE].shape[0]
        for name, size in (("action_shift", a), ("action_scale", a), ("state_shift", d), ("state_scale", d)):
            self.register_buffer(name, torch.full((size,), float("nan")))
        if dataset_stats is not None:
            self.set_normalization(floored_state_stats(config, dataset_stats))
        check_hold(config.safe_action, a, d, OBS_STATE)
        if self.vision is not None:
            # True once trained encoder weights are in: loaded from the path now, or from a checkpoint later.
            self.register_buffer("vision_ready", torch.tensor(self.vision.ready))
        self.reset()

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        """LeRobot's folder (config.json, model.safetensors) plus the SHA-256 of the weights file, so that a
        file changed after saving is refused when loaded."""
        super()._save_pretrained(save_directory, state_dict)
        write_digest(Path(save_directory) / "model.safetensors")

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        """Load weights from safetensors only (never pickle), strictly (`checkpoint.load_checked_state`): a
        missing, extra, truncated or corrupt tensor is a clear error, the policy's own "not set yet" markers
        (uncalibrated, built without dataset statistics) load as they were saved."""
        model.load_state_dict(load_checked_state(model, model_file), strict=True)
        return model  # from_pretrained moves it to config.device

    def get_optim_params(self) -> dict:
        return [p for p in self.parameters() if p.requires_grad]  # the vision encoder stays frozen

    def policy_state(self, batch: dict[str, Tensor]) -> Tensor:
        """SAFARI's state s from a (normalized) batch, blocks in `config.state_layout` order: the standardized
        code of each camera frame (resized to vision_image_size by the preprocessor), observation.state,
        observation.environment_state. Leading dimensions are kept: (..., state_dim). A batch that carries the
        state already computed (SAFARI_STATE) is passed through."""
        if isinstance(batch, dict) and SAFARI_STATE in batch:
            return checked_input(batch, SAFARI_STATE, (self.config.state_dim,))
        parts = []
        if self.vision is not None:
            if not bool(self.vision_ready):
                raise RuntimeError(
                    f"the vision encoder was never loaded: {self.config.vision_encoder_path!r} did not exist when "
                    "the policy was built and no trained checkpoint was loaded"
                )
            size = self.config.vision_image_size
            frames = [checked_input(batch, key, (3, size, size)) for key in self.config.image_keys]
            with torch.no_grad():
                codes = self.vision.encode(torch.stack(frames, dim=-4))  # (..., cameras, latent): one call
            parts.append(codes.flatten(-2))
        for key in self.config.vector_keys:
            parts.append(checked_input(batch, key, self.config.input_features[key].shape))
        return torch.cat(parts, dim=-1) if len(parts) > 1 else parts[0]

    @torch.no_grad()
    def set_normalization(self, dataset_stats: dict) -> None:
        """Store the affine raw -> normalized maps of the action and state (LeRobot's normalizer formulas)."""
        for key, prefix in ((ACTION, "action"), (OBS_STATE, "state")):
            ft = self.config.output_features.get(key) or self.config.input_features.get(key)
            mode = self.config.normalization_mapping.get(ft.type.value)
            shift, scale = affine_normalization(
                dataset_stats.get(key, {}), mode, getattr(self, f"{prefix}_shift")
            )
            getattr(self, f"{prefix}_shift").copy_(shift)
            getattr(self, f"{prefix}_scale").copy_(scale)

    def normalized_action(self, raw: Tensor) -> Tensor:
        """Raw actions (..., action_dim) in this policy's normalized action space (another policy's actions)."""
        return (raw.to(self.action_shift) - self.action_shift) / self.action_scale

    def reset(self):
        """Clear the planner's warm start and the per-episode uncertainty and failure state."""
        self._plan: Tensor | None = None
        self.last_uncertainty: Tensor | None = None
        self.stop.reset()

    # Training.

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Joint loss of the three heads on a batch with observation deltas [0, 1] and action delta [0].

        Dynamics pairs whose next state is padding (`observation.state_is_pad`) are excluded, so no
        transition is learned across an episode boundary.
        """
        states = self.policy_state(batch)  # (B, 2, state_dim)
        if states.dim() != 3 or states.shape[1] != 2:
            raise ValueError(
                f"forward expects '{OBS_STATE}' of shape (B, 2, state_dim) (observation_delta_indices [0, 1]), "
                f"got {tuple(states.shape)}"
            )
        state, next_state = states[:, 0], states[:, 1]  # (B, state_dim)
        action = batch[ACTION][:, 0] if batch[ACTION].dim() == 3 else batch[ACTION]  # (B, action_dim)
        is_pad = batch.get(OBS_STATE_IS_PAD)
        valid = ~is_pad[:, 1] if is_pad is not None else torch.ones_like(state[:, 0], dtype=torch.bool)
        losses = self.model.losses(state, action, next_state, valid)
        info = {k: v.item() for k, v in losses.items()}
        info["valid_pairs"] = valid.float().mean().item()
        return losses["loss"], info

    # The judge: scores, levels and the stop (lerobot_safari.judge).

    @torch.no_grad()
    def imagined_uncertainty(self, batch: dict[str, Tensor] | Tensor, horizon: int | None = None) -> Tensor:
        """u(s) for normalized states (a tensor (..., state_dim) of SAFARI states, or a batch dict), (...,)."""
        if isinstance(batch, dict):
            state = self.policy_state(batch)
        else:
            state = checked_input({"SAFARI state": batch}, "SAFARI state", (self.config.state_dim,))
        return self.judge.u(state, horizon)

    @torch.no_grad()
    def set_calibration(self, u_train: Tensor, u_heldout: Tensor) -> None:
        """Store err_train (mean u on training states) and the quantiles of u on held-out states."""
        self.err_train.copy_(err_train(u_train.to(self.err_train)))
        self.heldout_u_quantiles.copy_(heldout_quantiles(u_heldout.to(self.heldout_u_quantiles)))

    @torch.no_grad()
    def set_conformal_stop(self, threshold: float) -> None:
        """Store the conformal stop threshold (`calibration.conformal_threshold` of validation rollouts)."""
        if math.isnan(threshold) or threshold < 0:
            raise ValueError(
                f"a conformal stop threshold is a u level >= 0 (inf = never stop), got {threshold}"
            )
        self.conformal_stop_u.fill_(threshold)

    @property
    def is_calibrated(self) -> bool:
        return self.judge.is_calibrated

    def require_calibration(self, what: str) -> None:
        self.judge.require_calibration(what)

    @property
    def query_threshold(self) -> float:
        """u above which the robot asks for an expert demonstration (`SafariJudge.query_level`)."""
        return self.judge.query_level

    @property
    def failure_threshold(self) -> float:
        """u above which a failure is predicted and execution should stop (`SafariJudge.stop_level`)."""
        return self.judge.stop_level()

    def needs_expert(self, uncertainty: Tensor) -> Tensor:
        """Active-learning gate: u > u_thr x reference, elementwise (bool)."""
        return self.judge.needs_expert(uncertainty)

    @property
    def failure_predicted(self) -> Tensor:
        """(B,) bool: which episodes predicted a failure since the last reset (sticky)."""
        self.require_calibration("report predicted failures")
        if self.stop.flags is None:
            raise RuntimeError("failure_predicted is set by select_action; call it first")
        return self.stop.flags

    # Acting.

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The action eq. (1) would take now, (B, 1, action_dim). Pure: it reads the planner's warm start but
        changes no per-episode state (warm start, last_uncertainty, failure flags); `select_action` does."""
        action, _, _ = self._act(self.current_state(batch), self.config.beta)
        return action.unsqueeze(1)  # (B, 1, action_dim)

    @torch.no_grad()
    def select_action(
        self, batch: dict[str, Tensor], *, beta: float | None = None, stop: bool | None = None, **kwargs
    ) -> Tensor:
        """Eq. (1): a_t = f(s_t) + beta * a_p0, with a_p the uncertainty-minimizing plan (MPC, warm start).

        beta = 0 is plain BC (no planning); `beta` and `stop` (send the safe action once a failure is predicted)
        default to the config's `beta` and `stop_on_failure`, as LeRobot's commands run it. Owns the per-episode
        state: moves the warm start, records u(s_t) in `last_uncertainty` and, when calibrated, updates the
        sticky `failure_predicted` flags.
        """
        beta = self.config.beta if beta is None else beta
        stop = self.config.stop_on_failure if stop is None else stop
        if stop:
            self.require_calibration("stop on predicted failures")
        state = self.current_state(batch)  # once per step: the stop's hold action reads it too
        action, plan, uncertainty = self._act(state, beta)
        self._plan = shift_plan(plan) if plan is not None else None
        self.last_uncertainty = uncertainty  # (B,)
        if self.is_calibrated:
            newly = self.stop.update(self.judge.predicts_failure(uncertainty))
            if stop and newly:
                self.stop.warn(newly, uncertainty, self.failure_threshold, self.config.safe_action)
            if stop and self.stop.any:
                action = self.stop.apply(action, self.safe_action(state))  # (B, action_dim)
        return action

    def safe_action(self, state: Tensor) -> Tensor:
        """The normalized action of a stop, (B, action_dim): `judge.safe_action` of the raw current position."""
        if not (torch.isfinite(self.action_shift).all() and torch.isfinite(self.action_scale).all()):
            raise RuntimeError(
                "stop_on_failure needs the dataset statistics the policy was trained with; this policy was built "
                "without them (build it with dataset_stats=..., as lerobot-train and make_policy_for_dataset do)"
            )
        start = len(self.config.image_keys) * self.config.vision_latent_dim  # observation.state's block in s
        block = state[:, start : start + self.state_shift.shape[0]]
        raw_position = block * self.state_scale + self.state_shift  # (B, D)
        return self.normalized_action(
            safe_action(self.config.safe_action, raw_position, self.config.action_dim)
        )

    def current_state(self, batch: dict[str, Tensor]) -> Tensor:
        """s_t, (B, state_dim): the latest step of `policy_state` (camera frames encoded once)."""
        state = self.policy_state(batch)
        return state[:, -1] if state.dim() == 3 else state  # (B, n_obs_steps, state_dim) -> the last

    def _act(self, state: Tensor, beta: float) -> tuple[Tensor, Tensor | None, Tensor]:
        """(action (B, A), plan (B, H, A) or None when beta = 0, u(s_t) (B,)) without touching any state."""
        m = self.model
        action = m.policy(state)  # (B, action_dim)
        plan, uncertainty = None, None
        if beta > 0:
            warm = self._plan if self._plan is not None and self._plan.shape[0] == state.shape[0] else None
            # (B, H, A), and u(s_t) (B,) when the plan's own rollouts contain it (`plan_gives_uncertainty`)
            plan, uncertainty = plan_familiar_actions(
                m.policy,
                m.dynamics,
                m.dae,
                state,
                warm,
                self.config,
                policy_action=action,
                pair_dae=m.pair_dae,
            )
        if uncertainty is None:
            uncertainty = self.judge.u(state)  # (B,)
        if plan is not None:
            correction = beta * plan[:, 0]  # (B, action_dim)
            if self.config.hybrid_gate > 0:  # steer only where the state is unfamiliar
                self.require_calibration("gate the plan's correction (hybrid_gate > 0)")
                gate = level(self.config.hybrid_gate, self.judge.reference())
                correction = correction * (uncertainty > gate)[:, None]
            action = action + correction
        if not torch.isfinite(action).all():
            raise FloatingPointError(
                "SAFARI produced a non-finite action from a finite state (an observation far outside the training range, or corrupt weights); refusing to act"
            )
        return action, plan, uncertainty


class SafariModel(nn.Module):
    """The three heads: policy f_theta, dynamics d_gamma, denoising autoencoder g_phi."""

    def __init__(self, config: SafariConfig):
        super().__init__()
        self.config = config
        s, a = config.state_dim, config.action_dim
        self.policy = SafariPolicyNet(s, a, config.policy_hidden_dims)
        self.dynamics = SafariDynamicsNet(s, a, config.dynamics_hidden_dims, config.dynamics_ensemble_size)
        self.dae = SafariDenoisingAutoencoder(s, config.dae_hidden_dims, config.dae_latent_dim)
        self.pair_dae = (
            SafariDenoisingAutoencoder(s + a, config.dae_hidden_dims, config.dae_latent_dim)
            if config.state_action_dae
            else None
        )

    def losses(self, state: Tensor, action: Tensor, next_state: Tensor, valid: Tensor) -> dict[str, Tensor]:
        """Named losses of the three heads and their weighted total.

        Args:
            state, next_state: (B, state_dim) normalized s_t and s_{t+1}.
            action: (B, action_dim) normalized expert action a_t.
            valid: (B,) bool, False where s_{t+1} lies past the episode's end.
        """
        cfg = self.config
        policy_loss = F.mse_loss(self.policy(state), action)
        # Every ensemble member fits the same transitions; the loss is the members' mean.
        deltas = self.dynamics.member_deltas(state, action)  # (K, B, state_dim)
        delta_error = (deltas - (next_state - state)).pow(2).mean(dim=-1).mean(dim=0)  # (B,)
        dynamics_loss = (delta_error * valid).sum() / valid.sum().clamp_min(1)
        noisy = state + cfg.dae_noise_std * torch.randn_like(state)  # (B, state_dim)
        dae_loss = F.mse_loss(self.dae(noisy), state)
        loss = (
            cfg.policy_loss_weight * policy_loss
            + cfg.dynamics_loss_weight * dynamics_loss
            + cfg.dae_loss_weight * dae_loss
        )
        out = {"policy_loss": policy_loss, "dynamics_loss": dynamics_loss, "dae_loss": dae_loss}
        if self.pair_dae is not None:  # the expert's (s, a) pairs, denoised like the states
            pair = torch.cat([state, action], dim=-1)  # (B, state_dim + action_dim)
            noisy_pair = pair + cfg.dae_noise_std * torch.randn_like(pair)
            out["pair_dae_loss"] = F.mse_loss(self.pair_dae(noisy_pair), pair)
            loss = loss + cfg.dae_loss_weight * out["pair_dae_loss"]
        return {**out, "loss": loss}


def checked_input(batch: dict[str, Tensor], key: str, shape: tuple[int, ...]) -> Tensor:
    """batch[key] checked by the input check the preprocessor runs (`inputs.check_input`), as float32."""
    return check_input(batch, key, shape).float()


def make_frozen_vision_encoder(config: SafariConfig) -> SafariConvAutoencoder:
    """The cameras' shared autoencoder: loaded from `vision_encoder_path` when it exists (a fresh policy), else
    an empty shell whose weights come from the checkpoint being loaded (`from_pretrained`)."""
    size = config.vision_image_size
    path = Path(config.vision_encoder_path) if config.vision_encoder_path else None
    if path is not None and (path / ENCODER_WEIGHTS).is_file():
        encoder = SafariConvAutoencoder.load(path)
        expected = (size, config.vision_latent_dim, config.vision_channels)
        found = (encoder.image_size, encoder.latent_dim, encoder.channels)
        if found != expected:
            raise ValueError(
                f"vision encoder at {path} has (image_size, latent_dim, channels) = {found}; the policy expects "
                f"{expected} (set --policy.vision_image_size / vision_latent_dim / vision_channels to match)"
            )
        encoder.ready = True
    else:
        encoder = SafariConvAutoencoder(size, config.vision_latent_dim, config.vision_channels)
        encoder.ready = False
    return encoder.eval().requires_grad_(False)
