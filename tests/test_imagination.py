import torch

from lerobot_safari import SafariPolicy
from lerobot_safari.imagination import (
    denoising_error,
    imagine_policy_rollout,
    imagined_uncertainty,
    imagined_uncertainty_cpu,
)
from tests.helpers import known_answer_policy, state_config


def test_known_answer_uncertainty_is_squared_norm():
    policy = known_answer_policy(dim=2)
    s = torch.tensor([[3.0, 4.0], [0.0, 0.0]])
    # f = 0 so the imagined states stay at s: u = e(s) = |s|^2 for every T.
    torch.testing.assert_close(policy.imagined_uncertainty(s, horizon=0), torch.tensor([25.0, 0.0]))
    torch.testing.assert_close(policy.imagined_uncertainty(s, horizon=5), torch.tensor([25.0, 0.0]))


def test_horizon_zero_is_denoising_error_and_rollout_has_t_plus_one_states():
    policy = SafariPolicy(state_config()).eval()
    m = policy.model
    s = torch.randn(7, 28)
    torch.testing.assert_close(
        imagined_uncertainty(m.policy, m.dynamics, m.dae, s, 0), denoising_error(m.dae, s), rtol=0, atol=0
    )
    assert imagine_policy_rollout(m.policy, m.dynamics, s, 5).shape == (6, 7, 28)


def test_batched_uncertainty_equals_one_state_at_a_time():
    policy = SafariPolicy(state_config()).eval()
    s = torch.randn(16, 28)
    batched = policy.imagined_uncertainty(s)
    single = torch.stack([policy.imagined_uncertainty(x[None])[0] for x in s])
    torch.testing.assert_close(batched, single, rtol=1e-5, atol=1e-5)
    # Extra leading dimensions are batch dimensions too.
    torch.testing.assert_close(policy.imagined_uncertainty(s.view(4, 4, 28)).flatten(), batched)


def test_the_cpu_pass_equals_the_torch_pass_and_follows_weight_changes():
    policy = SafariPolicy(state_config()).eval()
    m = policy.model
    s = torch.randn(4, 3, 28)
    with torch.no_grad():
        expected = imagined_uncertainty(m.policy, m.dynamics, m.dae, s, 5)
        torch.testing.assert_close(imagined_uncertainty_cpu(m.policy, m.dynamics, m.dae, s, 5), expected)
        # An optimizer step (an in-place change) reaches the numpy pass through the acting cache.
        for p in m.dae.parameters():
            p.mul_(1.5)
        changed = imagined_uncertainty(m.policy, m.dynamics, m.dae, s, 5)
        assert not torch.allclose(changed, expected)
        torch.testing.assert_close(imagined_uncertainty_cpu(m.policy, m.dynamics, m.dae, s, 5), changed)
        # A state so far out that the networks overflow reads as inf (fails safe), never NaN.
        far = torch.full((1, 28), 3e38)
        assert imagined_uncertainty_cpu(m.policy, m.dynamics, m.dae, far, 5).item() == float("inf")
