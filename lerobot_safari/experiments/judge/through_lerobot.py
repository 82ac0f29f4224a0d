"""The guarded ACT through LeRobot's own commands: for a study seed, `safari-guard` writes the guarded policy of
that seed's ACT and judge (its conformal stop from validation rollouts), and unpatched `lerobot-eval` runs the
ACT alone and guarded on the seed's test starts. Stops are read from the guard's log lines; an episode the
guard stopped is a stopped failure when the ACT alone failed it, a false stop when the ACT alone solved it and
the guarded ACT did not."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

from lerobot_safari.envs.factory import env_cli_args
from lerobot_safari.experiments.judge.config import VALIDATION_SEED_START  # the one safari-guard uses

STOP_LINE = re.compile(r"predicted in episode\(s\) \[([\d, ]+)\] of the batch at step (\d+)")


def cli(name: str) -> str:
    """A console script of this environment (next to its Python)."""
    return str(Path(sys.executable).with_name(name))


def eval_successes(info: dict) -> list[bool]:
    """Per-episode successes of an eval_info.json (lerobot-eval 0.6.1: per task, in the order of the seeds
    --seed, --seed + 1, ...)."""
    tasks = info.get("per_task", [])
    if len(tasks) != 1:
        raise ValueError(f"expected the results of one task in eval_info.json, got {len(tasks)}")
    return [bool(x) for x in tasks[0]["metrics"]["successes"]]


def run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """Run a LeRobot/SAFARI command; without a display, MuJoCo renders lerobot-eval's videos off-screen (EGL)
    unless MUJOCO_GL says otherwise (a headless run would otherwise fail after the whole study)."""
    env = dict(os.environ)
    if "MUJOCO_GL" not in env and not env.get("DISPLAY"):
        env["MUJOCO_GL"] = "egl"
    proc = subprocess.run(args, cwd=cwd, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"{Path(args[0]).name} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return proc


def lerobot_eval(policy: Path, env_cfg, first_seed: int, episodes: int, out: Path) -> tuple[list[bool], str]:
    """(success per episode in seed order, stderr) of `lerobot-eval` on seeds first_seed .. + episodes - 1, all
    in one batch of synchronous envs (one process; 50 asynchronous env workers would not fit in memory here)."""
    proc = run(
        [cli("lerobot-eval"), f"--policy.path={policy}", *env_cli_args(env_cfg), f"--eval.n_episodes={episodes}",
         f"--eval.batch_size={episodes}", "--eval.use_async_envs=false", f"--seed={first_seed}",
         f"--output_dir={out}"], cwd=out.parent,
    )  # fmt: skip
    successes = eval_successes(json.loads((out / "eval_info.json").read_text()))
    if len(successes) != episodes:
        raise RuntimeError(f"lerobot-eval ran {len(successes)} episodes, expected {episodes}")
    return successes, proc.stderr


def guarded_through_lerobot(cfg, k: int, test_starts: list[int]) -> dict:
    """safari-guard + lerobot-eval (ACT alone, guarded) for study seed k; the rates as LeRobot's commands give.
    The guard stops on one conformal u level (`--stop_rule=level`), the study's `u_bc` row it is checked against."""
    root = cfg.seed_work(k).resolve()
    guarded = root / "guarded"
    run(
        [cli("safari-guard"), f"--actor.path={root / 'actor'}", f"--judge.path={root / 'judge'}",
         f"--output_dir={guarded}", *env_cli_args(cfg.env), f"--validation_episodes={cfg.n_validation}",
         f"--false_stop_rate={cfg.false_stop_rate}", "--stop_rule=level"], cwd=root,
    )  # fmt: skip
    threshold = json.loads((guarded / "config.json").read_text())["stop_threshold"]
    alone, _ = lerobot_eval(root / "actor", cfg.env, test_starts[0], len(test_starts), root / "eval_actor")
    with_guard, log = lerobot_eval(guarded, cfg.env, test_starts[0], len(test_starts), root / "eval_guarded")
    stops = {}
    for indices, step in STOP_LINE.findall(log):
        for i in indices.split(","):
            stops.setdefault(int(i), int(step))
    # A stop logged for an episode that had already ended (the batch runs until its longest episode ends)
    # changes nothing: a success stays one. A false stop is a success of the ACT alone that the guard undid.
    failures = [i for i, ok in enumerate(alone) if not ok]
    successes = [i for i, ok in enumerate(alone) if ok]
    stops = {i: s for i, s in stops.items() if not alone[i] or not with_guard[i]}
    return {
        "seed": k,
        "test_starts": [test_starts[0], test_starts[-1]],
        "validation_starts": [VALIDATION_SEED_START, VALIDATION_SEED_START + cfg.n_validation - 1],
        "stop_threshold": threshold,
        "act_alone_success": sum(alone) / len(alone),
        "guarded_success": sum(with_guard) / len(with_guard),
        "stopped": len(stops),
        "stopped_failures": sum(i in stops for i in failures) / len(failures) if failures else None,
        "false_stops": sum(i in stops for i in successes) / len(successes) if successes else None,
        "stop_steps": {str(i): s for i, s in sorted(stops.items())},
        "commands": [
            "safari-guard --actor.path=<seed>/actor --judge.path=<seed>/judge ...",
            "lerobot-eval ...",
        ],
    }
