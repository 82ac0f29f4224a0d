import numpy as np
import pytest

from lerobot_safari.calibration import conformal_threshold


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
