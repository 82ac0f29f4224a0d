import numpy as np
import pytest

from lerobot_safari.calibration import conformal_band, conformal_threshold


def test_conformal_threshold_is_the_right_order_statistic():
    scores = list(range(1, 20))  # n = 19: k = ceil(20 * 0.95) = 19, the largest
    assert conformal_threshold(scores[::-1], 0.05) == 19
    assert conformal_threshold(scores, 0.10) == 18  # k = ceil(20 * 0.9) = 18
    assert conformal_threshold(list(range(9)), 0.05) == float("inf")  # too few successes: never stop
    assert conformal_threshold([], 0.05) == float("inf")


def test_conformal_threshold_keeps_false_stops_at_most_alpha():
    rng = np.random.default_rng(0)
    trials, alpha, n = 4000, 0.1, 30
    exceed = 0
    for _ in range(trials):
        scores = rng.lognormal(size=n + 1)  # n validation successes and one new success
        exceed += scores[-1] > conformal_threshold(scores[:-1], alpha)
    rate = exceed / trials
    # Exact coverage gives P(exceed) = 1 - ceil((n+1)(1-alpha)) / (n+1) = 3/31 = 0.097; 3 standard errors.
    assert rate <= 3 / 31 + 3 * np.sqrt(0.1 * 0.9 / trials)
    assert rate > 0.05  # and it is not needlessly loose


def test_the_conformal_band_follows_the_successes_step_by_step():
    steps = np.arange(6)
    # twenty successes whose u grows with the step, k (1 + t) for k = 1..20; split=False: the shape and c from
    # all of them, with alpha 0.1 the band is the 19th highest at every step, 19 (1 + t) (ceil(21 x 0.9) = 19)
    successes = [k * (1.0 + steps) for k in range(1, 21)]
    band = conformal_band(successes, alpha=0.1, split=False)
    np.testing.assert_allclose(band, 19.0 * (1.0 + steps), rtol=1e-9)
    # split (the default): the shape from k = 1, 3, .., 19 and c from k = 2, 4, .., 20 (n = 10, the 10th of 10):
    # still proportional to (1 + t), at the largest calibration episode, 20 (1 + t)
    np.testing.assert_allclose(conformal_band(successes, alpha=0.1), 20.0 * (1.0 + steps), rtol=1e-9)
    # a constant level (the episode-max rule) at 114 would miss a failure at 30 on step 0; the band sees it
    assert conformal_threshold([t.max() for t in successes], 0.1) == 114.0 and band[0] < 30.0
    # shorter successes: steps where fewer than min_episodes still run keep the last band value
    short = [k * (1.0 + steps[: 3 if k > 8 else 6]) for k in range(1, 21)]
    band = conformal_band(short, alpha=0.1, min_episodes=5)
    assert band[3] == band[4] == band[5] == band[2]
    # too few successes for the guarantee (k > n) or for a step's statistics: never stop; split, the guarantee
    # needs 9 in the calibration half
    assert np.isinf(conformal_band(successes[:5], alpha=0.1, split=False)).all()
    assert np.isinf(conformal_band(successes[:4], alpha=0.5, split=False)).all()
    assert np.isinf(conformal_band(successes[:17], alpha=0.1)).all()
    assert np.isfinite(conformal_band(successes[:18], alpha=0.1)).all()


def test_the_split_band_sets_its_level_on_successes_its_shape_never_saw():
    from lerobot_safari.calibration import split_successes

    steps = np.arange(4)
    successes = [k * (1.0 + steps) for k in range(1, 21)]
    shape, level = split_successes([*successes[:3], np.array([]), *successes[3:]])  # empty episodes dropped
    assert [t[0] for t in shape] == list(range(1, 21, 2)) and [t[0] for t in level] == list(range(2, 21, 2))
    # the calibration half's largest success raised to 30 (1 + t): the split band's c is its z, the band 30 (1 + t);
    # fit on all of them, the shape widens with it and c is the 19th of 20 z-scores, the band 19 (1 + t)
    high = [*successes[:19], 30.0 * (1.0 + steps)]
    np.testing.assert_allclose(conformal_band(high, 0.1), 30.0 * (1.0 + steps), rtol=1e-9)
    np.testing.assert_allclose(conformal_band(high, 0.1, split=False), 19.0 * (1.0 + steps), rtol=1e-9)


def test_the_split_band_keeps_new_successes_crossing_at_most_alpha():
    rng = np.random.default_rng(0)
    trials, alpha, n, horizon = 300, 0.1, 40, 12
    crossed = 0
    for _ in range(trials):
        # exchangeable episodes: a random level, a random slope and step noise in log u
        level, slope = rng.normal(size=(n + 1, 1)), rng.normal(0, 0.1, size=(n + 1, 1))
        logs = level + slope * np.arange(horizon) + rng.normal(0, 0.3, size=(n + 1, horizon))
        band = conformal_band(list(np.exp(logs[:-1])), alpha)
        crossed += bool(np.any(np.exp(logs[-1]) > band))
    rate = crossed / trials
    # split conformal over the 20 calibration successes: P(cross) <= 1 - ceil(21 x 0.9) / 21 = 2/21; 3 SE
    assert rate <= 2 / 21 + 3 * np.sqrt(0.1 * 0.9 / trials)
    assert rate > 0.02  # and it is not needlessly loose


def test_per_step_reference_is_the_held_out_quantile_over_its_window():
    from lerobot_safari.calibration import per_step_reference

    # two held-out episodes: u by step
    u = np.array([1.0, 2.0, 3.0, 10.0, 1.0, 1.0, 1.0, 1.0, 20.0])
    steps = np.array([0, 1, 2, 3, 4, 0, 1, 2, 3])
    np.testing.assert_allclose(per_step_reference(u, steps, 0, 1.0), [1, 2, 3, 20, 1])
    np.testing.assert_allclose(per_step_reference(u, steps, 1, 1.0), [2, 3, 20, 20, 20])
    np.testing.assert_allclose(per_step_reference(u, steps, 0, 0.5), [1, 1.5, 2, 15, 1])
    with pytest.raises(ValueError, match="one step per held-out u"):
        per_step_reference(u, steps[:-1], 1, 0.9)


def test_traces_step_reference_steps_each_trace_from_zero_and_skips_empty_ones():
    from lerobot_safari.calibration import traces_step_reference

    traces = [[1.0, 2.0, 3.0, 10.0, 1.0], [], [1.0, 1.0, 1.0, 20.0]]
    np.testing.assert_allclose(traces_step_reference(traces, 0, 1.0), [1, 2, 3, 20, 1])
    assert traces_step_reference([[], []], 0, 1.0) is None


def test_out_of_scale_dims_names_the_dims_beyond_the_limit():
    import torch

    from lerobot_safari.calibration import out_of_scale_dims

    states = torch.zeros(3, 5, 4)
    states[1, 2, 3] = -1e7
    states[0, 0, 1] = 99.0
    assert out_of_scale_dims(states) == [3]


def test_calibration_on_one_training_episode_warns_of_the_goal_dims(demo_root, caplog):
    from lerobot_safari import SafariConfig
    from lerobot_safari.training import train_and_calibrate
    from tests.conftest import REPO_ID

    # LeRobot's plain mean/std (state_std_floor=0): the goal's 0 std makes u measure the goal alone.
    with caplog.at_level("WARNING"):
        one = train_and_calibrate(
            SafariConfig(device="cpu", state_std_floor=0.0), REPO_ID, demo_root, [0], [1], 20, progress=False
        )
    # The goal (last 3 state dims) is constant within an episode: with one training episode its std is 0.
    assert {25, 26, 27} <= set(one.calibration["out_of_scale_dims"])
    assert "calibration is dominated by SAFARI state dims" in caplog.text
    # The default floor scales the dims that barely varied like a typical dim: none is out of scale.
    floored = train_and_calibrate(
        SafariConfig(device="cpu"), REPO_ID, demo_root, [0], [1], 20, progress=False
    )
    assert floored.calibration["out_of_scale_dims"] == []
    assert floored.calibration["heldout_median"] < one.calibration["heldout_median"] / 1e6
    ten = train_and_calibrate(
        SafariConfig(device="cpu"), REPO_ID, demo_root, list(range(10)), [10, 11], 20, progress=False
    )
    assert ten.calibration["out_of_scale_dims"] == []


def test_an_odd_held_out_demo_does_not_set_the_thresholds(trained, demo_root, caplog):
    """A held-out demo with a state far outside the training data (as a tipped cube) is left out of the
    held-out quantiles, so the thresholds are those of the ordinary held-out demos; 0 keeps it (the old way)."""
    import copy

    import torch

    from lerobot_safari.training import calibrate_policy, load_frames
    from tests.conftest import REPO_ID

    policy, pre = copy.deepcopy(trained["policy"]), trained["pre"]
    train = load_frames(REPO_ID, demo_root, list(range(10)), policy.config, pre)
    heldout = load_frames(REPO_ID, demo_root, [10, 11], policy.config, pre)
    odd = {k: v.clone() for k, v in heldout.items()}
    odd["observation.state"][:, 5] += 300.0  # every frame of a third held-out "demo" 300 stds out in dim 5
    both = {k: torch.cat([heldout[k], odd[k]]) for k in heldout}
    calibrate_policy(policy, train, heldout)
    ordinary = policy.query_threshold
    with caplog.at_level("WARNING"):
        summary = calibrate_policy(policy, train, both)
    assert summary["heldout_frames_left_out"] == len(odd["observation.state"])
    assert "calibration leaves out" in caplog.text
    assert policy.query_threshold == pytest.approx(ordinary)
    policy.config.calibration_outlier_std = 0.0
    calibrate_policy(policy, train, both)
    assert policy.query_threshold > 10 * ordinary


def test_the_learned_failure_model_separates_rising_from_flat_traces():
    from lerobot_safari.calibration import (
        best_alarm_threshold,
        failure_features,
        failure_logits,
        fit_failure_model,
    )

    rng = np.random.default_rng(0)
    flat = [np.exp(rng.normal(0.0, 0.3, 30)) for _ in range(20)]  # successes: u stays near 1
    rising = [np.exp(np.linspace(0, 3, 30) + rng.normal(0.0, 0.3, 30)) for _ in range(20)]  # failures
    traces, failed = flat + rising, [False] * 20 + [True] * 20
    features = failure_features(rising[0])
    assert features.shape == (30, 4)
    np.testing.assert_allclose(
        features[:, 1], np.maximum.accumulate(np.log(rising[0]))
    )  # online: prefix only
    model = fit_failure_model(traces, failed)
    assert model == fit_failure_model(traces, failed)  # deterministic
    logits = [failure_logits(model, u) for u in traces]
    level = best_alarm_threshold(logits, failed)
    alarms = [bool((s > level).any()) for s in logits]
    assert sum(a == f for a, f in zip(alarms, failed, strict=True)) >= 38
    # The best level on given peaks: ties broken towards fewer alarms.
    assert (
        best_alarm_threshold([np.array([0.0]), np.array([1.0]), np.array([2.0])], [False, True, True]) == 0.0
    )
    with pytest.raises(ValueError, match="both outcomes"):
        fit_failure_model(flat, [False] * 20)
    with pytest.raises(ValueError, match="unknown failure features"):
        failure_features(flat[0], ("speed",))


def test_calibrate_with_validation_rollouts_stores_a_conformal_stop(trained, demo_root, tmp_path):
    """safari-calibrate's validation rollouts: the stored stop threshold is the conformal order statistic
    of the successful episodes' max u, it survives save/load, and `failure_rule="auto"` stops on it."""
    import copy

    import torch
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_safari import SafariPolicy
    from lerobot_safari.cli.calibrate import CalibrateConfig, calibrate
    from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
    from lerobot_safari.evaluation import rollout_policy
    from tests.conftest import REPO_ID

    folder = tmp_path / "policy"
    bc = copy.deepcopy(trained["policy"])
    bc.config.beta = 0.0  # BC acting: more validation successes from this small fixture policy
    bc.save_pretrained(folder)
    trained["pre"].save_pretrained(folder)
    trained["post"].save_pretrained(folder)
    env_cfg = SafariFetchPickPlaceEnv()  # nominal starts: enough successes to calibrate on
    cfg = CalibrateConfig(
        policy_path=folder, dataset_repo_id=REPO_ID, dataset_root=demo_root, train_episodes=list(range(10)),
        heldout_episodes=[10, 11], env=env_cfg, validation_episodes=30, false_stop_rate=0.2,
    )  # fmt: skip
    summary = calibrate(cfg)
    policy = SafariPolicy.from_pretrained(folder)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(folder))
    assert policy.judge.failure_rule == "conformal" and policy.failure_threshold == pytest.approx(
        summary["conformal_stop_u"]
    )
    # Recomputed from a fresh rollout of the loaded policy on the same validation starts (same planner seed).
    torch.manual_seed(3000)
    results = rollout_policy(policy, pre, post, env_cfg, list(range(3000, 3030)), progress=False)
    solved = [max(r.uncertainty) for r in results if r.success]
    assert len(solved) == summary["validation_successes"] >= 4
    assert summary["conformal_stop_u"] == pytest.approx(conformal_threshold(solved, 0.2))
    # By construction at most floor(0.2 (n + 1)) of those successes exceed it; the factor rule stops more.
    stopped = sum(u > policy.failure_threshold for u in solved)
    assert stopped <= int(0.2 * (len(solved) + 1))
    assert summary["factor_failure_threshold"] != summary["conformal_stop_u"]
    policy.config.failure_rule = "factor"
    assert policy.failure_threshold == pytest.approx(summary["factor_failure_threshold"])
    # A policy without validation rollouts: "auto" is the factor rule, "conformal" says what to run.
    bare = SafariPolicy.from_pretrained(folder)
    bare.conformal_stop_u.fill_(float("nan"))
    assert bare.judge.failure_rule == "factor"
    bare.config.failure_rule = "conformal"
    with pytest.raises(RuntimeError, match="--validation_episodes"):
        _ = bare.failure_threshold


def test_calibrate_validation_seeds_must_avoid_the_test_seeds(tmp_path):
    from lerobot_safari.cli.calibrate import CalibrateConfig
    from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv

    with pytest.raises(ValueError, match="overlaps the reserved test seeds 1000-1999"):
        CalibrateConfig(
            policy_path=tmp_path, env=SafariFetchPickPlaceEnv(), validation_episodes=10, validation_seed=995
        )
    with pytest.raises(ValueError, match="--validation_episodes needs a simulator"):
        CalibrateConfig(policy_path=tmp_path, validation_episodes=10)
