"""Property-based: bad observations and configs end in a clear error or a safe, in-range action — never NaN.

Together these tests generate well over 1000 cases (see each `max_examples`).
"""

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lerobot.utils.constants import OBS_STATE

from lerobot_safari import SafariConfig
from lerobot_safari.record.active import BCHeadActor
from lerobot_safari.record.loop import Actor, Judge

SETTINGS = settings(
    max_examples=250,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
    derandomize=True,
)
STATE_DIM = 28
SPECIAL = st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e30, -1e30, 0.0, 1e4])


@st.composite
def observations(draw):
    """A batch for the preprocessor: mostly plausible, often broken in one of many ways."""
    batch_size = draw(st.integers(0, 6))
    dim = draw(st.sampled_from([STATE_DIM, STATE_DIM, STATE_DIM, STATE_DIM - 1, STATE_DIM + 3]))
    values = draw(
        st.lists(
            st.floats(-5, 5, allow_nan=False, width=32), min_size=batch_size * dim, max_size=batch_size * dim
        )
    )
    state = np.asarray(values, dtype=np.float32).reshape(batch_size, dim)
    for _ in range(draw(st.integers(0, 2))):
        if state.size:
            state.flat[draw(st.integers(0, state.size - 1))] = draw(SPECIAL)
    dtype = draw(st.sampled_from(["float32", "float32", "float64", "int64", "bool"]))
    with np.errstate(invalid="ignore"):
        tensor = torch.from_numpy(state.astype(dtype))
    if draw(st.booleans()) and batch_size == 1:
        tensor = tensor[0]  # unbatched: the preprocessor adds the batch dim
    obs = {} if draw(st.integers(0, 9)) == 0 else {OBS_STATE: tensor}
    if draw(st.booleans()):
        obs["observation.extra"] = torch.zeros(3)  # extra keys are ignored
    if draw(st.booleans()):
        obs["task"] = ["pick"]
    return obs


def assert_clear(error: Exception) -> None:
    message = str(error)
    if message == "ObservationProcessorStep requires an observation in the transition.":
        return  # LeRobot's own refusal of a batch with no observation key at all (before our check runs)
    assert OBS_STATE in message or "action" in message or "state" in message, message
    assert any(w in message for w in ("expected", "must", "NaN", "refusing", "need")), message


def bounds(post):
    step = next(s for s in post.steps if type(s).__name__ == "SafariActionBoundsStep")
    return np.asarray(step.low), np.asarray(step.high)


@pytest.mark.parametrize("beta", [0.0, 0.2])
@SETTINGS
@given(obs=observations())
def test_select_action_is_safe_or_refuses(trained, obs, beta):  # 2 x 250 cases
    policy, pre, post = trained["policy"], trained["pre"], trained["post"]
    policy.config.beta = beta
    try:
        action = post(policy.select_action(pre(dict(obs)))).numpy()
    except (ValueError, FloatingPointError) as e:
        assert_clear(e)
        return
    finally:
        policy.config.beta = 0.2
    low, high = bounds(post)
    assert np.all(np.isfinite(action)) and action.shape[-1] == 4
    assert np.all(action >= low) and np.all(action <= high)


@settings(max_examples=250, deadline=None, derandomize=True)
@given(
    shape=st.lists(st.integers(0, 4), min_size=1, max_size=3).map(tuple),
    dim=st.sampled_from([STATE_DIM, STATE_DIM, 5]),
    special=st.one_of(st.none(), SPECIAL),
    dtype=st.sampled_from([torch.float32, torch.float64, torch.int32]),
)
def test_imagined_uncertainty_is_finite_or_refuses(trained, shape, dim, special, dtype):
    policy = trained["policy"]
    states = torch.randn(*shape, dim)
    if special is not None and states.numel():
        states.view(-1)[0] = special
    try:
        u = policy.imagined_uncertainty(states.to(dtype))
    except ValueError as e:
        assert "SAFARI state" in str(e)
        return
    assert u.shape == shape and not torch.isnan(u).any() and (u >= 0).all()
    if special is None or math.isfinite(special) and abs(special) < 1e6:
        assert torch.isfinite(u).all()  # only absurd states may overflow (to inf, never NaN)


@settings(max_examples=120, deadline=None, derandomize=True)
@given(sizes=st.lists(st.integers(1, 5), min_size=2, max_size=6))
def test_batch_size_changes_between_calls(trained, sizes):
    policy, pre, post = trained["policy"], trained["pre"], trained["post"]
    states = trained["train_states"]
    policy.reset()
    low, high = bounds(post)
    for size in sizes:
        batch = pre({OBS_STATE: pre_raw(trained, states[:size])})
        action = post(policy.select_action(batch)).numpy()
        assert action.shape == (size, 4) and np.all(np.isfinite(action))
        assert np.all(action >= low) and np.all(action <= high)
        assert policy.failure_predicted.shape == (size,) and policy.last_uncertainty.shape == (size,)


def pre_raw(trained, normalized: torch.Tensor) -> torch.Tensor:
    """Un-normalize training states (the fixture keeps them normalized) to feed the preprocessor."""
    step = next(s for s in trained["pre"].steps if type(s).__name__ == "NormalizerProcessorStep")
    stats = step.stats[OBS_STATE]
    return normalized * torch.as_tensor(stats["std"]) + torch.as_tensor(stats["mean"])


@st.composite
def frames(draw):
    """A dataset frame from a robot: numpy arrays as the record loop builds them, sometimes broken."""
    dim = draw(st.sampled_from([STATE_DIM, STATE_DIM, STATE_DIM, 6]))
    state = np.asarray(
        draw(st.lists(st.floats(-3, 3, width=32), min_size=dim, max_size=dim)), dtype=np.float32
    )
    if draw(st.booleans()):
        state[draw(st.integers(0, dim - 1))] = draw(SPECIAL)
    with np.errstate(invalid="ignore"):
        frame = {OBS_STATE: state.astype(draw(st.sampled_from(["float32", "float64", "int16"])))}
    if draw(st.integers(0, 7)) == 0:
        frame = {"observation.images.cam": np.zeros((4, 4, 3), np.uint8)}
    return frame


@settings(max_examples=250, deadline=None, derandomize=True)
@given(frame=frames(), bc_head=st.booleans())
def test_active_loop_actor_and_judge_are_safe_or_refuse(trained, frame, bc_head):
    policy, pre, post = trained["policy"], trained["pre"], trained["post"]
    actor = (BCHeadActor if bc_head else Actor)(policy, pre, post)
    judge = Judge(policy, pre)
    low, high = bounds(post)
    try:
        u = judge.uncertainty(frame)
        action = actor.action(frame)
    except (ValueError, KeyError, FloatingPointError) as e:
        if not isinstance(e, KeyError):  # a frame without the key: policy_batch's KeyError names it
            assert_clear(e)
        assert OBS_STATE in str(e)
        return
    assert not math.isnan(u) and u >= 0
    assert action.shape == (4,) and np.all(np.isfinite(action))
    assert np.all(action >= low) and np.all(action <= high)


@settings(max_examples=250, deadline=None, derandomize=True)
@given(
    field_values=st.fixed_dictionaries(
        {},
        optional={
            "beta": st.one_of(st.floats(-1, 2), st.just(float("nan"))),
            "imagination_horizon": st.integers(-2, 12),
            "plan_horizon": st.integers(-1, 8),
            "planner_samples": st.integers(-1, 300),
            "planner_elites": st.integers(-1, 300),
            "planner_iterations": st.integers(-1, 5),
            "heldout_quantile": st.one_of(st.floats(-0.5, 1.5), st.just(float("nan"))),
            "u_thr": st.one_of(st.floats(-1, 5), st.just(float("nan"))),
            "failure_factor": st.one_of(st.floats(-1, 10), st.just(float("nan"))),
            "dae_noise_std": st.one_of(st.floats(-0.5, 1), st.just(float("nan"))),
            "dae_latent_dim": st.integers(-1, 32),
            "planner": st.sampled_from(["cem", "random_shooting", "mppi", ""]),
            "planner_objective": st.sampled_from(["final", "trajectory", "mean"]),
            "threshold_reference": st.sampled_from(["err_train", "heldout_quantile", "x"]),
            "policy_hidden_dims": st.lists(st.integers(-2, 64), min_size=0, max_size=3),
        },
    )
)
def test_bad_config_values_name_the_field(field_values):
    try:
        SafariConfig(device="cpu", **field_values)
    except ValueError as e:
        assert any(name in str(e) for name in field_values), (field_values, str(e))
        return
    # Accepted: every value must then be in its documented range.
    assert field_values.get("beta", 0) >= 0 and field_values.get("u_thr", 1) > 0  # False for NaN too
    assert 0 <= field_values.get("heldout_quantile", 0.5) <= 1
