"""Latency of one select_action at batch 1 on one CPU thread: SAFARI hybrid, SAFARI beta=0, a plain MLP of the
same width, and LeRobot's own `tdmpc` policy for the same state and action sizes.

    python scripts/bench_select_action.py [--rounds 5 --calls 200] [--output docs/results/speed/results.json]

Same process, interleaved rounds (every method once per round, medians over rounds), so that machine noise
hits all methods alike. Times are the CPU time of the calling thread (`time.thread_time`; torch runs on that
one thread), so other jobs on the machine do not inflate them. Also: the batched planner's scoring against a
Python loop over candidates.
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_safari import SafariConfig, SafariPolicy
from lerobot_safari.networks import mlp
from lerobot_safari.planner import plan_cost

STATE_DIM, ACTION_DIM = 28, 4


def median_ms(fn, calls: int) -> float:
    for _ in range(5):
        fn()
    times = []
    for _ in range(calls):
        start = time.thread_time()
        fn()
        times.append(time.thread_time() - start)
    return 1000 * statistics.median(times)


def features():
    return (
        {OBS_STATE: PolicyFeature(FeatureType.STATE, (STATE_DIM,))},
        {ACTION: PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))},
    )


def safari(**kwargs) -> SafariPolicy:
    inputs, outputs = features()
    return SafariPolicy(
        SafariConfig(device="cpu", input_features=inputs, output_features=outputs, **kwargs)
    ).eval()


def tdmpc():
    from lerobot.policies.tdmpc.configuration_tdmpc import TDMPCConfig
    from lerobot.policies.tdmpc.modeling_tdmpc import TDMPCPolicy

    inputs, outputs = features()
    cfg = TDMPCConfig(device="cpu", input_features=inputs, output_features=outputs)
    return TDMPCPolicy(cfg).eval()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--calls", type=int, default=200)
    parser.add_argument("--tdmpc_calls", type=int, default=5)
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    batch = {OBS_STATE: torch.randn(1, STATE_DIM)}
    width = SafariConfig().policy_hidden_dims
    plain = mlp(STATE_DIM, width, ACTION_DIM).eval()
    hybrid, bc = safari(), safari(beta=0.0)
    cem = safari(planner="cem", planner_samples=128, planner_iterations=3, planner_elites=16)
    pessimist = safari(dynamics_ensemble_size=5, planner_pessimism=10.0)
    methods = {
        f"SAFARI hybrid (default: {hybrid.config.planner} {hybrid.config.planner_samples}x"
        f"{hybrid.config.planner_iterations}, beta={hybrid.config.beta})": (
            lambda: hybrid.select_action(batch),
            1,
        ),
        "SAFARI hybrid, CEM 128x3 (the default before the lean plan)": (
            lambda: cem.select_action(batch),
            1,
        ),
        "SAFARI hybrid + pessimism (dynamics ensemble of 5)": (lambda: pessimist.select_action(batch), 1),
        "SAFARI beta=0 (BC + u every step)": (lambda: bc.select_action(batch), 1),
        f"plain MLP {width}": (lambda: plain(batch[OBS_STATE]), 1),
        "SAFARI imagined_uncertainty T=5": (lambda: bc.imagined_uncertainty(batch), 1),
    }
    policy_tdmpc = tdmpc()
    methods["LeRobot tdmpc (default config)"] = (
        lambda: (policy_tdmpc.reset(), policy_tdmpc.select_action(batch)),
        args.tdmpc_calls,
    )
    rounds: dict[str, list[float]] = {name: [] for name in methods}
    with torch.inference_mode():
        for _ in range(args.rounds):
            for name, (fn, scale) in methods.items():
                calls = args.calls if scale == 1 else scale
                rounds[name].append(median_ms(fn, calls))
        cfg = hybrid.config
        m = hybrid.model
        candidates = torch.randn(cfg.planner_samples, 1, cfg.plan_horizon, ACTION_DIM)
        state = batch[OBS_STATE]
        batched = median_ms(lambda: plan_cost(m.policy, m.dynamics, m.dae, state, candidates, cfg), 100)
        looped = median_ms(
            lambda: [plan_cost(m.policy, m.dynamics, m.dae, state, c[None], cfg) for c in candidates], 5
        )
    result = {name: statistics.median(v) for name, v in rounds.items()}
    names = list(result)
    hybrid_ms, bc_ms = result[names[0]], result["SAFARI beta=0 (BC + u every step)"]
    tdmpc_ms = result["LeRobot tdmpc (default config)"]
    print(f"select_action, batch 1, 1 thread, {args.rounds} interleaved rounds (torch {torch.__version__})")
    for name, ms in result.items():
        print(f"  {name:60s} {ms:9.3f} ms")
    ratios = {
        "hybrid_over_beta0": hybrid_ms / bc_ms,
        "cem128x3_over_hybrid": result[names[1]] / hybrid_ms,
        "pessimism_over_hybrid": result["SAFARI hybrid + pessimism (dynamics ensemble of 5)"] / hybrid_ms,
        "beta0_over_plain_mlp": bc_ms / result[f"plain MLP {width}"],
        "tdmpc_over_hybrid": tdmpc_ms / hybrid_ms,
        "planner_loop_over_batched": looped / batched,
    }
    for name, value in ratios.items():
        print(f"  {name:60s} {value:9.1f}x")
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        command = " ".join(["python scripts/bench_select_action.py", *sys.argv[1:]])
        args.output.write_text(json.dumps({"command": command, "ms": result, "ratios": ratios}, indent=2))


if __name__ == "__main__":
    main()
