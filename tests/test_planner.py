import pytest
import torch

from lerobot_safari.planner import plan_cost, plan_familiar_actions, shift_plan
from tests.helpers import known_answer_policy


@pytest.mark.parametrize("planner", ["cem", "random_shooting", "gradient"])
@pytest.mark.parametrize("objective", ["final", "trajectory"])
def test_planner_moves_toward_the_familiar_state(planner, objective):
    extra = {"planner_iterations": 30, "planner_action_clip": 4.0} if planner == "gradient" else {}
    policy = known_answer_policy(
        dim=2, planner=planner, planner_objective=objective, planner_samples=256, **extra
    )
    m, settings = policy.model, policy.config
    state = torch.tensor([[3.0, -2.0], [-1.5, 1.0]])  # (B=2, 2); the familiar state is the origin
    plan, _ = plan_familiar_actions(m.policy, m.dynamics, m.dae, state, None, settings)  # (B, H, 2)
    zero = torch.zeros_like(plan)
    cost = plan_cost(m.policy, m.dynamics, m.dae, state, plan[None], settings)[0]
    cost_zero = plan_cost(m.policy, m.dynamics, m.dae, state, zero[None], settings)[0]
    assert torch.all(cost < 0.5 * cost_zero)
    if objective == "final":
        # Only where the plan ends counts: it ends (near) the origin, whatever its first action.
        assert torch.all((state + plan.sum(1)).norm(dim=-1) < 0.5 * state.norm(dim=-1))
    else:
        # Every planned state counts: the first action already points toward the origin.
        assert torch.all((plan[:, 0] * -state).sum(-1) > 0)


def test_select_action_adds_beta_times_first_planned_action():
    policy = known_answer_policy(dim=2, beta=0.5, planner_objective="trajectory")
    state = torch.tensor([[3.0, -2.0]])
    action = policy.select_action({"observation.state": state})
    # f(s) = 0, so the action is beta * a_p0 and points toward the origin.
    assert (action * -state).sum() > 0
    policy.config.beta = 0.0
    policy.reset()
    torch.testing.assert_close(policy.select_action({"observation.state": state}), torch.zeros(1, 2))


def test_warm_start_is_the_shifted_plan_and_is_kept():
    plan = torch.arange(6.0).view(1, 3, 2)
    torch.testing.assert_close(shift_plan(plan), torch.tensor([[[2.0, 3.0], [4.0, 5.0], [4.0, 5.0]]]))
    policy = known_answer_policy(
        dim=2, planner_samples=2, planner_elites=2, planner_iterations=1, planner_init_std=1e-6
    )
    m, settings = policy.model, policy.config
    state = torch.tensor([[1.0, 1.0]])
    warm = torch.full((1, settings.plan_horizon, 2), -0.2)
    # Near-zero sampling spread: the result is the warm start itself (candidate 0), not a fresh start.
    out, _ = plan_familiar_actions(m.policy, m.dynamics, m.dae, state, warm, settings)
    torch.testing.assert_close(out, warm, rtol=0, atol=1e-4)


def test_residual_mode_scores_the_states_the_hybrid_robot_visits(trained):
    import copy

    from lerobot_safari.imagination import denoising_error

    policy = trained["policy"]
    cfg = copy.deepcopy(policy.config)
    cfg.planner_mode, cfg.planner_objective, cfg.beta = "residual", "trajectory", 0.3
    m = policy.model
    state = trained["train_states"][:3]  # (B, D)
    deltas = torch.randn(4, 3, cfg.plan_horizon, cfg.action_dim)  # (N, B, H, A)
    cost = plan_cost(m.policy, m.dynamics, m.dae, state, deltas, cfg)  # (N, B)
    # By hand: the hybrid action at each imagined state, f(s_k) + beta * delta_k, through the dynamics.
    s, errors = state.expand(4, -1, -1), []
    for k in range(cfg.plan_horizon):
        s = m.dynamics.step(s, m.policy(s) + cfg.beta * deltas[:, :, k])
        errors.append(denoising_error(m.dae, s))
    torch.testing.assert_close(cost, torch.stack(errors).mean(0))
    cfg.planner_mode = "paper"  # the literal reading rolls the dynamics on the candidates alone
    assert not torch.allclose(plan_cost(m.policy, m.dynamics, m.dae, state, deltas, cfg), cost)


@pytest.mark.parametrize("planner", ["cem", "gradient"])
def test_residual_planner_moves_toward_the_familiar_state(planner):
    policy = known_answer_policy(
        dim=2, planner=planner, planner_mode="residual", planner_objective="trajectory", beta=0.5,
        planner_samples=256, planner_iterations=30 if planner == "gradient" else 3,
    )  # fmt: skip
    state = torch.tensor([[1.0, -0.5], [-0.6, 0.8]])
    m = policy.model
    plan, _ = plan_familiar_actions(m.policy, m.dynamics, m.dae, state, None, policy.config)
    cost = plan_cost(m.policy, m.dynamics, m.dae, state, plan[None], policy.config)[0]
    cost_zero = plan_cost(m.policy, m.dynamics, m.dae, state, torch.zeros_like(plan)[None], policy.config)[0]
    assert torch.all(cost < 0.5 * cost_zero)
    assert torch.all((plan[:, 0] * -state).sum(-1) > 0)  # the executed residual points toward the origin


def test_gradient_planner_leaves_the_networks_without_gradients():
    policy = known_answer_policy(dim=2, planner="gradient", beta=0.5)
    policy.select_action({"observation.state": torch.tensor([[1.0, 1.0]])})
    assert all(p.grad is None for p in policy.parameters())


@pytest.mark.parametrize("iterations", [1, 3])
def test_the_plan_computes_u_of_the_current_state_in_its_own_pass(trained, iterations):
    """The zero residual's planned states are the policy's imagined rollout: the hybrid's u(s_t) (what the
    query and failure thresholds see) equals the separate rollout's, without paying for that rollout."""
    import copy

    from lerobot_safari.planner import plan_gives_uncertainty

    policy = copy.deepcopy(trained["policy"])
    policy.config.planner_iterations = iterations
    assert plan_gives_uncertainty(policy.config)  # the default configuration
    m, state = policy.model, trained["train_states"][:5]
    plan, u = plan_familiar_actions(m.policy, m.dynamics, m.dae, state, None, policy.config)
    expected = policy.imagined_uncertainty({"observation.state": state})
    torch.testing.assert_close(u, expected, rtol=1e-5, atol=1e-6)
    policy.select_action({"observation.state": state})
    torch.testing.assert_close(policy.last_uncertainty, expected, rtol=1e-5, atol=1e-6)
    # Where the plan's rollouts are not u's (another horizon, the paper's planner), u has its own pass.
    policy.config.plan_horizon = policy.config.imagination_horizon + 1
    assert not plan_gives_uncertainty(policy.config)
    assert plan_familiar_actions(m.policy, m.dynamics, m.dae, state, None, policy.config)[1] is None
    policy.reset()
    policy.select_action({"observation.state": state})
    torch.testing.assert_close(policy.last_uncertainty, expected, rtol=1e-5, atol=1e-6)


def test_plan_reuses_the_callers_policy_action(trained):
    """Passing f(s_t) in (as select_action does) plans exactly as computing it inside; a different f(s_t)
    changes the plan, so the argument is really used."""
    policy = trained["policy"]
    m, state, cfg = policy.model, trained["train_states"][:4], policy.config
    assert cfg.planner_mode == "residual"
    with torch.no_grad():
        action = m.policy(state)
    torch.manual_seed(0)
    inside, u_inside = plan_familiar_actions(m.policy, m.dynamics, m.dae, state, None, cfg)
    torch.manual_seed(0)
    given, u_given = plan_familiar_actions(
        m.policy, m.dynamics, m.dae, state, None, cfg, policy_action=action
    )
    torch.testing.assert_close(given, inside)
    torch.testing.assert_close(u_given, u_inside)
    torch.manual_seed(0)
    other, _ = plan_familiar_actions(
        m.policy, m.dynamics, m.dae, state, None, cfg, policy_action=action + 1.0
    )
    assert not torch.allclose(other, inside)


@torch.no_grad()
def test_pessimism_keeps_the_plan_where_the_ensemble_agrees():
    """Known answer: member 1 predicts s' = s + a, a peer s' = s + 2a, so they disagree by |a|^2 / 4 and
    agree only on small actions. Pessimism must shrink the plan's actions; without it the plan is unchanged
    by the peer (the first member alone predicts)."""
    settings = {"planner_samples": 256, "planner_iterations": 5, "planner_objective": "trajectory"}
    settings["dynamics_ensemble_size"] = 2
    policy = known_answer_policy(dim=2, **settings)
    dynamics = policy.model.dynamics
    peer = dynamics.peers[0]
    peer.load_state_dict(dynamics.net.state_dict(prefix="net."), strict=True)
    peer.net[-1].weight.mul_(2.0)  # delta = 2a
    state = torch.tensor([[3.0, -2.0], [-1.5, 1.0]])
    m = policy.model

    def plan(pessimism):
        policy.config.planner_pessimism = pessimism
        torch.manual_seed(0)
        return plan_familiar_actions(m.policy, m.dynamics, m.dae, state, None, policy.config)[0]

    bold, careful = plan(0.0), plan(50.0)
    assert bool((careful.norm(dim=-1).mean(-1) < 0.5 * bold.norm(dim=-1).mean(-1)).all())
    policy.config.planner_pessimism = 50.0
    cost = plan_cost(m.policy, m.dynamics, m.dae, state, torch.stack([bold, careful]), policy.config)
    assert bool((cost[1] < cost[0]).all())  # the careful plan is the better one under the pessimistic cost


@torch.no_grad()
def test_action_familiarity_keeps_the_plan_near_familiar_actions():
    """Known answer: a state-action autoencoder that reconstructs the state and nothing of the action, so its
    error on (s, a) is |a|^2 (only the action is unfamiliar): weighting it must shrink the planned actions, and
    the penalized cost must prefer the careful plan."""

    class ActionUnfamiliar(torch.nn.Module):
        def forward(self, pair):
            return torch.cat([pair[..., :2], torch.zeros_like(pair[..., 2:])], dim=-1)

    settings = {"planner_samples": 256, "planner_iterations": 5, "planner_objective": "trajectory"}
    policy = known_answer_policy(dim=2, state_action_dae=True, **settings)
    policy.model.pair_dae = ActionUnfamiliar()
    m, state = policy.model, torch.tensor([[3.0, -2.0], [-1.5, 1.0]])

    def plan(weight):
        policy.config.planner_action_familiarity = weight
        torch.manual_seed(0)
        return plan_familiar_actions(
            m.policy, m.dynamics, m.dae, state, None, policy.config, pair_dae=m.pair_dae
        )[0]

    bold, careful = plan(0.0), plan(20.0)
    assert bool((careful.norm(dim=-1).mean(-1) < 0.5 * bold.norm(dim=-1).mean(-1)).all())
    cost = plan_cost(
        m.policy, m.dynamics, m.dae, state, torch.stack([bold, careful]), policy.config, m.pair_dae
    )
    assert bool((cost[1] < cost[0]).all())
    with pytest.raises(ValueError, match="state_action_dae"):  # the weight without the network: a clear error
        plan_cost(m.policy, m.dynamics, m.dae, state, bold[None], policy.config)
