"""The judge study: a LeRobot ACT acts on a real sim, a SAFARI judge scores every step, the scores are
measured as predictors of the actor's failure (traces stored, resumable, every score reported)."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_safari.calibration import conformal_band
from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.experiments.judge import JudgeStudyConfig, run_judge_study
from lerobot_safari.experiments.judge.report import choose_judge, derived_rules, stop_metrics
from lerobot_safari.experiments.judge.rollout import expert_recovers, point_of_no_return, replay_env
from lerobot_safari.experiments.judge.scores import SCORES
from lerobot_safari.imagination import imagine_policy_rollout, imagined_uncertainty, intent_uncertainty
from lerobot_safari.judge import nearest_distance
from lerobot_safari.networks import SafariDenoisingAutoencoder, SafariDynamicsNet, SafariPolicyNet
from lerobot_safari.replay import first_crossing

REPO = Path(__file__).resolve().parents[1]
SPLIT = SafariFetchPickPlaceEnv(perturb_steps=10, obs_layout="split")
TINY_ACT = {"dim_model": 32, "dim_feedforward": 64, "n_heads": 2, "n_encoder_layers": 1, "n_decoder_layers": 1,
            "n_vae_encoder_layers": 1, "chunk_size": 10, "n_action_steps": 2,
            "normalization_mapping": {"STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"}}  # fmt: skip


def test_intent_uncertainty_along_the_bc_heads_own_actions_is_u():
    torch.manual_seed(0)
    policy, dynamics = SafariPolicyNet(6, 2, [16]), SafariDynamicsNet(6, 2, [16])
    dae = SafariDenoisingAutoencoder(6, [16], 4)
    state = torch.randn(5, 6)
    states = imagine_policy_rollout(policy, dynamics, state, 3)  # (4, 5, 6)
    actions = policy(states[:-1]).transpose(0, 1)  # (5, 3, 2): the BC head's own plan
    torch.testing.assert_close(
        intent_uncertainty(dynamics, dae, state, actions),
        imagined_uncertainty(policy, dynamics, dae, state, 3),
    )
    # other actions imagine other states
    assert not torch.allclose(
        intent_uncertainty(dynamics, dae, state, actions + 1.0),
        imagined_uncertainty(policy, dynamics, dae, state, 3),
    )


def test_nearest_distance_is_zero_on_reference_states_and_exact_elsewhere():
    reference = torch.tensor([[0.0, 0.0], [3.0, 4.0]])
    query = torch.tensor([[3.0, 4.0], [0.0, 1.0], [6.0, 8.0]])
    torch.testing.assert_close(nearest_distance(query, reference, chunk=1), torch.tensor([0.0, 1.0, 5.0]))


def test_the_study_refuses_an_act_actor_on_the_flat_layout_and_unknown_act_fields(tmp_path):
    with pytest.raises(ValueError, match="env.obs_layout=split"):
        JudgeStudyConfig(env=SafariFetchPickPlaceEnv(), output_dir=tmp_path)
    from lerobot_safari.experiments.judge.actor import lerobot_policy_config

    with pytest.raises(ValueError, match=r"\['dim_modle'\] are not fields of LeRobot's 'act'"):
        lerobot_policy_config("act", {"dim_modle": 64})
    with pytest.raises(ValueError, match="'actt' is not a registered LeRobot policy type"):
        lerobot_policy_config("actt", {})


def test_point_of_no_return_on_the_real_sim():
    idle = [np.zeros(4, dtype=np.float32)] * 50  # the actor does nothing: the expert recovers from anywhere
    assert (
        point_of_no_return(SPLIT, 2000, idle, recovery_steps=50) is None
    )  # given 50 steps past any handover
    # an expert given 2 steps recovers from nowhere: the first handover already fails
    assert point_of_no_return(SPLIT, 2000, idle, recovery_steps=2) == 0


def test_the_point_of_no_return_leaves_the_expert_only_the_episodes_own_steps():
    idle = [np.zeros(4, dtype=np.float32)] * SPLIT.episode_length
    t = point_of_no_return(SPLIT, 2000, idle)  # the default: the steps left in the episode
    assert t is not None and 0 < t < SPLIT.episode_length  # the idle actor wasted the steps the expert needed
    env, expert = replay_env(SPLIT, None), make_expert(SPLIT.type)
    try:
        left = [
            expert_recovers(env, SPLIT.type, expert, 2000, idle, h, SPLIT.episode_length - h)
            for h in (t - 1, t)
        ]
    finally:
        env.close()
    assert left == [True, False]


def test_stop_metrics_on_hand_made_traces():
    over, under = [0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0], [0.0] * 7
    crossing_at = lambda w: np.array([2.0 if i == w else 0.0 for i in range(7)])  # noqa: E731
    tests = [crossing_at(2), crossing_at(4), crossing_at(1), np.array(under), crossing_at(3), np.array(under),
             crossing_at(3)]  # fmt: skip
    failed = np.array([True, True, True, True, False, False, True])
    # no return at 5 (warned 2: in time, lead 3), at 3 (warned 4: late), none reached (-2: warned only),
    # at 6 (never warned), two successes (one stopped), at 3 (warned exactly at it: late)
    no_return = np.array([5, 3, -2, 6, -1, -1, 3])
    m = stop_metrics(tests, failed, no_return, threshold=1.0)
    assert m["has_stop_level"] and m["failures"] == 5 and m["successes"] == 2
    assert m["failures_with_no_return"] == 4 and m["in_time"] == 1 / 4  # the -2 failure is not "in time"
    assert m["warned_failures"] == 4 / 5 and m["false_stops"] == 1 / 2
    assert m["lead_to_no_return"] == 3.0 and m["mean_warn_step_failures"] == (2 + 4 + 1 + 3) / 4
    assert m["f1"] == 2 * 4 / (5 + 5)  # 4 true warnings, 5 warnings, 5 failures
    none = stop_metrics(tests, failed, no_return, threshold=float("inf"))  # too few successes for a level
    assert (
        not none["has_stop_level"] and none["in_time"] == none["warned_failures"] == none["false_stops"] == 0
    )
    only_late = stop_metrics([np.array(over)], np.array([True]), np.array([-2]), threshold=1.0)
    assert (
        only_late["warned_failures"] == 1.0 and only_late["in_time"] != only_late["in_time"]
    )  # NaN: none reach


def test_fipers_two_keys_stop_only_where_both_scores_cross_their_levels():
    ok = np.ones(10, dtype=bool)  # ten successful validation episodes: each level is their largest max
    validation_u = [np.full(5, float(k)) for k in range(1, 11)]  # u level 10
    validation_shift = [np.full(5, 0.1 * k) for k in range(1, 11)]  # chunk_shift level 1.0
    test_u = [np.array([1.0, 1.0, 30.0, 30.0, 30.0, 1.0]), np.array([30.0] * 6)]
    test_shift = [np.array([0.0, 0.0, 0.0, 0.0, 3.0, 3.0]), np.array([0.5] * 6)]
    judged = {"u_bc": (test_u, validation_u, 10.0), "chunk_shift": (test_shift, validation_shift, 1.0)}
    rules = derived_rules(judged, ok, alpha=0.1)
    tests, validation, level = rules["two_key"]
    # u crosses at step 2, the action side at 4: the two keys turn together at 4; the second episode's
    # action side never crosses, so however high its u, no stop
    assert [first_crossing(t, level) for t in tests] == [4, None] and level == 1.0
    assert all(first_crossing(v, 1.0) is None for v in validation)  # no success crosses its own levels
    # the band's trace is z against the successes' per-step log-u statistics, its level the conformal c: z
    # crosses c exactly where u crosses the band exp(m + c s); its shape from one half of the successes and c
    # from the other (20 successes: 10 each), or both from all of them (band_split=False)
    validation_20 = [np.full(5, float(k)) for k in range(1, 21)]
    for split in (True, False):
        band_tests, band_validation, band_level = derived_rules(
            {"u_bc": (test_u, validation_20, 19.0)}, np.ones(20, dtype=bool), alpha=0.1, band_split=split
        )["u_band"]
        band = conformal_band(validation_20, 0.1, split=split)
        assert (
            [first_crossing(t, band_level) for t in band_tests]
            == [first_crossing(t, band) for t in test_u]
            == [2, 0]
        )
        crossed = sum(first_crossing(v, band_level) is not None for v in band_validation)
        assert crossed == (0 if split else 1)  # same-fit: the 19th of 20 is the level, the 20th crosses it
    few = np.arange(10) < 3  # three successes: no 0.1 level for u (or its band), neither rule can stop
    judged["u_bc"] = test_u, validation_u, float("inf")
    rules = derived_rules(judged, few, alpha=0.1)
    assert all(np.isinf(rules[name][2]) for name in ("u_band", "two_key"))
    # ... but both still rank the episodes: the band as log u, the two keys on the largest successful peaks
    assert np.allclose(rules["u_band"][0][1], np.log(test_u[1]))
    # u over the largest of its 3 successful peaks (3), chunk_shift over its own level (1.0)
    assert np.allclose(rules["two_key"][0][0], np.minimum(test_u[0] / 3.0, test_shift[0] / 1.0))


def test_rnd_is_zero_where_the_predictor_is_the_target_and_learns_the_training_states():
    from lerobot_safari.judge import RandomNetworkDistillation, distillation_error

    rnd = RandomNetworkDistillation(4, [16], 8, seed=0)
    states = torch.randn(64, 4, generator=torch.Generator().manual_seed(0))
    rnd.predictor.load_state_dict(rnd.target.state_dict())
    assert torch.equal(rnd(states), torch.zeros(64))
    x = torch.ones(1, 4)  # by hand: the mean squared difference over the outputs
    with torch.no_grad():
        rnd.predictor[-1].bias += 0.5
    assert distillation_error(rnd.predictor, rnd.target, x).item() == pytest.approx(0.25)
    fresh = RandomNetworkDistillation(4, [16], 8, seed=1)
    before = fresh(states).mean()
    losses = fresh.fit(states, steps=300, batch_size=32, lr=1e-2, seed=0)
    assert (
        losses[-1] < losses[0] and fresh(states).mean() < before / 10
    )  # the training states become familiar
    assert fresh(states + 5.0).mean() > 10 * fresh(states).mean()  # far states stay novel


def test_the_learned_failure_predictor_scores_each_validation_episode_by_a_model_not_fit_on_it():
    from lerobot_safari.calibration import cross_fit_failure_logits, score_features

    rng = np.random.default_rng(0)
    failed = np.arange(20) % 5 == 0  # 4 failures in 20, two in each fold
    u = [rng.uniform(1, 2, 12) * (10.0 if f else 1.0) for f in failed]  # failures run 10x higher
    features = [score_features([x]) for x in u]
    assert features[0].shape == (12, 3) and np.allclose(features[0][:, 0], np.log(u[0]))
    assert np.allclose(features[0][:, 1], np.maximum.accumulate(np.log(u[0]))) and features[0][-1, 2] == 11
    assert np.isfinite(score_features([np.array([0.0, np.inf])])).all()  # a 0 or an overflow stays finite
    validation, tests = cross_fit_failure_logits(features, failed, features[:2])
    peaks = np.array([v.max() for v in validation])
    assert peaks[failed].min() > peaks[~failed].max()  # out of fold, every failure above every success
    # out of fold: episode 0's logits come from the model fit on the other fold alone, not on itself
    changed = [f.copy() for f in features]
    changed[0] = changed[0] * 0 + 50.0
    again, _ = cross_fit_failure_logits(changed, failed, features[:2])
    assert all(np.array_equal(again[i], validation[i]) for i in range(2, 20, 2))  # its own fold: unchanged
    one_outcome = failed & (np.arange(20) % 2 == 0)  # every failure in fold 0: fold 1's model sees none
    val, test = cross_fit_failure_logits(features, one_outcome, features[:1])
    assert all(np.isinf(v).all() for v in val) and np.isinf(test[0]).all()


def test_the_committed_rule_picks_the_best_auroc_among_judges_that_keep_their_false_stops():
    def seed(k, scores):
        return {"seed": k, "actors": {"actor": {"scores": {
            name: {"auroc_first_20": a, "stop": {"false_stops": f}} for name, (a, f) in scores.items()}}}}  # fmt: skip

    seeds = [
        seed(
            0,
            {"u_bc": (0.70, 0.05), "u_band": (0.95, 0.30), "two_key": (0.80, 0.10), "learned": (0.84, 0.10)},
        ),
        seed(
            1,
            {"u_bc": (0.72, 0.05), "u_band": (0.95, 0.30), "two_key": (0.82, 0.10), "learned": (0.82, 0.18)},
        ),
    ]
    choice = choose_judge(seeds, false_stop_rate=0.1)
    # u_band has the best AUROC but stops 30 % of successes (> 0.1 + 0.05): out; learned (0.83, 0.14) is
    # 0.02 ahead of two_key (0.81), more than the 0.01 tie: learned
    assert choice["chosen"] == "learned" and choice["seeds"] == [0, 1]
    assert choice["candidates"]["learned"] == pytest.approx({"auroc": 0.83, "false_stops": 0.14})
    seeds[0]["actors"]["actor"]["scores"]["two_key"]["auroc_first_20"] = 0.83  # two_key 0.825: within the tie
    assert choose_judge(seeds, false_stop_rate=0.1)["chosen"] == "two_key"  # the earlier candidate
    for s in seeds:  # no candidate keeps its false stops: u_bc, the incumbent
        for e in s["actors"]["actor"]["scores"].values():
            e["stop"]["false_stops"] = 0.5
    assert choose_judge(seeds, false_stop_rate=0.1)["chosen"] == "u_bc"


def test_the_stop_rule_warns_the_most_failures_in_time_among_rules_that_keep_their_false_stops():
    from lerobot_safari.experiments.judge.report import choose_stop_rule, tuning_choice

    def seed(k, level, band):
        return {"seed": k, "actors": {"actor": {"scores": {
            name: {"auroc_first_20": 0.8, "stop": {"in_time": t, "false_stops": f}}
            for name, (t, f) in (("u_bc", level), ("u_band", band))}}}}  # fmt: skip

    seeds = [seed(0, (0.80, 0.10), (0.90, 0.10)), seed(1, (0.80, 0.10), (0.90, 0.12))]
    choice = choose_stop_rule(seeds, 0.1)
    assert choice["chosen"] == "band" and choice["rules"]["band"] == pytest.approx(
        {"in_time": 0.9, "false_stops": 0.11}
    )
    seeds[1]["actors"]["actor"]["scores"]["u_band"]["stop"]["false_stops"] = (
        0.30  # band's mean 0.20 > 0.15: out
    )
    assert choose_stop_rule(seeds, 0.1)["chosen"] == "level"
    seeds = [seed(0, (0.80, 0.10), (0.805, 0.02)), seed(1, (0.80, 0.10), (0.81, 0.02))]  # 0.0075 ahead: a tie
    assert choose_stop_rule(seeds, 0.1)["chosen"] == "level"
    seeds[0]["actors"]["actor"]["scores"]["u_bc"]["stop"]["in_time"] = float(
        "nan"
    )  # no failure reached no return
    assert (
        choose_stop_rule(seeds, 0.1)["rules"]["level"]["in_time"] == 0.8
    )  # the mean over the seeds with one
    assert tuning_choice(seeds, 0.1)["stop_rule"] == choose_stop_rule(seeds, 0.1)
    assert tuning_choice(seeds, 0.1)["chosen"] == choose_judge(seeds, 0.1)["chosen"]


def test_the_guards_one_default_pools_every_tasks_tuning_seeds(tmp_path):
    from lerobot_safari.experiments.judge.report import pooled_choice

    def seed(k, band, learned):
        return {"seed": k, "actors": {"actor": {"scores": {
            "u_bc": {"auroc_first_20": 0.7, "stop": {"false_stops": 0.1, "in_time": 0.8}},
            "u_band": {"auroc_first_20": band, "stop": {"false_stops": 0.1, "in_time": 0.7}},
            "learned": {"auroc_first_20": learned, "stop": {"false_stops": 0.1, "in_time": 0.9}}}}}}  # fmt: skip

    tasks = {"a": [seed(0, 0.90, 0.80), seed(1, 0.90, 0.80)], "b": [seed(0, 0.70, 0.86)]}
    for name, seeds in tasks.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "results.json").write_text(json.dumps({"seeds": seeds}))
        choice = choose_judge(seeds, 0.1)
        (tmp_path / name / "choice.json").write_text(json.dumps(choice))
    (tmp_path / "c").mkdir()  # a folder without a choice (an actor's tuning run) is not a task's pick
    (tmp_path / "d").mkdir()  # nor one holding other runs' pooled choice (another actor's tuning runs)
    (tmp_path / "d" / "choice.json").write_text(json.dumps(choose_judge(tasks["b"], 0.1)))
    pooled = pooled_choice(tmp_path, 0.1)
    # per task: a picks the band, b the learned predictor; pooled seed by seed, the band (0.833 vs 0.82)
    assert pooled["per_task"] == {"a": "u_band", "b": "learned"} and pooled["chosen"] == "u_band"
    assert pooled["candidates"]["u_band"]["auroc"] == pytest.approx((0.9 + 0.9 + 0.7) / 3)
    assert pooled["seeds"] == {"a": [0, 1], "b": [0]}
    assert pooled["stop_rule"]["chosen"] == "level"  # the one level warns more in time (0.8 vs 0.7)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("judge")
    cfg = JudgeStudyConfig(
        env=SPLIT, actor_fields=dict(TINY_ACT), actor_steps=30, judge_steps=200, n_seeds=1, n_demos=6,
        n_heldout=2, n_test=8, n_validation=8, workers=1, tune=True, output_dir=tmp / "out", work_dir=tmp / "work",
        spread_samples=2,
    )  # fmt: skip
    summary = run_judge_study(cfg)
    return cfg, summary


def test_the_study_scores_act_and_the_bc_head_with_every_score(study):
    cfg, summary = study
    seed = json.loads((cfg.output_dir / "seed0.json").read_text())
    assert json.dumps(seed, sort_keys=True) == json.dumps(summary["seeds"][0], sort_keys=True)
    for name in ("actor", "bc"):
        actor = seed["actors"][name]
        # the judge has a dynamics ensemble: every score and rule exists, but the BC head predicts no chunk to
        # shift or sample (so it has no second key either)
        expected = set(SCORES) | {"u_band", "two_key", "learned"}
        bc_lacks = {"chunk_shift", "two_key", "chunk_spread"}
        assert set(actor["scores"]) == expected - (bc_lacks if name == "bc" else set())
        traces = np.load(cfg.output_dir / "traces_seed0.npz")
        failed = ~traces[f"{name}_test_success"].astype(bool)
        no_return, length = traces[f"{name}_test_no_return"], traces[f"{name}_test_length"]
        assert actor["failures"] == failed.sum() and actor["success"] == 1 - failed.mean()
        # the expert gets the episode's own steps left: a failure that ran its whole episode reaches a point
        # of no return inside it
        assert ((no_return >= 0) & (no_return <= length))[failed & (length == SPLIT.episode_length)].all()
        for score in set(SCORES) & set(actor["scores"]):  # the stored scores (the rules: hand-made tests)
            stop, u = actor["scores"][score]["stop"], traces[f"{name}_test_{score}"]
            assert (stop["failures"], stop["successes"]) == (failed.sum(), (~failed).sum())
            warn = [np.flatnonzero(row > stop["threshold"]) for row in u]  # NaN past the end: never over
            in_time = [
                len(w) > 0 and w[0] < no_return[i]
                for i, w in enumerate(warn)
                if failed[i] and no_return[i] >= 0
            ]
            assert stop["failures_with_no_return"] == len(in_time)
            assert stop["in_time"] == np.mean(in_time) if in_time else np.isnan(stop["in_time"])
    from lerobot.configs import NormalizationMode, PreTrainedConfig

    actor = PreTrainedConfig.from_pretrained(cfg.seed_work(0) / "actor")
    assert actor.type == "act" and actor.normalization_mapping["ENV"] is NormalizationMode.MEAN_STD
    shift = traces["actor_test_chunk_shift"]  # 0 at each episode's first step (no chunk before), then moving
    assert (shift[:, 0] == 0).all() and np.nanmax(shift) > 0 and np.isnan(traces["bc_test_chunk_shift"]).all()
    spread = traces["actor_test_chunk_spread"]  # ACT without its VAE at inference: its sampled chunks agree
    running = np.isfinite(traces["actor_test_u_bc"])
    assert (spread[running] == 0).all() and np.isnan(traces["bc_test_chunk_spread"]).all()
    assert traces["actor_test_u_bc"].shape[0] == 8 and np.isfinite(traces["actor_loss"]).all()
    assert set(np.unique(traces["actor_test_no_return"])) <= {-2, -1, *range(0, 51)}
    assert (traces["actor_test_no_return"][traces["actor_test_success"]] == -1).all()
    md = (cfg.output_dir / "results.md").read_text()
    assert "u along the actor's own predicted chunk" in md and "Made by:" in md
    assert (cfg.output_dir / "judge.png").stat().st_size > 0


def test_the_guarded_act_runs_through_safari_guard_and_unpatched_lerobot_eval(study):
    cfg, summary = study
    through = json.loads((cfg.output_dir / "lerobot_eval_seed0.json").read_text())
    assert summary["through_lerobot"] == [through]
    seed = summary["seeds"][0]["actors"]["actor"]
    # lerobot-eval runs the same ACT on the same starts as the study's own rollouts: the same successes
    assert through["act_alone_success"] == seed["success"]
    assert (
        through["guarded_success"] <= through["act_alone_success"]
    )  # a stop never turns a failure into a success
    # safari-guard calibrates on the study's own validation starts and stops where the study's u crosses
    study = seed["scores"]["u_bc"]["stop"]
    assert through["stop_threshold"] == pytest.approx(study["threshold"], rel=1e-4)
    warned = study["warned_failures"] * study["failures"] if study["failures"] else 0
    false = study["false_stops"] * study["successes"] if study["successes"] else 0
    assert through["stopped"] == round(warned + false)
    assert "Through LeRobot's own commands" in (cfg.output_dir / "results.md").read_text()


def test_a_rerun_reads_the_stored_traces_and_gives_the_same_report(study):
    cfg, summary = study
    path = cfg.output_dir / "traces_seed0.npz"
    before = path.stat().st_mtime_ns
    again = run_judge_study(cfg)
    assert path.stat().st_mtime_ns == before
    assert json.dumps(again["seeds"], sort_keys=True) == json.dumps(summary["seeds"], sort_keys=True)


STORED = sorted(  # every finished study (a run still in progress has traces and no results.md yet)
    {
        p.parent
        for p in (REPO / "docs" / "results").glob("judge*/**/traces_seed*.npz")
        if (p.parent / "results.md").is_file()
    }
)


# The recorded command's analysis of a stored folder, run in a process of its own under the CPU kernels the
# results were computed with (`kernels.PINNED_KERNELS`, stored as cpu_kernels: they take effect only before torch
# is imported, and the learned predictor's level moves in its last bits with them): each seed's metrics as JSON.
RECOMPUTE = """
import json, shlex, sys
from pathlib import Path

import draccus
import numpy as np
import torch

from lerobot_safari.experiments.judge.config import JudgeStudyConfig
from lerobot_safari.experiments.judge.report import analyze_seed

folder = Path(sys.argv[1])
line = next(x for x in (folder / "results.md").read_text().splitlines() if x.startswith("Made by: `"))
args = shlex.split(line.removeprefix("Made by: `").removesuffix("`"))[1:]
config = next(a.split("=", 1)[1] for a in args if a.startswith("--config_path="))
cfg = draccus.parse(JudgeStudyConfig, config, args=[a for a in args if not a.startswith("--config_path=")])
seeds = {}
for k in cfg.seeds():
    with np.load(folder / f"traces_seed{k}.npz") as traces:
        seeds[k] = json.dumps(analyze_seed(cfg, k, dict(traces)), sort_keys=True)
print(json.dumps({"output_dir": str(cfg.output_dir.resolve()), "n_seeds": len(cfg.seeds()),
                  "actor_fields": cfg.actor_fields, "torch": torch.backends.cpu.get_cpu_capability(),
                  "seeds": seeds}))
"""


@pytest.mark.parametrize("folder", STORED, ids=[f"{p.parent.name}/{p.name}" for p in STORED])
def test_every_stored_judge_result_is_what_its_recorded_command_reads_from_its_traces(folder):
    import subprocess
    import sys

    stored = json.loads((folder / "results.json").read_text())
    kernels = {k: v for k, v in stored["cpu_kernels"].items() if k != "torch" and v is not None}
    env = {k: v for k, v in os.environ.items() if k not in kernels and k != "SAFARI_NATIVE_KERNELS"}
    done = subprocess.run(
        [sys.executable, "-c", RECOMPUTE, str(folder)], cwd=REPO, env={**env, **kernels},
        capture_output=True, text=True, timeout=1200,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    again = json.loads(done.stdout.strip().splitlines()[-1])
    assert again["torch"] == stored["cpu_kernels"]["torch"]  # the kernels the results were computed with
    assert again["output_dir"] == str(folder.resolve())
    assert stored["n_seeds"] == again["n_seeds"] and stored["actor"]["fields"] == again["actor_fields"]
    for k, metrics in again["seeds"].items():  # a rerun of the command simulates nothing: the same metrics
        assert metrics == json.dumps(json.loads((folder / f"seed{k}.json").read_text()), sort_keys=True), k


def test_the_study_validates_on_the_starts_safari_guard_calibrates_on():
    from lerobot_safari.cli.guard import VALIDATION_SEED_START as GUARD_START
    from lerobot_safari.experiments.judge.config import VALIDATION_SEED_START

    assert VALIDATION_SEED_START == GUARD_START  # seed 0's validation starts are the guard's conformal ones


def test_the_goal_lines_pair_the_chosen_judge_with_each_peer_by_seed_and_say_how_far_from_each_goal():
    from lerobot_safari.experiments.judge.report import goal_lines, paired_aurocs

    def seed(k, band, knn, in_time, false):
        scores = {"u_band": {"auroc_first_20": band, "stop": {"in_time": in_time, "false_stops": false}},
                  "knn": {"auroc_first_20": knn, "stop": {"in_time": 0.5, "false_stops": 0.1}}}  # fmt: skip
        return {"seed": k, "actors": {"actor": {"scores": scores}}}

    seeds = [
        seed(0, 0.80, 0.70, 0.9, 0.05),
        seed(1, 0.90, 0.75, 0.7, 0.15),
        seed(2, float("nan"), 0.9, 0.8, 0.1),
    ]
    p = paired_aurocs(seeds, "u_band", "knn")
    assert p["n"] == 2 and p["mean_diff"] == pytest.approx(
        (0.10 + 0.15) / 2
    )  # seed 2: band undefined, left out
    assert (p["wins"], p["losses"]) == (2, 0)

    class Cfg:
        env = SafariFetchPickPlaceEnv()

    text = "\n".join(goal_lines(Cfg, seeds, "u_band"))
    # warned in time 0.80 against 0.90: short by 0.10; false stops 0.10 meets <= 0.10; AUROC 0.85 short by 0.05
    assert "goal ≥ 0.90: short by 0.10" in text and "goal ≤ 0.10: met" in text
    assert "AUROC over the first 20 steps: 0.85 (" in text and "short by 0.05" in text
    assert "| `u_band` − `knn`" in text and "| 2 | +0.125" in text
    from lerobot_safari.experiments.judge.report import stop_rule_lines

    line = stop_rule_lines(Cfg, seeds, "band")[0]  # the band's stop: 0.80 in time, 0.10 false stops
    assert "--stop_rule=band" in line and "0.80 (" in line and "short by 0.10" in line and ": met)" in line
    seeds[1]["actors"]["actor"]["scores"]["u_band"]["stop"]["false_stops"] = 0.30  # mean 0.15: 0.05 over
    assert "goal ≤ 0.10: short by 0.05" in stop_rule_lines(Cfg, seeds, "band")[0]


def test_the_guards_default_stop_rule_is_the_one_chosen_on_the_latest_tuning_seeds():
    from lerobot_safari.cli.guard import SafariGuardCliConfig
    from lerobot_safari.experiments.judge.report import STOP_RULES

    choice = json.loads((REPO / "docs" / "results" / "judge_fresh2_tune" / "choice.json").read_text())
    assert choice["stop_rule"]["chosen"] in STOP_RULES  # one of safari-guard's --stop_rule values
    assert SafariGuardCliConfig.__dataclass_fields__["stop_rule"].default == choice["stop_rule"]["chosen"]
