"""model/weight_average.py: the mean of snapshots' weights."""
import pytest
import torch

from model.network import NetworkConfig, VirtualPointNet
from model.weight_average import mean_weights


def test_the_mean_of_two_networks_is_their_element_wise_mean_and_of_copies_the_copy():
    torch.manual_seed(0)
    a = VirtualPointNet(NetworkConfig.preset("cpu")).state_dict()
    b = VirtualPointNet(NetworkConfig.preset("cpu")).state_dict()
    mean = mean_weights([a, b])
    assert list(mean) == list(a)
    assert all(torch.allclose(mean[k], (a[k] + b[k]) / 2, atol=1e-7) for k in a)
    assert any(not torch.equal(mean[k], a[k]) for k in a)
    same = mean_weights([a, a, a])
    assert all(torch.equal(same[k], a[k]) for k in a)
    # The averaged weights load into the network they came from.
    VirtualPointNet(NetworkConfig.preset("cpu")).load_state_dict(mean)


def test_snapshots_of_different_networks_or_integer_buffers_are_refused():
    a = {"w": torch.zeros(3), "b": torch.ones(2)}
    with pytest.raises(ValueError, match="keys differ"):
        mean_weights([a, {"w": torch.zeros(3)}])
    with pytest.raises(ValueError, match="differs in shape"):
        mean_weights([a, {"w": torch.zeros(4), "b": torch.ones(2)}])
    with pytest.raises(ValueError, match="not a float tensor"):
        mean_weights([{"n": torch.tensor([1])}, {"n": torch.tensor([2])}])
    with pytest.raises(ValueError, match="at least one"):
        mean_weights([])
