"""Hybrid acting vs BC: which planner variant, if any, makes the robot better? (issue: test-time SAFARI)

Per experiment seed: its own demos (nominal starts) and held-out demos, one SAFARI training, then BC
(beta = 0) and every planner variant acting with the *same networks* on the seed's own starts (perturbed),
paired. Per variant: success, paired difference to BC, and the realized uncertainty of the states the robot
actually visited (a planner that works must lower it). `--phase=tune` uses starts outside the reserved test
range (seeds 2000+) to choose; `--phase=test` reports on test seeds (1000-1999), each seed its own set.
Resumable per seed, and per variant: variants added later run alone and join the seed's file.
"""

import copy
import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lerobot.envs.configs import EnvConfig
from tqdm import tqdm

from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.configs import TEST_SEED_COUNT, TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.evaluation import rollout_policy
from lerobot_safari.experiments.made_by import made_by
from lerobot_safari.experiments.seeds import seed_policy
from lerobot_safari.experiments.stats import mean_and_se, paired_summary
from lerobot_safari.seeds import TUNING_SEED_START

TRUST = {"planner_init_std": 0.1, "planner_min_std": 0.02, "planner_action_clip": 0.3}
WIDE = {"planner_init_std": 1.0, "planner_min_std": 0.05, "planner_action_clip": 2.0}  # the paper's sampling
SHOOT = {"planner_iterations": 1}  # one sampled population around the warm start (random shooting)
RESIDUAL_TRAJ = {"planner_mode": "residual", "planner_objective": "trajectory"}
VARIANTS = {
    "paper_final_b0.2": {"planner_mode": "paper", "planner_objective": "final", "beta": 0.2, **WIDE},
    "paper_traj_b0.1": {"planner_mode": "paper", "planner_objective": "trajectory", "beta": 0.1, **WIDE},
    "residual_final_b0.2": {"planner_mode": "residual", "planner_objective": "final", "beta": 0.2, **WIDE},
    "residual_traj_b0.2": {**RESIDUAL_TRAJ, "beta": 0.2, **WIDE},
    "residual_traj_b0.05_trust": {**RESIDUAL_TRAJ, "beta": 0.05, **TRUST},
    "residual_traj_b0.1_trust": {**RESIDUAL_TRAJ, "beta": 0.1, **TRUST},
    "residual_traj_b0.2_trust": {**RESIDUAL_TRAJ, "beta": 0.2, **TRUST},
    "residual_traj_b0.5_trust": {**RESIDUAL_TRAJ, "beta": 0.5, **TRUST},
    "residual_final_b0.2_trust": {"planner_mode": "residual", "planner_objective": "final", "beta": 0.2, **TRUST},
    # With the zero residual (plain BC) among the first candidates and u(s_t) from the plan's own pass:
    "cem128x3_residual_traj_b0.2_trust": {**RESIDUAL_TRAJ, "beta": 0.2, **TRUST},
    "shoot64_residual_traj_b0.2_trust": {**RESIDUAL_TRAJ, "beta": 0.2, **TRUST, **SHOOT, "planner_samples": 64},
    "shoot32_residual_traj_b0.2_trust": {**RESIDUAL_TRAJ, "beta": 0.2, **TRUST, **SHOOT, "planner_samples": 32},
    # Pessimism (needs --policy.dynamics_ensemble_size >= 2): the default plan plus lambda x the ensemble's
    # disagreement on every planned transition.
    **{
        f"shoot32_pessimism{lam:g}": {
            **RESIDUAL_TRAJ, "beta": 0.2, **TRUST, **SHOOT, "planner_samples": 32, "planner_pessimism": lam,
        }
        for lam in (1.0, 10.0, 100.0)
    },
    # State-action familiarity (needs --policy.state_action_dae=true): the default plan plus w x the error of
    # the DAE on [s, a] for every planned pair.
    **{
        f"shoot32_actfam{w:g}": {
            **RESIDUAL_TRAJ, "beta": 0.2, **TRUST, **SHOOT, "planner_samples": 32, "planner_action_familiarity": w,
        }
        for w in (0.1, 0.3, 1.0)
    },
    # The default plan, its correction applied only where u(s_t) > g x the held-out q90 (BC elsewhere).
    **{
        f"shoot32_gate{g:g}": {
            **RESIDUAL_TRAJ, "beta": 0.2, **TRUST, **SHOOT, "planner_samples": 32, "hybrid_gate": g,
        }
        for g in (0.5, 1.0, 2.0)
    },
    "gradient_residual_traj_b0.2_trust": {
        "planner": "gradient", **RESIDUAL_TRAJ, "beta": 0.2, "planner_iterations": 5, "planner_lr": 0.05, **TRUST,
    },
}  # fmt: skip


@dataclass
class HybridStudyConfig:
    study: str = "hybrid"  # the study this config runs (`safari-experiment --config_path=...`)
    # Any SAFARI task (Table III: --env.type=safari_fetch_stack / safari_sawyer_nut_peg with its own n_demos).
    env: EnvConfig = field(default_factory=lambda: SafariFetchPickPlaceEnv(perturb_steps=10))
    policy: SafariConfig = field(default_factory=lambda: SafariConfig(device="cpu"))
    phase: str = "tune"  # tune: starts 2000+; test: the reserved test starts 1000-1999
    # Default: every variant that acts with the three heads alone (pessimism needs an ensemble, action
    # familiarity the state-action DAE).
    variants: list[str] = field(default_factory=lambda: [v for v in VARIANTS if not training_needs(v)])
    n_seeds: int = 5
    first_seed: int = 0
    n_demos: int = 20
    n_heldout: int = 4
    n_test: int = 50
    train_steps: int = 5000
    output_dir: Path = Path("docs/results/hybrid")
    work_dir: Path = Path("outputs/hybrid_study")

    def __post_init__(self):
        if self.phase not in ("tune", "test"):
            raise ValueError(f"phase must be 'tune' or 'test', got {self.phase!r}")
        unknown = sorted(set(self.variants) - set(VARIANTS))
        if unknown:
            raise ValueError(f"variants {unknown} are unknown; choose from {sorted(VARIANTS)}")
        for v in self.variants:
            for flag, ok in training_needs(v).items():
                if not ok(getattr(self.policy, flag)):
                    raise ValueError(
                        f"variant {v!r} needs networks trained with another --policy.{flag} "
                        f"(got {getattr(self.policy, flag)}): pessimism needs dynamics_ensemble_size >= 2, "
                        "action familiarity state_action_dae=true"
                    )


def training_needs(variant: str) -> dict:
    """{SafariConfig training field: test its value must pass} for the networks a variant acts with."""
    needs = {}
    if VARIANTS[variant].get("planner_pessimism", 0.0) > 0:
        needs["dynamics_ensemble_size"] = lambda k: k >= 2
    if VARIANTS[variant].get("planner_action_familiarity", 0.0) > 0:
        needs["state_action_dae"] = bool
    return needs


def starts(cfg: HybridStudyConfig, k: int) -> list[int]:
    base = TUNING_SEED_START if cfg.phase == "tune" else TEST_SEED_START
    first = base + k * cfg.n_test
    if cfg.phase == "test" and first + cfg.n_test > TEST_SEED_START + TEST_SEED_COUNT:
        raise ValueError(f"seed {k}: its test starts run past the reserved test range")
    return list(range(first, first + cfg.n_test))


def with_config(policy, **overrides):
    """A copy of the policy acting with another config (the method is an argument, the original untouched)."""
    clone = copy.deepcopy(policy)
    clone.config = dataclasses.replace(policy.config, **overrides)
    return clone


def run_seed(cfg: HybridStudyConfig, k: int, done: dict | None = None) -> dict:
    """BC and every variant of `cfg.variants` on seed k. With `done` (the seed's stored result), only the
    variants it lacks run: the seed's training is deterministic, and BC is run again to check that the new
    variants act with the same networks as the stored ones (their pairing depends on it)."""
    nominal = dataclasses.replace(cfg.env, perturb_steps=0)
    started = time.perf_counter()
    trained = seed_policy(
        nominal, cfg.policy, cfg.work_dir / cfg.env.type / cfg.phase / f"seed{k}", "local/hybrid", cfg.n_demos, cfg.n_heldout,
        range(k * 100 + 10_000, 2**31 - 1), cfg.train_steps, seed=k,
    )  # fmt: skip
    train_s = time.perf_counter() - started
    seeds = starts(cfg, k)
    todo = [v for v in cfg.variants if done is None or v not in done["methods"]]
    methods = {"bc": {"beta": 0.0}, **{v: VARIANTS[v] for v in todo}}
    out = {"seed": k, "starts": [seeds[0], seeds[-1]], "train_s": train_s, "methods": {}}
    for name, overrides in methods.items():
        policy = with_config(trained.policy, **overrides)
        started = time.perf_counter()
        results = rollout_policy(
            policy, trained.preprocessor, trained.postprocessor, cfg.env, seeds, progress=False
        )
        out["methods"][name] = {
            "success": float(np.mean([r.success for r in results])),
            "realized_u_median": float(np.median([np.mean(r.uncertainty) for r in results])),
            "mean_length_success": float(np.mean([r.length for r in results if r.success]))
            if any(r.success for r in results)
            else float("nan"),
            "eval_s": time.perf_counter() - started,
        }
    if done is not None:
        if (
            out["methods"]["bc"]["success"] != done["methods"]["bc"]["success"]
            or out["starts"] != done["starts"]
        ):
            raise RuntimeError(
                f"seed {k}: the retrained BC scores {out['methods']['bc']['success']} on starts {out['starts']}, "
                f"the stored result {done['methods']['bc']['success']} on {done['starts']}: the new variants "
                "would not be paired with the stored ones; move the seed's file away to rerun it whole"
            )
        out = {**done, "methods": {**done["methods"], **out["methods"]}}
    return out


def run_hybrid_study(cfg: HybridStudyConfig) -> dict:
    out_dir = cfg.output_dir / cfg.env.type / cfg.phase
    out_dir.mkdir(parents=True, exist_ok=True)
    seeds = []
    for k in tqdm(range(cfg.first_seed, cfg.first_seed + cfg.n_seeds), desc=f"hybrid study ({cfg.phase})"):
        path = out_dir / f"seed{k}.json"
        done = json.loads(path.read_text()) if path.exists() else None
        if done is not None and all(v in done["methods"] for v in cfg.variants):
            seeds.append(done)
            continue
        result = run_seed(cfg, k, done)
        path.write_text(json.dumps(result, indent=2))
        seeds.append(result)
    names = [n for n in seeds[0]["methods"] if all(n in s["methods"] for s in seeds)]
    lines = [
        "| method | success (mean ± SE) | − BC, points (95% t-CI) | wins / ties / losses | realized u (median of "
        "episode means) |",
        "|---|---|---|---|---|",
    ]
    summary = {}
    bc = [100 * s["methods"]["bc"]["success"] for s in seeds]
    for name in names:
        values = [100 * s["methods"][name]["success"] for s in seeds]
        mean, se = mean_and_se(values)
        u = float(np.median([s["methods"][name]["realized_u_median"] for s in seeds]))
        paired = paired_summary(values, bc)
        summary[name] = {"success_mean": mean, "success_se": se, "minus_bc": paired, "realized_u": u}
        diff = (
            "—"
            if name == "bc"
            else f"{paired['mean_diff']:+.1f} ({paired['ci95_low']:+.1f} .. {paired['ci95_high']:+.1f})"
        )
        record = "—" if name == "bc" else f"{paired['wins']} / {paired['ties']} / {paired['losses']}"
        lines.append(f"| {name} | {mean:.1f} ± {se:.1f} % | {diff} | {record} | {u:.3g} |")
    command = made_by()
    md = (
        "\n".join(lines)
        + f"\n\n{len(seeds)} seeds x {cfg.n_test} starts ({cfg.phase}). Made by: `{command}`\n"
    )
    (out_dir / "results.md").write_text(md)
    (out_dir / "summary.json").write_text(json.dumps({"command": command, "methods": summary}, indent=2))
    print(md)
    return summary
