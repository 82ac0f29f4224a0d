"""Hand-built SAFARI networks with known behaviour, for tests with a known answer."""

import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_safari import SafariConfig, SafariPolicy


def state_config(state_dim: int = 28, action_dim: int = 4, **kwargs) -> SafariConfig:
    return SafariConfig(
        device="cpu",
        input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (state_dim,))},
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (action_dim,))},
        **kwargs,
    )


# The paper's wide planner (unit sampling std, clip 2): the known-answer tests need room to reach the origin.
WIDE_PLANNER = {  # = configuration_safari.PAPER_PLANNER, spelled out: the tests pin it
    "planner_mode": "paper", "planner_objective": "final", "planner_init_std": 1.0, "planner_min_std": 0.05,
    "planner_action_clip": 2.0,
}  # fmt: skip


@torch.no_grad()
def known_answer_policy(dim: int = 2, **kwargs) -> SafariPolicy:
    """f(s) = 0, d(s, a) = a (so s' = s + a) and g(s) = 0 (so e(s) = |s|^2): the most familiar state is
    the origin, and a plan that minimizes uncertainty must move there. Planner settings: the paper's wide
    ones unless overridden."""
    cfg = state_config(dim, dim, dynamics_hidden_dims=[2 * dim, 2 * dim], **{**WIDE_PLANNER, **kwargs})
    policy = SafariPolicy(cfg)
    for p in policy.model.policy.net[-1].parameters():
        p.zero_()
    l1, l2, l3 = (m for m in policy.model.dynamics.net if isinstance(m, torch.nn.Linear))
    eye = torch.eye(dim)
    zeros = torch.zeros(dim, dim)
    l1.weight.copy_(
        torch.cat([torch.cat([zeros, eye], 1), torch.cat([zeros, -eye], 1)])
    )  # [relu(a), relu(-a)]
    l2.weight.copy_(torch.eye(2 * dim))
    l3.weight.copy_(torch.cat([eye, -eye], 1))  # relu(a) - relu(-a) = a
    for layer in (l1, l2, l3):
        layer.bias.zero_()
    for p in policy.model.dae.decoder[-1].parameters():
        p.zero_()
    return policy.eval()
