import torch

from lerobot_safari.networks import mlp


def test_acting_path_equals_the_layer_by_layer_pass_and_follows_weight_changes():
    torch.manual_seed(0)
    net = mlp(6, [16, 16], 3)
    x = torch.randn(4, 5, 6)  # any leading dimensions
    with torch.enable_grad():
        reference = net(x)  # the plain nn.Sequential pass (gradients on)
    with torch.no_grad():
        torch.testing.assert_close(net(x), reference.detach())
    with torch.inference_mode():
        torch.testing.assert_close(net(x), reference.detach())
        assert net(x[0, 0]).shape == (3,)
    # An optimizer step changes the weights in place: the cached acting weights follow.
    optimizer = torch.optim.SGD(net.parameters(), lr=0.5)
    net(x).pow(2).sum().backward()
    optimizer.step()
    with torch.enable_grad():
        after = net(x).detach()
    assert not torch.allclose(after, reference.detach())
    with torch.no_grad():
        torch.testing.assert_close(net(x), after)
    # So does load_state_dict (and the state-dict keys are nn.Sequential's).
    other = mlp(6, [16, 16], 3)
    assert list(other.state_dict()) == list(torch.nn.Sequential(*net).state_dict())
    with torch.no_grad():
        other(x)  # builds its cache
        other.load_state_dict(net.state_dict())
        torch.testing.assert_close(other(x), after)
    # And so do .to() and a deep copy.
    with torch.no_grad():
        torch.testing.assert_close(other.double()(x.double()), after.double(), rtol=1e-5, atol=1e-5)
        import copy

        clone = copy.deepcopy(net)
        clone[0].weight.zero_()
        assert not torch.allclose(clone(x), net(x))


def test_dynamics_ensemble_predicts_with_its_first_member_and_measures_disagreement():
    from lerobot_safari.networks import SafariDynamicsNet

    torch.manual_seed(0)
    single = SafariDynamicsNet(3, 2, [8])
    assert not any(
        ".peers." in k or k.startswith("peers") for k in single.state_dict()
    )  # old checkpoints load
    ensemble = SafariDynamicsNet(3, 2, [8], ensemble_size=3)
    s, a = torch.randn(4, 3), torch.randn(4, 2)
    deltas = ensemble.member_deltas(s, a)
    assert deltas.shape == (3, 4, 3)
    torch.testing.assert_close(deltas[0], ensemble(s, a))
    nxt, disagreement = ensemble.step_with_disagreement(s, a)
    torch.testing.assert_close(nxt, ensemble.step(s, a))
    torch.testing.assert_close(disagreement, deltas.var(dim=0, unbiased=False).sum(-1))
    assert disagreement.shape == (4,) and bool((disagreement > 0).all())  # own initializations differ
    with torch.no_grad():
        for peer in ensemble.peers:
            peer.load_state_dict(
                {k: v for k, v in ensemble.state_dict().items() if not k.startswith("peers")}
            )
    assert float(ensemble.step_with_disagreement(s, a)[1].detach().abs().max()) == 0.0  # members that agree
