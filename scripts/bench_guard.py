"""The guard's per-step overhead: `select_action` of a guarded ACT against the same ACT alone (its own
processors), batch 1, one CPU thread, interleaved rounds, medians of the thread CPU time per call.

    python scripts/bench_guard.py [--rounds 5 --calls 200] [--output docs/results/speed/guard.json]

The ACT is the small one of tests/test_guard.py (untrained: speed does not depend on the weights); the judge
is a SAFARI policy of the default sizes with imagination horizon T = 5, on pick-place's split layout. The
learned guard (`--score=learned`) reads every judge score with a kNN reference of `--reference` training states
(pick-place's 80 demos are about 4 000 frames) and rnd networks fit on them, its fold models fit on random
features of 20 episodes (the weights do not change its speed either).
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_safari import SafariConfig, SafariPolicy
from lerobot_safari.calibration import fold_models
from lerobot_safari.configuration_safari_guard import SafariGuardConfig
from lerobot_safari.imagination import imagined_uncertainty, imagined_uncertainty_cpu
from lerobot_safari.judge import (
    LEARNED,
    LEARNED_SCORES,
    FailurePredictor,
    RandomNetworkDistillation,
)
from lerobot_safari.modeling_safari_guard import SafariGuardPolicy
from lerobot_safari.processor_safari_guard import make_safari_guard_pre_post_processors

FEATURES = {
    OBS_STATE: PolicyFeature(FeatureType.STATE, (10,)),
    OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (18,)),
}
OUTPUT = {ACTION: PolicyFeature(FeatureType.ACTION, (4,))}


def stats(dims: dict) -> dict:
    return {k: {"mean": torch.zeros(d), "std": torch.ones(d), "min": -torch.ones(d), "max": torch.ones(d)}
            for k, d in dims.items()}  # fmt: skip


def build(reference: int):
    dims = {OBS_STATE: 10, OBS_ENV_STATE: 18, ACTION: 4}
    act_cfg = ACTConfig(
        device="cpu", input_features=FEATURES, output_features=OUTPUT, dim_model=64, dim_feedforward=256,
        n_heads=4, n_encoder_layers=1, n_decoder_layers=1, n_vae_encoder_layers=1, chunk_size=10, n_action_steps=5,
    )  # fmt: skip
    actor = ACTPolicy(act_cfg).eval()
    actor_pre, actor_post = make_pre_post_processors(act_cfg, dataset_stats=stats(dims))
    judge_cfg = SafariConfig(device="cpu", input_features=FEATURES, output_features=OUTPUT)
    judge = SafariPolicy(judge_cfg, dataset_stats=stats(dims)).eval()
    judge.set_calibration(torch.rand(100), torch.rand(100) + 1)
    judge_pre, judge_post = make_pre_post_processors(judge_cfg, dataset_stats=stats(dims))
    config = SafariGuardConfig(
        device="cpu", input_features=FEATURES, output_features=OUTPUT, actor_type="act"
    )
    guard = SafariGuardPolicy(
        config, actor=(actor, actor_pre, actor_post), judge=(judge, judge_pre, judge_post)
    )
    guard_pre, guard_post = make_safari_guard_pre_post_processors(config)
    generator = torch.Generator().manual_seed(0)
    states = torch.randn(reference, judge.config.state_dim, generator=generator)
    scores = [s for s in LEARNED_SCORES if s != "ensemble"]  # a judge of one dynamics network
    rng = np.random.default_rng(0)
    features = [rng.normal(size=(50, 2 * len(scores) + 1)) for _ in range(20)]
    models = fold_models(features, [k % 3 == 0 for k in range(20)])
    predictor = FailurePredictor(scores, states, RandomNetworkDistillation.fit_on(states, 0), models)
    learned_config = SafariGuardConfig(
        device="cpu", input_features=FEATURES, output_features=OUTPUT, actor_type="act", score=LEARNED,
        failure_model=predictor.failure_model(),
    )  # fmt: skip
    learned = SafariGuardPolicy(
        learned_config, actor=(actor, actor_pre, actor_post), judge=(judge, judge_pre, judge_post),
        failure_predictor=predictor,
    )  # fmt: skip
    return actor, actor_pre, actor_post, guard, guard_pre, guard_post, learned


def per_call_ms(fn, calls: int) -> float:
    for _ in range(10):
        fn()
    times = []
    for _ in range(calls):
        start = time.thread_time()
        fn()
        times.append(time.thread_time() - start)
    return 1000 * statistics.mean(times)  # the mean: ACT computes a chunk every n_action_steps calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--calls", type=int, default=200)
    parser.add_argument(
        "--reference", type=int, default=4000, help="training states of the learned guard's kNN"
    )
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    actor, actor_pre, actor_post, guard, guard_pre, guard_post, learned = build(args.reference)
    raw = {OBS_STATE: torch.randn(10), OBS_ENV_STATE: torch.randn(18)}
    guard.config.stop_threshold = learned.config.stop_threshold = float("inf")

    @torch.no_grad()
    def alone():
        return actor_post(actor.select_action(actor_pre(dict(raw))))

    @torch.no_grad()
    def guarded():
        return guard_post(guard.select_action(guard_pre(dict(raw))))

    @torch.no_grad()
    def guarded_learned():
        return guard_post(learned.select_action(guard_pre(dict(raw))))

    # u(s_t) alone, as the guard computes it on the CPU (numpy) and as the torch pass computes it
    judge, horizon = guard.judge, guard.judge.config.imagination_horizon
    state = judge.policy_state(
        guard.judge_pre({k: guard_pre(dict(raw))[k] for k in judge.config.input_features})
    )
    m = judge.model

    @torch.no_grad()
    def u_torch():
        return imagined_uncertainty(m.policy, m.dynamics, m.dae, state, horizon)

    @torch.no_grad()
    def u_numpy():
        return imagined_uncertainty_cpu(m.policy, m.dynamics, m.dae, state, horizon)

    calls = {
        "act alone": alone,
        "guarded act": guarded,
        "guarded act, learned": guarded_learned,
        "u, torch pass": u_torch,
        "u, numpy pass": u_numpy,
    }
    rounds = {k: [] for k in calls}
    for _ in range(args.rounds):
        for name, fn in calls.items():
            rounds[name].append(per_call_ms(fn, args.calls))
    ms = {k: statistics.median(v) for k, v in rounds.items()}
    out = {
        "command": " ".join(["python scripts/bench_guard.py", *sys.argv[1:]]),
        "ms_per_step": ms,
        "guard_overhead_ms": ms["guarded act"] - ms["act alone"],
        "learned_guard_overhead_ms": ms["guarded act, learned"] - ms["act alone"],
        "learned_over_u_guard_overhead": (ms["guarded act, learned"] - ms["act alone"])
        / (ms["guarded act"] - ms["act alone"]),
        "learned_reference_states": args.reference,
        "u_torch_over_numpy": ms["u, torch pass"] / ms["u, numpy pass"],
        "imagination_horizon": horizon,
    }
    print(json.dumps(out, indent=2))
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
