"""SafariGuardPolicy: the actor (any LeRobot policy) acts as LeRobot runs it; SAFARI judges every step.

Per step, on the raw observation batch that LeRobot's commands hand a policy:
    actor: its preprocessor -> select_action (its chunks, n_action_steps, temporal ensembling) -> postprocessor
    judge: its preprocessor -> u(s_t) (imagined uncertainty), or another named score, or SAFARI's learned judge
           (every score -> the failure log-odds) -> failure predicted when the score > the stop level (one
           conformal level, or a band: one level per step since reset)
    stop:  once predicted (sticky until reset), the safe action (raw zero, or hold the current position)
"""

from collections import deque
from pathlib import Path

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from torch import Tensor

from lerobot_safari.configuration_safari_guard import GUARD_SCORES, U_LEVEL_SCORES, SafariGuardConfig
from lerobot_safari.judge import (
    LEARNED,
    FailurePredictor,
    RandomNetworkDistillation,
    StickyStop,
    check_hold,
    safe_action,
)
from lerobot_safari.modeling_safari import SafariPolicy
from lerobot_safari.viewer import log_verdict


def resolve_folder(name_or_path, **hub_kwargs) -> Path:
    """A local folder, or the snapshot of a Hub repo (every file: the actor and judge sub-folders too)."""
    path = Path(name_or_path)
    if path.is_dir():
        return path
    from huggingface_hub import snapshot_download

    return Path(snapshot_download(repo_id=str(name_or_path), **hub_kwargs))


def guard_parts(folder: Path, config) -> tuple[Path, Path]:
    """The actor's and the judge's folders of a guard folder (its config's paths, relative to it or absolute)."""
    return tuple(
        Path(p) if Path(p).is_absolute() else folder / p for p in (config.actor_path, config.judge_path)
    )


def load_part(folder: Path):
    """A pretrained LeRobot policy folder as (policy, preprocessor, postprocessor), as lerobot-eval loads it."""
    from lerobot.configs import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    from lerobot_safari import register

    register()  # a SAFARI part's saved processors name SAFARI's processor steps
    if not (folder / "config.json").is_file():
        raise FileNotFoundError(f"{folder} is not a LeRobot policy folder (no config.json in it)")
    config = PreTrainedConfig.from_pretrained(folder)
    policy = get_policy_class(config.type).from_pretrained(folder, config=config).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(folder))
    return policy, pre, post


FAILURE_PREDICTOR_FILE = (
    "failure_predictor.safetensors"  # score "learned": its knn reference and rnd networks
)


def failure_predictor_skeleton(model: dict) -> FailurePredictor:
    """A `FailurePredictor` of a guard config's `failure_model`, its tensors zero until loaded."""
    n, dim = model["reference_states"]
    rnd = RandomNetworkDistillation(dim, list(model["rnd"]["hidden_dims"]), model["rnd"]["out_dim"], seed=0)
    return FailurePredictor(model["scores"], torch.zeros(n, dim), rnd, model["models"])


def check_flat_layout(config: SafariGuardConfig, parts: list) -> None:
    """A flat-layout guard reads one `observation.state` of len(flat_robot_dims) dims, and each part (the actor, the
    judge) reads the split layout: the marked dims as its `observation.state`, the others as its environment."""
    dims = len(config.flat_robot_dims)
    robot, world = sum(config.flat_robot_dims), dims - sum(config.flat_robot_dims)
    if OBS_ENV_STATE in config.input_features or config.input_features[OBS_STATE].shape != (dims,):
        raise ValueError(
            f"a flat-layout guard reads one '{OBS_STATE}' of {dims} dims and no '{OBS_ENV_STATE}', got "
            f"{ {k: tuple(v.shape) for k, v in config.input_features.items()} }"
        )
    for part in parts:
        shapes = {
            k: tuple(v.shape) for k, v in part.input_features.items() if k in (OBS_STATE, OBS_ENV_STATE)
        }
        if shapes != {OBS_STATE: (robot,), OBS_ENV_STATE: (world,)}:
            raise ValueError(
                f"the flat layout splits '{OBS_STATE}' into {robot} robot dims and {world} environment dims, but the "
                f"{part.type} part reads {shapes}: train it on the split layout of the same task "
                "(--env.obs_layout=split)"
            )


@torch.no_grad()
def actor_intent(actor, normalized: dict) -> Tensor:
    """The actor's predicted action chunk for this step, (B, H, A) normalized, without touching its random
    stream: a stochastic actor (diffusion samples noise) then acts exactly as it would unjudged. Call it after
    the step's `select_action`, whose observation queues (n_obs_steps > 1) it reads. The processed frame's
    `action` entry (None in a rollout) is left out: diffusion would stack its own action queue under it."""
    normalized = {k: v for k, v in normalized.items() if k != ACTION}
    with torch.random.fork_rng():  # the CPU stream and every CUDA device's
        return actor.predict_action_chunk(normalized)


def sampled_chunks(actor, normalized: dict, samples: int, seed: int) -> Tensor:
    """`samples` chunks the actor samples for this step, (K, B, H, A) normalized, in one batched pass and without
    touching its random stream (seeded: the same step, the same samples). Call it after the step's
    `select_action`: the batch is repeated K times, and so are the observation queues of an actor that predicts
    from them (diffusion's `_queues`), restored after."""
    normalized = {k: v for k, v in normalized.items() if k != ACTION}
    repeated = {
        k: v.repeat_interleave(samples, 0) if isinstance(v, Tensor) else v for k, v in normalized.items()
    }
    queues = getattr(actor, "_queues", None)
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        try:
            if isinstance(queues, dict):
                actor._queues = {
                    k: deque((x.repeat_interleave(samples, 0) for x in q), maxlen=q.maxlen)
                    for k, q in queues.items()
                }
            chunks = actor.predict_action_chunk(repeated)  # (B K, H, A), each element's K samples in a row
        finally:
            if isinstance(queues, dict):
                actor._queues = queues
    return chunks.reshape(-1, samples, *chunks.shape[1:]).transpose(0, 1)


class SafariGuardPolicy(PreTrainedPolicy):
    """A LeRobot policy that runs an actor and stops it when a SAFARI judge predicts its failure.

    After `select_action`, `last_uncertainty` holds the judge's u(s_t) for each batch element,
    `failure_predicted` the sticky flags since `reset()` and `stop_steps` the step each element stopped at.
    """

    config_class = SafariGuardConfig
    name = "safari_guard"

    def __init__(
        self,
        config: SafariGuardConfig,
        actor=None,
        judge=None,
        failure_predictor: FailurePredictor | None = None,
        **kwargs,
    ):
        super().__init__(config)
        self.config = config
        if actor is None or judge is None:
            raise ValueError(
                "a guarded policy is built from its actor and judge: SafariGuardPolicy.from_pretrained(folder), "
                "or SafariGuardPolicy(config, actor=(policy, pre, post), judge=(safari_policy, pre, post))"
            )
        self.actor, self.actor_pre, self.actor_post = actor
        self.judge, self.judge_pre, self.judge_post = judge
        if not isinstance(self.judge, SafariPolicy):
            raise TypeError(f"the judge must be a SAFARI policy, got {type(self.judge).__name__}")
        self.judge.require_calibration("judge another policy")  # the guard stops; the judge only scores
        if config.score == "ensemble" and not self.judge.judge.has_ensemble:
            raise ValueError(
                "score 'ensemble' needs a judge trained with a dynamics ensemble (--policy.dynamics_ensemble_size "
                f"> 1); this judge has one dynamics network: pick another of {GUARD_SCORES}"
            )
        if config.score == LEARNED and failure_predictor is None:
            failure_predictor = failure_predictor_skeleton(
                config.failure_model
            )  # its tensors: from_pretrained
        if (
            failure_predictor is not None
            and "ensemble" in failure_predictor.scores
            and not self.judge.judge.has_ensemble
        ):
            raise ValueError(
                "the failure predictor reads 'ensemble', but this judge has one dynamics network"
            )
        self.failure_predictor = failure_predictor  # score "learned": SAFARI's learned judge, else None
        self._robot_dims = None if config.flat_robot_dims is None else torch.tensor(config.flat_robot_dims)
        if self._robot_dims is not None:
            check_flat_layout(config, [self.actor.config, self.judge.config])
        a = config.output_features[ACTION].shape[0]
        robot = (
            config.input_features[OBS_STATE].shape[0]
            if config.flat_robot_dims is None
            else sum(config.flat_robot_dims)
        )
        check_hold(config.safe_action, a, robot, OBS_STATE)
        self.stop = StickyStop(f"SAFARI guard ({config.actor_type or 'LeRobot'} actor)")
        self.reset()

    # Loading and saving: the guard's folder holds the actor's and the judge's folders.

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, *, config: SafariGuardConfig | None = None, **kwargs):
        hub = {k: kwargs[k] for k in ("revision", "cache_dir", "token") if kwargs.get(k) is not None}
        folder = resolve_folder(pretrained_name_or_path, **hub)
        if config is None:
            config = SafariGuardConfig.from_pretrained(folder)

        actor, judge = guard_parts(folder, config)
        policy = cls(config, actor=load_part(actor), judge=load_part(judge))
        if policy.failure_predictor is not None:
            from safetensors.torch import load_file

            path = folder / FAILURE_PREDICTOR_FILE
            if not path.is_file():
                raise FileNotFoundError(f"a guard of score 'learned' needs {path} (safari-guard writes it)")
            policy.failure_predictor.load_state_dict(load_file(path))
        return policy.to(config.device or "cpu").eval()

    def _save_pretrained(self, save_directory: Path, state_dict: dict | None = None) -> None:
        """config.json, the actor in `actor/` and the judge in `judge/` (each with its processors); the guard
        has no weights of its own."""
        save_directory = Path(save_directory)
        parts = {
            "actor": (self.actor, self.actor_pre, self.actor_post),
            "judge": (self.judge, self.judge_pre, self.judge_post),
        }
        for name, (policy, pre, post) in parts.items():
            policy.save_pretrained(save_directory / name)
            pre.save_pretrained(save_directory / name)
            post.save_pretrained(save_directory / name)
        if self.failure_predictor is not None:
            from safetensors.torch import save_file

            state = {k: v.detach().contiguous().cpu() for k, v in self.failure_predictor.state_dict().items()}
            save_file(state, save_directory / FAILURE_PREDICTOR_FILE)
        self.config.actor_path, self.config.judge_path = "actor", "judge"
        self.config._save_pretrained(save_directory)

    # The judge's verdict.

    @property
    def is_calibrated(self) -> bool:
        return self.judge.is_calibrated

    def require_calibration(self, what: str) -> None:
        self.judge.require_calibration(what)

    @property
    def failure_threshold(self) -> float:
        """The score's level above which the guard predicts the actor's failure: the calibrated one (safari-guard),
        else, for a score in u's units (`U_LEVEL_SCORES`), the judge's own; another score without a calibrated
        level never stops (its scale is not u's)."""
        if self.config.stop_threshold is not None:
            return float(self.config.stop_threshold)
        return self.judge.failure_threshold if self.config.score in U_LEVEL_SCORES else float("inf")

    def stop_level(self, step: int) -> float:
        """The stop's level at `step` since reset: the calibrated band's (its last value past its end), else the
        one `failure_threshold`."""
        band = self.config.stop_band
        return float(band[min(step, len(band) - 1)]) if band else self.failure_threshold

    def stop_levels(self, steps: int) -> list[float]:
        """The stop's level at each of the first `steps` steps since reset."""
        return [self.stop_level(t) for t in range(steps)]

    @property
    def query_threshold(self) -> float:
        """The level to ask for the expert at: the calibrated u level (safari-guard), else, for a score in u's
        units, the judge's own; another score asks at its stop level (the learned judge's log-odds are no u)."""
        if self.config.query_threshold is not None:
            return float(self.config.query_threshold)
        return self.judge.query_threshold if self.config.score in U_LEVEL_SCORES else self.failure_threshold

    @property
    def failure_predicted(self) -> Tensor:
        if self.stop.flags is None:
            raise RuntimeError("failure_predicted is set by select_action; call it first")
        return self.stop.flags

    @property
    def stop_steps(self) -> list[int | None]:
        """The step each episode of the batch first predicted a failure at since reset (None: never)."""
        return self.stop.stop_steps

    def reset(self):
        self.actor.reset()
        self.judge.reset()
        self.stop.reset()
        if self.failure_predictor is not None:
            self.failure_predictor.reset()
        self.last_uncertainty: Tensor | None = None
        self.last_scores: dict[str, Tensor] | None = None  # score "learned": its inputs at the last step
        self._previous_chunk: Tensor | None = None  # the actor's chunk of the step before (chunk_shift)

    def get_optim_params(self) -> list:
        return []

    def forward(self, batch: dict[str, Tensor]):
        raise NotImplementedError(
            "a guarded policy is not trained: train its actor and judge, then safari-guard"
        )

    def parts_batch(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """The observation batch as the actor and the judge read it: a flat state split into the robot's and the
        environment's dims (`config.flat_robot_dims`), else (no flat layout, or a batch already split) as it came."""
        if self._robot_dims is None or OBS_ENV_STATE in batch:
            return batch
        state, robot = batch[OBS_STATE], self._robot_dims.to(batch[OBS_STATE].device)
        if state.shape[-1] != len(robot):
            raise ValueError(
                f"a flat-layout guard reads the whole state as '{OBS_STATE}' ({len(robot)} dims, or the split "
                f"layout with '{OBS_ENV_STATE}'), got '{OBS_STATE}' of shape {tuple(state.shape)}"
            )
        return {**batch, OBS_STATE: state[..., robot], OBS_ENV_STATE: state[..., ~robot]}

    @torch.no_grad()
    def judge_uncertainty(self, batch: dict[str, Tensor], action: Tensor | None = None) -> Tensor:
        """The judge's score (`config.score`, one of `judge.STEP_SCORES`) of the raw observation batch, (B,):
        u(s_t) (on a CPU, the numpy pass: the per-step cost on a robot's computer), u_now, u along the actor's own
        predicted chunk imagined through the judge's dynamics ("intent"), the dynamics ensemble's
        disagreement on the actor's raw action (B, A) ("ensemble"), or the actor's chunk against its chunk of
        the step before ("chunk_shift": 0 at the first step after `reset()`), the spread of the chunks a
        stochastic actor samples at s_t ("chunk_spread", `sampled_chunks`), or SAFARI's learned judge ("learned":
        the failure log-odds from every score so far, `judge.FailurePredictor`; `last_scores` holds its inputs; not
        fit yet, as while safari-guard calibrates it, u)."""
        batch = self.parts_batch(batch)
        judged = self.judge_pre({k: batch[k] for k in self.judge.config.input_features})
        state = self.judge.current_state(judged)
        if self.config.score == "u":
            return self.judge.judge.u(state, cpu=True)
        chunk, previous = None, None
        if self.config.score in ("intent", "chunk_shift", LEARNED):
            chunk = self.actor_post(actor_intent(self.actor, self.actor_pre(dict(batch))))  # (B, H, A) raw
        if self.config.score in ("chunk_shift", LEARNED):
            previous, self._previous_chunk = self._previous_chunk, chunk
        if self.config.score == LEARNED:
            predictor = self.failure_predictor
            scores = predictor.inputs(
                self.judge.judge, state, chunk[:, 0] if action is None else action, chunk, previous
            )
            self.last_scores = scores
            features = predictor.step_features(scores)
            if predictor.is_fit:
                return predictor.logits(features)
            return scores.get("u", next(iter(scores.values())))  # collecting its calibration episodes
        if self.config.score == "chunk_spread":
            k = self.config.spread_samples
            drawn = sampled_chunks(self.actor, self.actor_pre(dict(batch)), k, self.config.spread_seed)
            samples = self.actor_post(drawn.flatten(0, 1)).reshape(drawn.shape)  # (K, B, H, A) raw
            return self.judge.judge.score("chunk_spread", state, samples=samples)
        if self.config.score == "ensemble" and action is None:
            action = self.actor_post(self.actor.predict_action_chunk(self.actor_pre(dict(batch))))[:, 0]
        return self.judge.judge.score(
            self.config.score, state, action=action, chunk=chunk, previous_chunk=previous
        )

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.actor_post(self.actor.predict_action_chunk(self.actor_pre(dict(self.parts_batch(batch)))))

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], *, stop: bool | None = None, **kwargs) -> Tensor:
        """The actor's action in raw units, (B, A), or the safe action where a failure was predicted. `stop`
        (send the safe action) defaults to `config.stop_on_failure`; false, the guard only scores and flags."""
        stop = self.config.stop_on_failure if stop is None else stop
        batch = self.parts_batch(batch)  # split once: judge_uncertainty and safe_action take it as it is
        action = self.actor_post(self.actor.select_action(self.actor_pre(dict(batch))))  # (B, A), raw
        uncertainty = self.judge_uncertainty(batch, action)  # (B,)
        self.last_uncertainty = uncertainty
        level = self.stop_level(self.stop.steps_taken)  # this step's (a band's) or the one level
        newly = self.stop.update(uncertainty > level)
        log_verdict(
            uncertainty, self.query_threshold, level, self.stop.flags, self.config.score
        )  # LeRobot's viewer
        if newly and stop:
            self.stop.warn(newly, uncertainty, level, self.config.safe_action)
        if stop and self.stop.any:
            action = self.stop.apply(action, self.safe_action(batch, action))
        if not torch.isfinite(action).all():
            raise FloatingPointError("the guarded actor produced a non-finite action; refusing to act")
        return action

    def safe_action(self, batch: dict[str, Tensor], action: Tensor) -> Tensor:
        """The raw action of a stop, (B, A): `judge.safe_action` of the robot's current position."""
        position = (
            self.parts_batch(batch)[OBS_STATE].reshape(action.shape[0], -1).to(action)
        )  # the robot's dims
        return safe_action(self.config.safe_action, position, action.shape[1])
