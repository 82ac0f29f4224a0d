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
