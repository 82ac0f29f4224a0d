"""Does the stop stop failures and spare successes? For trained SAFARI policies acting as configured (hybrid by
default), the paper's factor threshold against the conformal one that `safari-calibrate --validation_episodes`
stores, on each policy's own test starts.

Policy k is calibrated on validation starts 3000 + k n_validation onwards and tested on 1000 + k n_test onwards
(the quickstart's test starts for its seed k). Each test episode runs to its end once, keeping u; a rule stops
an episode at the first step with u above its threshold, so one rollout scores every rule.
"""

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.envs.configs import EnvConfig
from lerobot.policies.factory import make_pre_post_processors

from lerobot_safari.envs.configs import TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.evaluation import rollout_policy, validation_rollouts, validation_stop_threshold
from lerobot_safari.experiments.made_by import made_by
from lerobot_safari.experiments.stats import t_interval
from lerobot_safari.modeling_safari import SafariPolicy
from lerobot_safari.seeds import VALIDATION_SEED_START


def stop_scores(traces: list[list[float]], success: list[bool], threshold: float) -> dict:
    """What "stop at the first u > threshold" does to these episodes: the share of successes it stops (false
    stops), of failures it stops (caught) and the mean step of the caught failures' stops."""
    first = [next((t for t, u in enumerate(trace) if u > threshold), None) for trace in traces]
    ok = np.asarray(success, dtype=bool)
    stopped = np.array([f is not None for f in first])
    caught_steps = [f for f, s in zip(first, ok, strict=True) if f is not None and not s]
    return {
        "threshold": threshold,
        "false_stops": float(stopped[ok].mean()) if ok.any() else float("nan"),
        "caught": float(stopped[~ok].mean()) if (~ok).any() else float("nan"),
        "mean_stop_step": float(np.mean(caught_steps)) if caught_steps else float("nan"),
    }


def study_policy(
    path: Path, k: int, env_cfg: EnvConfig, n_validation: int, n_test: int, alpha: float
) -> dict:
    policy = SafariPolicy.from_pretrained(path)  # every episode runs to its end: the rules score its trace
    policy.require_calibration("be scored as a stop")
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(path))
    first_validation = VALIDATION_SEED_START + k * n_validation
    validation = list(range(first_validation, first_validation + n_validation))
    conformal, n_solved = validation_stop_threshold(
        validation_rollouts(policy, pre, post, env_cfg, validation), alpha
    )
    first_test = TEST_SEED_START + k * n_test
    torch.manual_seed(first_test)
    test = rollout_policy(
        policy,
        pre,
        post,
        env_cfg,
        list(range(first_test, first_test + n_test)),
        progress=False,
        stop_on_failure=False,
    )
    traces, success = [r.uncertainty for r in test], [r.success for r in test]
    return {
        "policy": str(path),
        "beta": policy.config.beta,
        "test_seeds": [first_test, first_test + n_test - 1],
        "validation_successes": n_solved,
        "test_success": float(np.mean(success)),
        "factor": stop_scores(traces, success, policy.judge.stop_level("factor")),
        "conformal": stop_scores(traces, success, conformal),
    }


@dataclass
class StopStudyConfig:
    study: str = "stop"  # the study this config runs (`safari-experiment --config_path=...`)
    # Calibrated SAFARI policy folders (policy k: seed k), e.g. the quickstart's outputs/quickstart/policy_seed{k}.
    policies: list[Path] = field(default_factory=list)
    env: SafariFetchPickPlaceEnv = field(default_factory=lambda: SafariFetchPickPlaceEnv(perturb_steps=10))
    n_validation: int = 50
    n_test: int = 50
    false_stop_rate: float = 0.1
    output_dir: Path = Path("docs/results/stop")

    def __post_init__(self):
        if not self.policies:
            raise ValueError(
                "policies is empty: name the calibrated SAFARI policy folders, --policies=[DIR,...]"
            )


def run_stop_study_config(cfg: StopStudyConfig) -> dict:
    out = run_stop_study(
        cfg.policies, cfg.env, cfg.output_dir, cfg.n_validation, cfg.n_test, cfg.false_stop_rate, made_by()
    )
    print((cfg.output_dir / "results.md").read_text())
    return out


def run_stop_study(
    paths: list[Path],
    env_cfg: EnvConfig,
    output_dir: Path,
    n_validation: int,
    n_test: int,
    alpha: float,
    command: str,
) -> dict:
    rows = [study_policy(Path(p), k, env_cfg, n_validation, n_test, alpha) for k, p in enumerate(paths)]
    out = {"command": command, "false_stop_rate": alpha, "policies": rows}
    output_dir.mkdir(parents=True, exist_ok=True)
    (output_dir / "results.json").write_text(json.dumps(out, indent=2))
    (output_dir / "results.md").write_text(stop_table(rows, alpha, command))
    return out


def stop_table(rows: list[dict], alpha: float, command: str) -> str:
    lines = [
        f"Stop rules on {len(rows)} policies × their own test starts (test success "
        f"{100 * np.mean([r['test_success'] for r in rows]):.1f} %), mean over policies (95% t-CI).",
        "",
        "| rule | false stops on successes | failures caught | mean step of the stop |",
        "|---|---|---|---|",
    ]
    for rule, name in (("factor", "failure_factor × reference (the paper's form)"),
                       ("conformal", f"conformal, {100 * alpha:.0f} % (validation rollouts)")):  # fmt: skip
        cells = []
        for key in ("false_stops", "caught", "mean_stop_step"):
            values = [r[rule][key] for r in rows if not math.isnan(r[rule][key])]
            if not values:
                cells.append("–")
                continue
            mean, lo, hi = np.mean(values), *t_interval(values)
            scale = 1 if key == "mean_stop_step" else 100
            unit = "" if key == "mean_stop_step" else " %"
            cells.append(f"{scale * mean:.1f}{unit} ({scale * lo:.1f} .. {scale * hi:.1f})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join([*lines, "", f"Made by: `{command}`", ""])
