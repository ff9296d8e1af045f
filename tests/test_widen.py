"""Widening a trained network: the wider one starts computing what the trained one computes."""
import pytest
import torch

from model.config import PipelineConfig
from model.network import NetworkConfig, VirtualPointNet
from model.prepare import batch_csr, prepare
from model.widen import widen_network, widened_config
from tests.conftest import mirror_room


def _inputs(config: NetworkConfig):
    points, _ = mirror_room()
    prepared = prepare(points, PipelineConfig(height=32, width=64, normals="gradient"), config.path_levels)
    return torch.from_numpy(prepared.features)[None], [batch_csr([k]) for k in prepared.keys]


def _trained_like(config: NetworkConfig) -> VirtualPointNet:
    """A network whose every parameter is off its initial value, as after training (fresh LayerNorms
    are all ones and zeros, which would hide a wrong copy of them)."""
    torch.manual_seed(1)
    network = VirtualPointNet(config).eval()
    with torch.no_grad():
        for parameter in network.parameters():
            parameter.add_(0.3 * torch.randn_like(parameter))
    return network


CONFIGS = {
    "cpu preset": NetworkConfig.preset("cpu", channels=(4, 6, 8, 6, 4)),
    "two attention heads, full resolution": NetworkConfig(channels=(4, 8, 4), gpsa_heads=2, layer_group=2),
    "window attention": NetworkConfig(channels=(4, 6, 4), attention="hv_window", layer_group=4, window=4),
    "no spatial attention": NetworkConfig(channels=(4, 6, 4), attention="none", layer_group=4, stem_stride=2),
}


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("factor", [2, 3])
def test_a_widened_network_gives_the_same_logits(name, factor):
    network = _trained_like(CONFIGS[name])
    features, paths = _inputs(network.config)
    wide = widen_network(network, factor=factor, noise=0.0)
    with torch.no_grad():
        logits, tokens = network(features, paths, return_features=True)
        wide_logits, wide_tokens = wide(features, paths, return_features=True)
    assert wide.config.channels == tuple(factor * c for c in network.config.channels)
    assert sum(p.numel() for p in wide.parameters()) > 2 * sum(p.numel() for p in network.parameters())
    torch.testing.assert_close(wide_logits, logits, rtol=1e-4, atol=1e-4)
    # The head reads the last tokens: they are the old ones, copied.
    torch.testing.assert_close(wide_tokens, tokens.repeat(1, 1, 1, 1, factor), rtol=1e-4, atol=1e-4)


def test_noise_breaks_the_copies_apart_but_keeps_the_function_close():
    network = _trained_like(CONFIGS["cpu preset"])
    features, paths = _inputs(network.config)
    wide = widen_network(network, noise=0.01, seed=3)
    with torch.no_grad():
        logits = network(features, paths)
        wide_logits = wide(features, paths)
    copies = wide.blocks[0].leff.up.weight
    half = copies.shape[0] // 2
    assert not torch.equal(copies[:half], copies[half:])
    difference = (wide_logits - logits).abs()
    assert difference.max() > 0
    assert difference.mean() < 0.05 * logits.abs().mean()
    # Seeded: the same seed gives the same network.
    again = widen_network(network, noise=0.01, seed=3)
    assert all(torch.equal(a, b) for a, b in zip(wide.state_dict().values(), again.state_dict().values()))


def test_copied_channels_train_apart_once_noise_is_added():
    network = _trained_like(CONFIGS["cpu preset"])
    features, paths = _inputs(network.config)
    wide = widen_network(network, noise=0.01).train()
    wide(features, paths).square().mean().backward()
    grad = wide.blocks[0].leff.up.weight.grad
    half = grad.shape[0] // 2
    assert not torch.allclose(grad[:half], grad[half:])


def test_a_factor_below_two_or_channels_that_do_not_split_into_heads_are_refused():
    with pytest.raises(ValueError, match="factor must be 2 or more"):
        widened_config(NetworkConfig.preset("cpu"), 1)
    with pytest.raises(ValueError, match="do not split into 2 attention heads"):
        widened_config(NetworkConfig(channels=(3, 6, 3), gpsa_heads=2), 2)


def test_widen_model_writes_a_file_with_the_wide_network_and_no_heads(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from model.checkpoint import DEFAULT_MODEL, load_bundle

    root = Path(__file__).resolve().parents[1]
    result = subprocess.run([sys.executable, "scripts/widen_model.py", str(DEFAULT_MODEL), "-o", str(tmp_path / "wide.pt"),
                             "--factor", "2", "--noise", "0", "--name", "wide"],
                            cwd=root, env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    original, wide = load_bundle(DEFAULT_MODEL), load_bundle(tmp_path / "wide.pt")
    assert wide.name == "wide" and wide.network.config.channels == tuple(2 * c for c in original.network.config.channels)
    # The heads read the narrow network's tokens: none is carried over, and the file says how it unprojects.
    assert wide.refinement is None and wide.vote is None and wide.vote_intensity is None
    assert "refined" not in wide.available_rules() and "voted" not in wide.available_rules()
    assert (wide.pipeline.unprojection, wide.pipeline.threshold) == ("nearest_sampled", 0.5)
    assert wide.pipeline.elevation_band_deg == original.pipeline.elevation_band_deg
    assert wide.metadata["widened_from"]["sha256"] == original.sha256
    features, paths = _inputs(original.network.config)
    with torch.no_grad():
        torch.testing.assert_close(wide.network(features, paths), original.network(features, paths), rtol=1e-4, atol=1e-4)
