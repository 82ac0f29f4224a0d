"""The settings of a demonstrations experiment (Table I, Fig. 5A/5C, Table II): methods, seeds, and which
settings a stored result depends on (a result is reused only under the settings it was made with)."""

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.envs.configs import EnvConfig

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.configs import TEST_SEED_COUNT, TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.experiments.launch import SubmititConfig, check_launcher
from lerobot_safari.record.active import ActiveConfig
from lerobot_safari.seeds import DEMO_SEED_START, TUNING_SEED_OFFSET  # noqa: F401

# method -> how its extra demos are collected: ("passive" | "dart", {}) or ("active", ActiveConfig overrides);
# "train_seed_offset" in the dict shifts the final training's seed (default 0: every method of a seed alike).
METHODS = {
    "pl": ("passive", {}),
    "pl_retrain": ("passive", {"train_seed_offset": 1}),
    "dart": ("dart", {}),
    "zero": ("active", {"gate": "zero", "retrain_every": 0}),  # the policy never acts: no retraining
    "al": ("active", {"gate": "uncertainty"}),
    "al_grace5": ("active", {"gate": "uncertainty", "grace_steps": 5}),
    "al_start_x2": ("active", {"gate": "uncertainty", "start_relative": 2.0}),
    # The robot picks the instance (the gate), the expert demonstrates it whole from its start.
    "al_restart": ("active", {"gate": "uncertainty", "demo_from": "start"}),
    # The budgeted gate: the policy acts 4 instances, the expert demonstrates the least certain from its start.
    "al_pool": ("active", {"gate": "uncertainty", "demo_from": "start", "pool": 4}),
    # DAgger's relabelling: the policy's frames before the takeover join the demo, labelled by the expert.
    "al_relabel": ("active", {"gate": "uncertainty", "prefix": "relabel"}),
    # Each failed episode without a query lowers the query threshold by 20 percent (a stalled gate recovers).
    "al_miss": ("active", {"gate": "uncertainty", "miss_decay": 0.8}),
    # u against the u typical at that point of the held-out demos (+-5 steps): a phase where u is high in every
    # episode (nut-peg's grasp) no longer asks by itself.
    "al_step": ("active", {"gate": "uncertainty", "step_reference_window": 5}),
    "al_restart_step": ("active", {"gate": "uncertainty", "demo_from": "start", "step_reference_window": 5}),
    # The same, the reference from the policy's own solved episodes (20 sim rollouts after each training).
    "al_policy_step": (
        "active",
        {"gate": "uncertainty", "step_reference_window": 5, "step_reference_episodes": 20},
    ),
    "al_restart_policy_step": (
        "active",
        {
            "gate": "uncertainty",
            "demo_from": "start",
            "step_reference_window": 5,
            "step_reference_episodes": 20,
        },
    ),
    # Ask above u_thr x the q90 of u in the acting checkpoint's own solved episodes, once it solved 3.
    "al_solved": ("active", {"gate": "uncertainty", "solved_reference": 3}),
    # Ask above u_thr x the q90 of u over the held-out demos' frames pooled with those of the acting
    # checkpoint's solved episodes: each success the robot sees joins the reference sample.
    "al_solved_pool": (
        "active",
        {"gate": "uncertainty", "solved_reference": 1, "solved_reference_pool": True},
    ),
    "random": ("active", {"gate": "random"}),
    "ensemble": ("active", {"gate": "ensemble"}),
    "oracle": ("active", {"gate": "oracle"}),
}


# (method, baseline) on the same demos with different training seeds: the noise floor of a paired comparison.
NOISE_FLOOR = ("pl_retrain", "pl")


EXPERIMENTS = ("table1", "fig5a", "table2")


# experiment seed k records its demos from DEMO_SEED_START + 1000 k onwards; tuning runs at TUNING_SEED_OFFSET


REPO_ID = "local/safari_table1"


@dataclass
class ExperimentConfig:
    # table1: every method at one N; fig5a: `gamma_method` at each gamma in `gammas` (and pl, gamma = 0);
    # table2: every method of `methods` (active or dart) at each gamma > 0 of `gammas`, and pl (gamma = 0).
    experiment: str = "table1"
    # The task; its perturb_steps apply to test and active episodes (passive demos start nominally).
    env: EnvConfig = field(default_factory=lambda: SafariFetchPickPlaceEnv(perturb_steps=10))
    policy: SafariConfig = field(default_factory=lambda: SafariConfig(device="cpu"))
    methods: list[str] = field(default_factory=lambda: ["pl", "dart", "zero", "al", "random", "oracle"])
    # N demos per method, the first `initial_demos` of them passive and shared (the last `n_heldout` of
    # those calibrate the gates; the final policies train on all N).
    n_demos: int = 20
    initial_demos: int = 10
    n_heldout: int = 2
    gammas: list[float] = field(default_factory=lambda: [0.0, 0.25, 0.5, 0.75, 0.9])
    # fig5a: the active method that collects the gamma share (al: SAFARI's gate; any active method of METHODS).
    gamma_method: str = "al"
    retrain_every: int = 1
    # The gate's scale from few demos (active.scale_instances / scale_dims): task instances looked at before
    # the first active episode, and which state dims their spread floors. 0 = off.
    scale_instances: int = 0
    scale_dims: str = "barely_varied"
    # The expert's steps past the task's horizon after a takeover (active.recovery_steps; 0 = the paper).
    recovery_steps: int = 0
    # Gradient steps of the gate's policy (each retraining) and of each method's final policy.
    train_steps: int = 3000
    final_train_steps: int = 3000
    batch_size: int = 64
    n_seeds: int = 20
    first_seed: int = 0
    # Explicit experiment seeds (e.g. the tuning seeds on which a rule applies at all); empty: first_seed ..
    # first_seed + n_seeds - 1.
    seeds: list[int] = field(default_factory=list)
    n_test: int = 50
    # Folders of this experiment's earlier attempts abandoned on test seeds: every run stored there is
    # reported beside the table (docs/protocol.md), never mixed into it.
    abandoned: list[Path] = field(default_factory=list)
    # Tuning runs: demo and test seeds outside everything the reported tables use.
    tune: bool = False
    # Parallel worker processes (one experiment seed each, one torch thread each).
    workers: int = 1
    # Where the seeds run: "local" (this process, or `workers` processes here) or "submitit" (one job per
    # seed on Slurm, or submitit's local executor; its fields under `submitit.`). Resumes per seed either way.
    launcher: str = "local"
    submitit: SubmititConfig = field(default_factory=SubmititConfig)
    # A CI smoke run: 1 seed, few demos, tests and training steps.
    quick: bool = False
    output_dir: Path | None = None  # default: docs/results/<experiment>/<task>
    work_dir: Path = Path("outputs/experiments")

    def __post_init__(self):
        if self.quick:
            self.n_seeds, self.n_test, self.n_demos, self.initial_demos, self.n_heldout = 1, 4, 5, 3, 1
            self.train_steps = self.final_train_steps = 100
            self.gammas = [0.0, 0.4]
        if self.experiment not in EXPERIMENTS:
            raise ValueError(f"experiment must be one of {EXPERIMENTS}, got {self.experiment!r}")
        unknown = sorted(set(self.methods) - set(METHODS))
        if unknown:
            raise ValueError(f"methods {unknown} are unknown; choose from {sorted(METHODS)}")
        if not 0 < self.n_heldout < self.initial_demos <= self.n_demos:
            raise ValueError(
                "need 0 < n_heldout < initial_demos <= n_demos, got "
                f"n_heldout={self.n_heldout}, initial_demos={self.initial_demos}, n_demos={self.n_demos}"
            )
        if METHODS.get(self.gamma_method, ("",))[0] != "active":
            active = sorted(m for m, (kind, _) in METHODS.items() if kind == "active")
            raise ValueError(f"gamma_method must be one of {active}, got {self.gamma_method!r}")
        if self.experiment == "table2":
            passive = [m for m in self.methods if METHODS[m][0] == "passive"]
            if passive or not self.methods:
                raise ValueError(
                    f"table2's methods add the gamma share of the N demos (active methods or dart), got "
                    f"{self.methods}: PL (N passive demos) is its gamma_0 row, run by itself"
                )
        for g in self.gammas if self.experiment in ("fig5a", "table2") else []:
            if not 0 <= g < 1 or self.n_demos - round(g * self.n_demos) <= self.n_heldout:
                raise ValueError(
                    f"gamma {g} must be in [0, 1) and leave more than n_heldout={self.n_heldout} of the "
                    f"{self.n_demos} demos passive"
                )
        if any(k < 0 for k in self.seeds) or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and >= 0, got {self.seeds}")
        if not self.tune and (max(self.experiment_seeds(), default=-1) + 1) * self.n_test > TEST_SEED_COUNT:
            raise ValueError(
                f"seeds up to {max(self.experiment_seeds())} x n_test={self.n_test} exceed the "
                f"{TEST_SEED_COUNT} reserved test seeds (each experiment seed has its own test set)"
            )
        for name in ("n_seeds", "n_test", "train_steps", "final_train_steps", "workers"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        missing = [str(p) for p in self.abandoned if not any(Path(p).glob("seed_*.json"))]
        if missing:
            raise ValueError(
                f"abandoned: {missing} hold no seed_*.json result files (expected earlier runs' folders)"
            )
        check_launcher(self.launcher)

    def experiment_seeds(self) -> list[int]:
        return list(self.seeds) or list(range(self.first_seed, self.first_seed + self.n_seeds))

    @property
    def results_dir(self) -> Path:
        if self.output_dir is not None:
            return self.output_dir
        sub = f"{self.experiment}_tune" if self.tune else self.experiment
        return Path("docs/results") / sub / self.env.type


def own_test_seeds(cfg: ExperimentConfig, k: int) -> list[int]:
    """Experiment seed k's own test starts: a disjoint block of the reserved range (tuning: far outside it)."""
    start = TEST_SEED_START + k * cfg.n_test
    if cfg.tune:
        start += TUNING_SEED_OFFSET
    return list(range(start, start + cfg.n_test))


def demo_seed_start(cfg: ExperimentConfig, k: int) -> int:
    return DEMO_SEED_START + 1000 * k + (2 * TUNING_SEED_OFFSET if cfg.tune else 0)


def active_config(cfg: ExperimentConfig, overrides: dict) -> ActiveConfig:
    settings = {
        # the paper's gate (the held-out demos alone, not safari-record's default): a method says otherwise
        "solved_reference": 0, "solved_reference_pool": False,
        "retrain_every": cfg.retrain_every, "scale_instances": cfg.scale_instances, "scale_dims": cfg.scale_dims,
        "recovery_steps": cfg.recovery_steps, **overrides,
    }  # fmt: skip
    return ActiveConfig(
        **settings, train_steps=cfg.train_steps, batch_size=cfg.batch_size, n_heldout=cfg.n_heldout
    )


# SafariConfig fields that no run of these experiments reads: gates and tests act with the BC head (beta = 0),
# so the planner's settings do not enter a result (a change of their defaults keeps stored results valid);
# `state_names` is read from each run's dataset, not set.
UNUSED_POLICY_FIELDS = ("beta", "paper_planner", "plan_horizon", "failure_rule", "state_names")


def unused_policy_field(name: str) -> bool:
    return name in UNUSED_POLICY_FIELDS or name.startswith("planner")


# SafariConfig fields that only the gate reads: a passive method's result does not depend on them, so that
# a new threshold for the active methods keeps the stored passive results (gamma = 0 of Fig. 5A, pl, dart).
GATE_POLICY_FIELDS = (
    "u_thr",
    "heldout_quantile",
    "threshold_reference",
    "failure_factor",
    "calibration_outlier_std",
)


def comparable(settings: dict | None) -> dict | None:
    """Settings without the policy fields that do not enter a result."""
    if not settings or not isinstance(settings.get("policy"), dict):
        return settings
    method = settings.get("method", [None, {}])
    passive = method[0] in ("passive", "dart")
    # The axis floor is part of the floor; a result stored without the floor's field was made without it.
    floor_off = settings["policy"].get("state_std_floor", PRE_FIELD_VALUES["state_std_floor"]) in (0, 0.0)
    policy = {
        k: v
        for k, v in settings["policy"].items()
        if not unused_policy_field(k)
        and not (passive and k in GATE_POLICY_FIELDS)
        and not (floor_off and k == "state_std_floor_axes")
    }
    out = {**settings, "policy": policy}
    if passive or (len(method) > 1 and method[1].get("gate") == "zero"):  # no gate policy is trained
        out = {k: v for k, v in out.items() if k not in SETTING_PRE_VALUES}
    return out


def run_settings(cfg: ExperimentConfig, method: str) -> dict:
    """What a run's result depends on besides its seed: stored with it, checked when it is reused."""
    return {
        "env": dataclasses.asdict(cfg.env), "method": METHODS[method], "n_demos": cfg.n_demos,
        "n_heldout": cfg.n_heldout, "retrain_every": cfg.retrain_every, "train_steps": cfg.train_steps,
        "final_train_steps": cfg.final_train_steps, "batch_size": cfg.batch_size, "n_test": cfg.n_test,
        "tune": cfg.tune, "policy": json.loads(json.dumps(dataclasses.asdict(cfg.policy), default=str)),
        "scale_instances": cfg.scale_instances, "scale_dims": cfg.scale_dims, "recovery_steps": cfg.recovery_steps,
    }  # fmt: skip


# Policy fields whose default changed what the code does when they were added: the value that reproduces the
# code before them. A result stored without the field was made with this value, not with today's default.
PRE_FIELD_VALUES = {"state_std_floor": 0.0, "calibration_outlier_std": 0.0, "state_std_floor_axes": False}
# The same for env fields: a result stored without the field was made with this value.
ENV_PRE_FIELD_VALUES = {"obs_layout": "flat"}
# The same for the experiment's own settings.
SETTING_PRE_VALUES = {"scale_instances": 0, "scale_dims": "barely_varied", "recovery_steps": 0}


def check_reusable(result: dict, cfg: ExperimentConfig, name: str, where: Path) -> dict:
    wanted = {run: method for run, method, _ in seed_runs(cfg)}.get(name, result["method"])
    if result["method"] != wanted:  # e.g. Fig. 5A's gamma_method changed under a stored gamma
        raise ValueError(
            f"{where} holds a result of {name!r} made with method {result['method']!r}, not {wanted!r}; rerun with "
            "the method it was made with, or choose another --output_dir / --work_dir"
        )
    expected = comparable(json.loads(json.dumps(run_settings(cfg, result["method"]), default=str)))
    stored = comparable(result.get("settings"))
    if stored and isinstance(stored.get("policy"), dict):
        # A policy field added after the result was made is what the result was made with at the value that
        # reproduces the code before it (its default, unless PRE_FIELD_VALUES says otherwise).
        # device given: LeRobot warns on every default config that it picks the device itself
        default = json.loads(json.dumps(dataclasses.asdict(SafariConfig(device="cpu")), default=str))
        before = {**default, **PRE_FIELD_VALUES}
        added = {k for k, v in expected["policy"].items() if k not in stored["policy"] and before.get(k) == v}
        expected = {**expected, "policy": {k: v for k, v in expected["policy"].items() if k not in added}}
    if stored and isinstance(stored.get("env"), dict) and isinstance(expected.get("env"), dict):
        added = {
            k
            for k, v in ENV_PRE_FIELD_VALUES.items()
            if k not in stored["env"] and expected["env"].get(k) == v
        }
        expected = {**expected, "env": {k: v for k, v in expected["env"].items() if k not in added}}
    if stored:
        added = {k for k, v in SETTING_PRE_VALUES.items() if k not in stored and expected.get(k) == v}
        expected = {k: v for k, v in expected.items() if k not in added}
    if stored != expected:
        differ = sorted(k for k in expected if (stored or {}).get(k) != expected[k])
        raise ValueError(
            f"{where} holds a result of {name!r} made with other settings ({', '.join(differ)}); rerun with the "
            "settings it was made with, or choose another --output_dir / --work_dir"
        )
    return result


def requested_gammas(cfg: ExperimentConfig) -> list[float]:
    """The shares of `gammas` that leave at least one of the N demos to the method (gamma = 0 is PL)."""
    return [g for g in cfg.gammas if round(g * cfg.n_demos) > 0]


def table2_run(method: str, g: float) -> str:
    """Table II's run of `method` at share `g`; PL and every method at gamma = 0 are the N passive demos."""
    return "gamma_0" if method == "pl" or g == 0 else f"{method}_gamma_{g:g}"


def seed_runs(cfg: ExperimentConfig) -> list[tuple[str, str, int]]:
    """(run name, method, initial passive demos) of one experiment seed."""
    if cfg.experiment == "table1":
        return [(m, m, cfg.initial_demos) for m in cfg.methods]
    runs = []
    if cfg.experiment == "table2":  # PL once (every method's gamma = 0), then each method at each share
        runs.append(("gamma_0", "pl", cfg.n_demos))
        for g in requested_gammas(cfg):
            n_initial = cfg.n_demos - round(g * cfg.n_demos)
            runs += [(table2_run(m, g), m, n_initial) for m in cfg.methods]
        return runs
    for g in cfg.gammas:
        n_initial = cfg.n_demos - round(g * cfg.n_demos)
        runs.append((f"gamma_{g:g}", "pl" if n_initial == cfg.n_demos else cfg.gamma_method, n_initial))
    return runs
