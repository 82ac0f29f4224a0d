import pytest

from lerobot_safari.envs.configs import TEST_SEED_START, SafariFetchPickPlaceEnv
from lerobot_safari.evaluation import failure_prediction_scores, rollout_policy
from lerobot_safari.modeling_safari import SafariPolicy
from tests.helpers import state_config


def test_rollout_stops_at_predicted_failure(trained):
    policy, pre, post = trained["policy"], trained["pre"], trained["post"]
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    seeds = list(range(TEST_SEED_START, TEST_SEED_START + 6))
    policy.config.beta = 0.0  # deterministic acting (the planner samples), so both runs see the same states
    try:
        free = rollout_policy(policy, pre, post, env_cfg, seeds, progress=False)
        stopped = rollout_policy(policy, pre, post, env_cfg, seeds, stop_on_failure=True, progress=False)
    finally:
        policy.config.beta = 0.2
    assert any(r.failure_step is not None for r in free)
    for a, b in zip(free, stopped, strict=True):
        assert a.failure_step == b.failure_step  # same seeds, same networks: same first warning
        if b.failure_step is not None:
            assert b.stopped and not b.success and b.length == b.failure_step
            assert len(b.uncertainty) == b.failure_step + 1
        else:
            assert not b.stopped and b.uncertainty == a.uncertainty
    scores = failure_prediction_scores(free)
    assert scores["predicted_failures"] == sum(r.failure_step is not None for r in free)


def test_stop_on_failure_needs_calibration(trained):
    policy = SafariPolicy(state_config())
    with pytest.raises(RuntimeError, match="not calibrated"):
        rollout_policy(
            policy, trained["pre"], trained["post"], SafariFetchPickPlaceEnv(), [0], stop_on_failure=True
        )
