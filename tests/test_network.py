"""The network's shapes, the locality of ray-path attention inside it, and the masked loss."""
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from model.loss import masked_bce
from model.network import NetworkConfig, RayPathAttention, VirtualPointNet, _circular_conv
from model.prepare import batch_csr, prepare
from model.config import PipelineConfig
from model.ray_paths import PathKeys
from tests.conftest import mirror_room


def test_both_presets_map_features_to_one_logit_per_cell():
    points, _ = mirror_room()
    for preset in ("cpu", "paper"):
        config = NetworkConfig.preset(preset)
        pipeline = PipelineConfig(height=64, width=128, normals="gradient")
        prepared = prepare(points, pipeline, config.path_levels)
        network = VirtualPointNet(config).eval()
        with torch.no_grad():
            logits = network(torch.from_numpy(prepared.features)[None], [batch_csr([k]) for k in prepared.keys])
        assert logits.shape == (1, 32, 64, 128)
        assert torch.isfinite(logits).all()
    assert NetworkConfig.preset("paper").channels == (32, 64, 128, 256, 512, 256, 128, 64, 32)


def test_ray_path_attention_reads_only_the_keys():
    torch.manual_seed(0)
    h, w, c = 4, 8, 6
    keys = PathKeys(row=np.array([5, 5, 5]), col=np.array([5, 6, 17]), height=h, width=w)
    attention = RayPathAttention(c)
    x = torch.randn(1, 3, h, w, c)
    csr = batch_csr([keys])
    base = attention(x, csr)
    outside = x.clone()
    outside[0, :, 2, 7] += 5.0  # pixel 23: not a key of pixel 5
    inside = x.clone()
    inside[0, :, 2, 1] += 5.0   # pixel 17: a key of pixel 5
    flat = lambda t: t[0].reshape(3, h * w, c)  # noqa: E731
    assert torch.allclose(flat(attention(outside, csr))[:, 5], flat(base)[:, 5])
    assert not torch.allclose(flat(attention(inside, csr))[:, 5], flat(base)[:, 5])
    # A pixel with no path gets no attention output at all (only the projection's bias).
    assert torch.allclose(flat(base)[:, 0], attention.proj.bias.expand(3, c))


def test_masked_bce_ignores_invalid_cells():
    logits = torch.randn(1, 2, 3, 3)
    labels = torch.randint(0, 2, (1, 2, 3, 3)).float()
    valid = torch.zeros(1, 2, 3, 3, dtype=torch.bool)
    valid[0, 0, 1, 1] = valid[0, 1, 2, 0] = True
    changed = logits.clone()
    changed[~valid] = 100.0
    assert torch.allclose(masked_bce(logits, labels, valid), masked_bce(changed, labels, valid))
    weighted = masked_bce(logits, torch.ones_like(labels), valid, pos_weight=3.0)
    assert torch.allclose(weighted, 3.0 * masked_bce(logits, torch.ones_like(labels), valid))


def test_a_training_step_reaches_every_parameter():
    points, labels = mirror_room()
    config = NetworkConfig.preset("cpu")
    prepared = prepare(points, PipelineConfig(height=64, width=128, normals="gradient"), config.path_levels)
    network = VirtualPointNet(config)
    from model.unprojection import cell_labels_from_points
    cells = torch.from_numpy(cell_labels_from_points(prepared.layer_map, labels))[None]
    valid = torch.from_numpy(prepared.layer_map.valid)[None]
    loss = masked_bce(network(torch.from_numpy(prepared.features)[None],
                              [batch_csr([k]) for k in prepared.keys]), cells, valid)
    loss.backward()
    missing = [name for name, p in network.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert not missing, missing


@pytest.mark.parametrize("kind", ["depthwise 3x3", "strided 4x4"])
def test_channels_last_circular_conv_is_the_padded_conv(kind):
    """The convs run on channels-last images padded in that layout; the result must be the conv of
    the (N, C, H, W) image padded circularly in width and with zeros in height, values and grads."""
    torch.manual_seed(0)
    conv = nn.Conv2d(6, 6, 3, groups=6) if kind == "depthwise 3x3" else nn.Conv2d(6, 10, 4, stride=2)
    images = torch.randn(3, 8, 16, 6, requires_grad=True)          # (N, H, W, C)
    reference = F.pad(F.pad(images.permute(0, 3, 1, 2), (1, 1, 0, 0), mode="circular"), (0, 0, 1, 1))
    expected = conv(reference).permute(0, 2, 3, 1)
    got = _circular_conv(conv, images, 1)
    assert got.shape == expected.shape
    torch.testing.assert_close(got, expected)
    weights = torch.randn_like(expected)
    grad_got, = torch.autograd.grad((got * weights).sum(), images)
    grad_expected, = torch.autograd.grad((expected * weights).sum(), images)
    torch.testing.assert_close(grad_got, grad_expected)
    # The azimuth wraps: the first column's output reads the last input column.
    assert not torch.allclose(got[:, :, 0], conv(F.pad(images.permute(0, 3, 1, 2), (1, 1, 1, 1)))[:, :, :, 0].permute(0, 2, 1))
