"""Who acts and who judges: the actor (a LeRobot policy that acts) and the judge (the SAFARI model that scores u).

Both read a robot frame through a policy's preprocessor. When they are the same SAFARI policy (the active
loop's default), they share one `PolicyInputs`: each frame is batched, preprocessed and turned into SAFARI's
state once, and with the hybrid actor the judge reads the u that the action's plan already computed.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from lerobot_safari.judge import ensemble_disagreement
from lerobot_safari.modeling_safari import SAFARI_STATE
from lerobot_safari.modeling_safari_guard import actor_intent, sampled_chunks
from lerobot_safari.record.features import policy_batch


class PolicyInputs:
    """The current frame as one policy sees it: its preprocessed batch and (SAFARI) state, computed once."""

    def __init__(self, policy: torch.nn.Module, preprocessor: Callable):
        self.policy, self.preprocessor = policy, preprocessor
        self._frame = None  # held, so that `is` identifies the current frame
        self._batch: dict | None = None
        self._state: torch.Tensor | None = None
        self.uncertainty: torch.Tensor | None = (
            None  # u(s_t) of the current frame, once some role computed it
        )

    def _select(self, frame: dict) -> None:
        if frame is not self._frame:
            self._frame = frame
            self._batch = self.preprocessor(policy_batch(frame, self.policy.config.input_features))
            self._state = self.uncertainty = None

    def batch(self, frame: dict) -> dict:
        self._select(frame)
        return self._batch

    def state(self, frame: dict) -> torch.Tensor:
        """SAFARI's s_t, (1, state_dim)."""
        self._select(frame)
        if self._state is None:
            self._state = self.policy.current_state(self._batch)
        return self._state


@dataclass
class Role:
    """A policy in a role of the record loop, reading frames through its preprocessor."""

    policy: torch.nn.Module
    preprocessor: Callable
    # Shared by the actor and the judge of the same policy (`make_roles`); else the role's own.
    inputs: PolicyInputs | None = field(default=None, kw_only=True)

    def __post_init__(self):
        if self.inputs is None:
            self.inputs = PolicyInputs(self.policy, self.preprocessor)

    def reset(self) -> None:
        self.policy.reset()


@dataclass
class Actor(Role):
    """A LeRobot policy that acts, with its pre- and post-processor; actions come out in robot units. A SAFARI
    actor shares each frame's state with its judge; any other policy runs through LeRobot's `predict_action`
    (its own processors, action chunks and `n_action_steps`; `reset()` each episode)."""

    postprocessor: Callable

    @torch.no_grad()
    def action(self, frame: dict) -> np.ndarray:
        if not hasattr(self.policy, "current_state"):  # any other LeRobot policy: as lerobot-record runs it
            from lerobot.common.control_utils import predict_action

            keys = self.policy.config.input_features
            missing = sorted(set(keys) - set(frame))
            if missing:
                raise KeyError(f"the actor needs the inputs {missing}, the robot's frame has {sorted(frame)}")
            device = torch.device(self.policy.config.device or "cpu")
            observation = {k: frame[k] for k in keys}
            action = predict_action(
                observation, self.policy, device, self.preprocessor, self.postprocessor, False
            )
            return np.asarray(action, dtype=np.float32).reshape(-1)  # (A,)
        # SAFARI: act on the state the judge may already have computed for this frame
        batch = {**self.inputs.batch(frame), SAFARI_STATE: self.inputs.state(frame)}
        action = self.policy.select_action(batch)
        self.inputs.uncertainty = self.policy.last_uncertainty
        return self.postprocessor(action).numpy()[0]  # (A,)

    @torch.no_grad()
    def act_batch(self, batch: dict, state: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Batched, as lerobot-eval runs a policy over envs in lock-step (`evaluation.lockstep_rollouts`): the raw
        action (B, A) of the LeRobot-mapped observation batch, and its predicted chunk (B, H, A) raw, its intent,
        taken without touching its random stream. `state`: the judge's s_t (unused by this actor)."""
        normalized = self.preprocessor(dict(batch))
        action = self.postprocessor(self.policy.select_action(normalized))  # (B, A)
        return action, self.postprocessor(actor_intent(self.policy, normalized))  # (B, H, A)

    @torch.no_grad()
    def sample_chunks(self, batch: dict, samples: int, seed: int) -> torch.Tensor | None:
        """`samples` chunks it samples at this step, raw (K, B, H, A) (`modeling_safari_guard.sampled_chunks`: off
        its random stream); after the step's `act_batch`."""
        drawn = sampled_chunks(self.policy, self.preprocessor(dict(batch)), samples, seed)
        return self.postprocessor(drawn.flatten(0, 1)).reshape(drawn.shape)


class BCHeadActor(Actor):
    """SAFARI's behaviour-cloning head f(s) alone (no planning)."""

    @torch.no_grad()
    def action(self, frame: dict) -> np.ndarray:
        normalized = self.policy.model.policy(self.inputs.state(frame))  # (1, A)
        return self.postprocessor(normalized).numpy()[0]

    @torch.no_grad()
    def act_batch(self, batch: dict, state: torch.Tensor) -> tuple[torch.Tensor, None]:
        """f(s_t) of the judge's states (B, state_dim), raw; no intent: it is what u imagines already."""
        return self.postprocessor(self.policy.model.policy(state)), None

    def sample_chunks(self, batch: dict, samples: int, seed: int) -> None:
        """None: the BC head is deterministic and predicts no chunk."""
        return None


@dataclass
class Judge(Role):
    """The SAFARI model (a calibrated SafariPolicy) that scores u(s_t) (and, with an ensemble, the members'
    disagreement)."""

    ensemble: list = field(default_factory=list)  # SafariPolicy members sharing the preprocessor

    @torch.no_grad()
    def uncertainty(self, frame: dict) -> float:
        state = self.inputs.state(frame)
        if self.inputs.uncertainty is None:
            self.inputs.uncertainty = self.policy.judge.u(state)
        return float(self.inputs.uncertainty[0])

    @torch.no_grad()
    def disagreement(self, frame: dict) -> float:
        if not self.ensemble:
            raise ValueError("the ensemble gate needs a judge with a policy ensemble")
        return float(ensemble_disagreement(self.ensemble, self.inputs.batch(frame))[0])


def make_roles(bundle, actor: str = "bc", foreign: tuple | None = None) -> tuple[Actor, Judge]:
    """The actor ("bc": SAFARI's BC head; "hybrid": eq. (1)) and the judge of one SAFARI bundle, sharing
    each frame's preprocessing and state; with `foreign` = (policy, preprocessor, postprocessor) that policy
    acts instead, the bundle judges."""
    inputs = PolicyInputs(bundle.policy, bundle.preprocessor)
    judge = Judge(bundle.policy, bundle.preprocessor, bundle.ensemble, inputs=inputs)
    if foreign is not None:
        return Actor(*foreign), judge
    cls = BCHeadActor if actor == "bc" else Actor
    return cls(bundle.policy, bundle.preprocessor, bundle.postprocessor, inputs=inputs), judge
