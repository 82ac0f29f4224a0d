"""The judge study's settings: the task, the actor (a LeRobot policy type and its fields), the judge and the
seeds. Every seed has its own demos, test starts and validation starts; `tune=true` moves all of them to
seeds far from the reported ones."""

from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import FeatureType
from lerobot.envs.configs import EnvConfig

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.experiments.launch import SubmititConfig, check_launcher
from lerobot_safari.judge import RND_BATCH_SIZE, RND_HIDDEN_DIMS, RND_LR, RND_OUT_DIM, RND_STEPS
from lerobot_safari.seeds import TUNING_SEED_OFFSET as TUNING_OFFSET  # noqa: F401  (--tune=true)
from lerobot_safari.seeds import (
    VALIDATION_SEED_START,  # noqa: F401
    experiment_test_starts,
)

# The actor: LeRobot's ACT sized for 2 CPU cores (the default ACT costs ~6.5 s per update here), trained as
# chosen on tuning seeds (the highest mean success, ties to fewer steps:
# docs/results/judge_tune/safari_fetch_pick_place/results.md): the environment state normalized (ACT's default
# normalization_mapping has no ENV entry, so observation.environment_state reaches the transformer raw: 32 percent
# vs 78 percent solved there), no VAE (scripted demos are unimodal), chunks of 10 with n_action_steps 1 (it
# re-plans every step), lr 3e-4, 4000 steps.
ACT_FIELDS = {
    "dim_model": 64,
    "dim_feedforward": 256,
    "n_heads": 4,
    "n_encoder_layers": 1,
    "n_decoder_layers": 1,
    "n_vae_encoder_layers": 1,
    "use_vae": False,
    "chunk_size": 10,
    "n_action_steps": 1,
    "optimizer_lr": 3e-4,
    "normalization_mapping": {
        "VISUAL": "MEAN_STD",
        "STATE": "MEAN_STD",
        "ENV": "MEAN_STD",
        "ACTION": "MEAN_STD",
    },
}


@dataclass
class ActorStudyConfig:
    """What the studies of a foreign actor share: the task, the actor, the judge, the seeds and where they run."""

    study: str = ""  # the study this config runs (`safari-experiment --config_path=...`)
    # The split layout: robot proprioception in observation.state, objects and goal in
    # observation.environment_state (what ACT needs).
    env: EnvConfig = field(
        default_factory=lambda: SafariFetchPickPlaceEnv(perturb_steps=10, obs_layout="split")
    )
    # The actor: a LeRobot policy type and its config fields, trained in-process as lerobot-train trains it.
    actor_type: str = "act"
    actor_fields: dict = field(default_factory=lambda: dict(ACT_FIELDS))
    actor_steps: int = 4000
    actor_batch_size: int = 32
    # The judge: SAFARI trained on the same demos.
    judge: SafariConfig = field(default_factory=lambda: SafariConfig(device="cpu", beta=0.0))
    judge_steps: int = 5000
    n_seeds: int = 10
    first_seed: int = 0
    n_demos: int = 40
    n_heldout: int = 4  # more demos, never trained on: the judge's calibration
    n_test: int = 50
    tune: bool = False  # every seed far from the reported ones
    workers: int = 2
    # Where the seeds run: "local" (this process, or `workers` processes here) or "submitit" (one job per
    # seed on Slurm, or submitit's local executor; its fields under `submitit.`). Resumes per seed either way.
    launcher: str = "local"
    submitit: SubmititConfig = field(default_factory=SubmititConfig)

    def __post_init__(self):
        check_launcher(self.launcher)
        has_env_state = any(f.type is FeatureType.ENV for f in self.env.features.values())
        if not has_env_state and self.actor_type in ("act", "diffusion"):
            raise ValueError(
                f"actor_type={self.actor_type!r} needs observation.environment_state, which env type "
                f"{self.env.type!r} does not observe (SAFARI's sims: set env.obs_layout=split)"
            )
        for (
            k
        ) in self.seeds():  # each seed's own starts in a reserved block (a clear error where they run out)
            experiment_test_starts(k, self.n_test)
        for name in ("n_seeds", "n_demos", "n_heldout", "n_test", "actor_steps", "judge_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    @property
    def offset(self) -> int:
        return TUNING_OFFSET if self.tune else 0

    def seeds(self) -> list[int]:
        return list(range(self.first_seed, self.first_seed + self.n_seeds))

    def seed_work(self, k: int) -> Path:
        """Seed k's work folder (demos, actor, judge), one per task: two tasks' seeds never share one."""
        return self.work_dir / self.env.type / (f"tune_seed{k}" if self.tune else f"seed{k}")


@dataclass
class JudgeStudyConfig(ActorStudyConfig):
    study: str = "judge"
    # The judge's BC head is the reference actor; its small dynamics ensemble's disagreement is one of the
    # control scores.
    judge: SafariConfig = field(
        default_factory=lambda: SafariConfig(device="cpu", beta=0.0, dynamics_ensemble_size=3)
    )
    n_validation: int = 50
    # The rnd score's networks (a peer's observation-side novelty), fit on the judge-normalized training states
    # after the judge trains: a frozen random target and a predictor of the same shape.
    rnd_hidden_dims: list[int] = field(default_factory=lambda: list(RND_HIDDEN_DIMS))
    rnd_out_dim: int = RND_OUT_DIM
    rnd_steps: int = RND_STEPS
    rnd_batch_size: int = RND_BATCH_SIZE
    rnd_lr: float = RND_LR
    # The chunks the actor samples per step for the chunk_spread score (a stochastic actor's: diffusion, FIPER's
    # action key); 0: none (chunk_spread NaN; ACT at inference is deterministic, its spread 0).
    spread_samples: int = 0
    # At most this share of the successful validation episodes crosses the conformal stop threshold.
    false_stop_rate: float = 0.1
    # The u_band rule's shape (per-step mean and std of log u) and its conformal c from the two halves of the
    # successful validation episodes (`calibration.split_successes`, FAIL-Detect's split); false: both from all
    # of them, the rule the first fresh test (docs/results/judge_fresh/) and every earlier study ran, whose c sat
    # inside the episodes it was fit on (0.17 of the test successes stopped at a nominal 0.1).
    band_split: bool = True
    # Matched horizons: scores over the first k steps, among the episodes still running at step k.
    matched_horizons: list[int] = field(default_factory=lambda: [10, 20, 30])
    # The expert's budget when it takes over (the point of no return: the first handover from which it
    # recovers from no later handover either): None = the episode's own steps left (a robot stopped at t has
    # only those); a number = that many steps, past the horizon if need be (the stored studies' rule, 50).
    recovery_steps: int | None = None
    # Failed episodes per actor and seed whose recoverability is checked at every handover (is it monotone?).
    monotone_checks: int = 1
    # Which actors roll out: "actor" (the LeRobot policy) and "bc" (the judge's own BC head, the reference).
    actors: list[str] = field(default_factory=lambda: ["actor", "bc"])
    # Seeds whose ACT also runs through LeRobot's own commands: safari-guard (its conformal stop from the
    # validation starts 3000+, which are seed 0's) and unpatched lerobot-eval, alone and guarded.
    lerobot_eval_seeds: list[int] = field(default_factory=lambda: [0])
    # The results' folder: docs/results/<results_name>/<env type> (tune: docs/results/<results_name>_tune/...).
    results_name: str = "judge"
    output_dir: Path | None = None  # set: that folder instead
    # The judge chosen on tuning seeds that a test run reports against (`report.choose_judge`, pooled over tasks):
    # default docs/results/<results_name>_tune/choice.json.
    choice_path: Path | None = None
    work_dir: Path = Path("outputs/judge")

    def __post_init__(self):
        if self.output_dir is None:
            folder = f"{self.results_name}_tune" if self.tune else self.results_name
            self.output_dir = Path("docs/results") / folder / self.env.type
        if self.choice_path is None:
            self.choice_path = Path("docs/results") / f"{self.results_name}_tune" / "choice.json"
        self.output_dir, self.work_dir, self.choice_path = (
            Path(self.output_dir),
            Path(self.work_dir),
            Path(self.choice_path),
        )
        super().__post_init__()
        if not 0 < self.false_stop_rate < 1:
            raise ValueError(f"false_stop_rate must be in (0, 1), got {self.false_stop_rate}")
        unknown = sorted(set(self.actors) - {"actor", "bc"})
        if unknown or not self.actors:
            raise ValueError(f"actors must be a non-empty subset of ['actor', 'bc'], got {self.actors}")
        outside = sorted(set(self.lerobot_eval_seeds) - set(self.seeds()))
        if outside:
            raise ValueError(
                f"lerobot_eval_seeds {outside} are not among this run's seeds {self.seeds()} (set "
                "lerobot_eval_seeds to some of them, or [] for none)"
            )
        if self.n_validation < 1:
            raise ValueError(f"n_validation must be >= 1, got {self.n_validation}")
