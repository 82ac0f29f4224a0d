"""Faults at test time: does the failure stop fire before a faulted episode fails, and how often on nominal ones?

Per experiment seed: record demos, train and calibrate SAFARI (BC acting), then roll out on the seed's own
test starts, nominal and with each fault of `envs.faults` injected at a random step. A *stop* is the first
step at which u crosses the failure threshold. Reported per threshold:
- caught: share of faulted episodes that failed in which the stop fired at or after the fault started
  (before the episode ended: these tasks fail only at the time limit), with the lead time in steps;
- false stops: share of nominal episodes that succeeded in which the stop fired.
Thresholds: the calibrated failure threshold (failure_factor x held-out q90) and conformal ones (the
(1 - alpha) quantile of episode-max u over *successful validation* episodes: seeds outside the test range).
"""

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_safari.calibration import conformal_threshold
from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.envs.configs import TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.envs.faults import FAULTS, FaultInjection
from lerobot_safari.evaluation import rollout_policy
from lerobot_safari.experiments.made_by import made_by
from lerobot_safari.experiments.seeds import seed_policy
from lerobot_safari.experiments.stats import defined_median, mean_and_se, t_interval
from lerobot_safari.seeds import FAULT_VALIDATION_SEED_START as VALIDATION_SEED_START


@dataclass
class FaultStudyConfig:
    study: str = "faults"  # the study this config runs (`safari-experiment --config_path=...`)
    env: SafariFetchPickPlaceEnv = field(default_factory=lambda: SafariFetchPickPlaceEnv(perturb_steps=0))
    policy: SafariConfig = field(default_factory=lambda: SafariConfig(device="cpu", beta=0.0))
    n_seeds: int = 3
    n_demos: int = 30
    n_heldout: int = 4
    n_test: int = 50
    n_validation: int = 50
    train_steps: int = 5000
    # The fault starts at a step drawn uniformly from [fault_step_min, fault_step_max] per episode.
    fault_step_min: int = 5
    fault_step_max: int = 15
    displace_m: float = 0.12
    action_noise: float = 0.5
    conformal_alphas: list[float] = field(default_factory=lambda: [0.05, 0.10])
    output_dir: Path = Path("docs/results/faults")
    work_dir: Path = Path("outputs/fault_study")


def magnitude(cfg: FaultStudyConfig, fault: str) -> float:
    return {"displace": cfg.displace_m, "action_noise": cfg.action_noise, "gripper_stuck": 0.0}[fault]


def stop_stats(episodes: list[dict], threshold: float) -> dict:
    """First step with u > threshold per episode, and the caught / false-stop shares."""
    caught, lead, false_stop, faulted_fail, nominal_ok = 0, [], 0, 0, 0
    early = 0
    for e in episodes:
        u = np.asarray(e["uncertainty"])
        over = np.flatnonzero(u > threshold)
        stop = int(over[0]) if len(over) else None
        if e["fault"] == "none":
            if e["success"]:
                nominal_ok += 1
                false_stop += stop is not None
            continue
        if e["success"]:
            continue
        faulted_fail += 1
        if stop is not None and stop < e["fault_step"]:
            early += 1  # warned before the fault: not caused by it
        elif stop is not None:
            caught += 1
            lead.append(e["length"] - stop)
    return {
        "caught": caught / faulted_fail if faulted_fail else float("nan"),
        "warned_before_fault": early / faulted_fail if faulted_fail else float("nan"),
        "faulted_failures": faulted_fail,
        "median_steps_from_stop_to_end": float(np.median(lead)) if lead else float("nan"),
        "false_stops": false_stop / nominal_ok if nominal_ok else float("nan"),
        "nominal_successes": nominal_ok,
    }


def run_seed(cfg: FaultStudyConfig, k: int) -> dict:
    trained = seed_policy(
        cfg.env, cfg.policy, cfg.work_dir / f"seed{k}" / "demos", "local/faults", cfg.n_demos, cfg.n_heldout,
        range(k * 100, TEST_SEED_START), cfg.train_steps, seed=k,
    )  # fmt: skip
    policy, pre, post = trained.policy, trained.preprocessor, trained.postprocessor
    validation = rollout_policy(
        policy, pre, post, cfg.env, list(range(VALIDATION_SEED_START, VALIDATION_SEED_START + cfg.n_validation)),
        progress=False,
    )  # fmt: skip
    ok_max = [max(r.uncertainty) for r in validation if r.success]
    thresholds = {"failure_threshold": policy.failure_threshold}
    for alpha in cfg.conformal_alphas:
        if ok_max:
            thresholds[f"conformal_{alpha:g}"] = conformal_threshold(ok_max, alpha)
    test_seeds = list(range(TEST_SEED_START + k * cfg.n_test, TEST_SEED_START + (k + 1) * cfg.n_test))
    rng = np.random.default_rng(k)
    episodes = []
    for fault in ("none", *FAULTS):
        steps = rng.integers(cfg.fault_step_min, cfg.fault_step_max + 1, len(test_seeds))
        results = []
        for seed, step in zip(test_seeds, steps, strict=True):
            wrapper = None
            if fault != "none":

                def wrapper(env, f=fault, s=int(step)):  # noqa: E731
                    return FaultInjection(env, f, s, magnitude(cfg, f), seed=k)

            results.extend(
                rollout_policy(policy, pre, post, cfg.env, [seed], progress=False, env_wrapper=wrapper)
            )
        for r, step in zip(results, steps, strict=True):
            episodes.append(
                {**r.to_dict(), "fault": fault, "fault_step": int(step) if fault != "none" else None}
            )
    by_threshold = {name: stop_stats(episodes, thr) for name, thr in thresholds.items()}
    success = {
        f: float(np.mean([e["success"] for e in episodes if e["fault"] == f])) for f in ("none", *FAULTS)
    }
    return {
        "seed": k,
        "thresholds": thresholds,
        "success": success,
        "stops": by_threshold,
        "episodes": episodes,
    }


def run_fault_study(cfg: FaultStudyConfig) -> list[dict]:
    cfg.output_dir.mkdir(parents=True, exist_ok=True)
    started = time.time()
    seeds = []
    for k in tqdm(range(cfg.n_seeds), desc="fault study seeds"):
        path = cfg.output_dir / f"seed{k}.json"
        if path.exists():
            seeds.append(json.loads(path.read_text()))
            continue
        result = run_seed(cfg, k)
        path.write_text(json.dumps(result))
        seeds.append(result)
    lines = [
        "| threshold | caught (faulted failures stopped after the fault) | warned before the fault | "
        "false stops (nominal successes) | steps from stop to episode end (median) |",
        "|---|---|---|---|---|",
    ]
    for name in seeds[0]["stops"]:
        cells = []
        for key in ("caught", "warned_before_fault", "false_stops"):
            values = [100 * s["stops"][name][key] for s in seeds]
            mean, _ = mean_and_se(values)
            low, high = t_interval(values)
            cells.append(
                f"{mean:.0f} % (95% CI {low:.0f}..{high:.0f})" if len(values) > 1 else f"{mean:.0f} %"
            )
        # NaN where a seed's threshold never stopped an episode; "–" where none of the seeds' did.
        lead = defined_median([s["stops"][name]["median_steps_from_stop_to_end"] for s in seeds])
        lead_cell = "–" if np.isnan(lead) else f"{lead:.0f}"
        lines.append(f"| {name} | {cells[0]} | {cells[1]} | {cells[2]} | {lead_cell} |")
    success = {f: np.mean([s["success"][f] for s in seeds]) for f in seeds[0]["success"]}
    lines.append("")
    lines.append("Success per condition: " + ", ".join(f"{f} {100 * v:.0f} %" for f, v in success.items()))
    command = made_by()
    md = (
        "\n".join(lines)
        + f"\n\n{cfg.n_seeds} seeds x {cfg.n_test} test starts per condition. Made by: `{command}`\n"
    )
    (cfg.output_dir / "results.md").write_text(md)
    print(md)
    print(f"({time.time() - started:.0f} s)")
    return seeds
