"""Latency of SafariPolicy.select_action at batch 1 on one CPU thread: planning (beta > 0) vs plain BC.

    python scripts/bench_select_action.py [--repeats 300]

Prints median milliseconds per call and the ratios, plus the batched planner's scoring against the same
scoring done one candidate at a time in a Python loop.
"""

import argparse
import statistics
import time

import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_safari import SafariConfig, SafariPolicy
from lerobot_safari.planner import plan_cost


def median_ms(fn, repeats: int) -> float:
    for _ in range(10):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def make_policy(**kwargs) -> SafariPolicy:
    cfg = SafariConfig(
        device="cpu",
        input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (28,))},
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (4,))},
        **kwargs,
    )
    return SafariPolicy(cfg).eval()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    batch = {OBS_STATE: torch.randn(1, 28)}
    rows = {}
    with torch.inference_mode():
        for name, kwargs in [
            ("bc (beta=0)", {"beta": 0.0}),
            ("hybrid cem 128x3 (beta=0.2)", {"beta": 0.2}),
            ("hybrid random shooting 128 (beta=0.2)", {"beta": 0.2, "planner": "random_shooting"}),
            ("hybrid cem, trajectory objective", {"beta": 0.2, "planner_objective": "trajectory"}),
        ]:
            policy = make_policy(**kwargs)
            rows[name] = median_ms(lambda p=policy: p.select_action(batch), args.repeats)
        policy = make_policy()
        rows["imagined_uncertainty T=5"] = median_ms(lambda: policy.imagined_uncertainty(batch), args.repeats)
        m, settings = policy.model, policy.config
        candidates = torch.randn(settings.samples, 1, settings.horizon, 4)
        state = batch[OBS_STATE]
        batched = median_ms(lambda: plan_cost(m.policy, m.dynamics, m.dae, state, candidates, settings), 100)
        looped = median_ms(
            lambda: [plan_cost(m.policy, m.dynamics, m.dae, state, c[None], settings) for c in candidates], 10
        )
    base = rows["bc (beta=0)"]
    print(f"select_action, batch 1, 1 thread, median of {args.repeats} calls (torch {torch.__version__})")
    for name, ms in rows.items():
        print(f"  {name:42s} {ms:7.3f} ms   {ms / base:5.1f}x bc")
    print(
        f"planner scoring of {settings.samples} candidates: batched {batched:.3f} ms, "
        f"python loop {looped:.3f} ms, loop / batched = {looped / batched:.1f}x"
    )


if __name__ == "__main__":
    main()
