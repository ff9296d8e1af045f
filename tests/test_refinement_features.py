"""The refinement head's mirror features: a reflection has a real return at its mirror image, a
point seen through glass has free space there."""
import numpy as np
import pytest

from model.config import PipelineConfig
from model.prepare import prepare
from model.refinement import MIRROR_COLUMNS, MirrorGeometry, mirror_columns, point_features
from model.unprojection import sorted_point_layers
from tests.conftest import mirror_room

PIPELINE = PipelineConfig(height=64, width=128, normals="gradient", layer_scheme="geometric")


def room_with_a_window_view(seed=0):
    """mirror_room, plus real points behind the wall where its mirror image is empty air (what a
    window shows), labelled 2 here to tell them apart."""
    points, labels = mirror_room(seed=seed, n_box=6000, n_wall=20000)
    rng = np.random.default_rng(seed)
    behind = rng.uniform([12.0, -3.5, -0.5], [14.0, -1.0, 1.5], size=(6000, 3))
    return np.concatenate([points, behind]), np.concatenate([labels, np.full(len(behind), 2, np.uint8)])


@pytest.mark.parametrize("version", sorted(MIRROR_COLUMNS))
def test_a_reflection_finds_a_return_at_its_mirror_image_and_a_view_through_glass_does_not(version):
    points, labels = room_with_a_window_view()
    prepared = prepare(points, PIPELINE, [0])
    layer_map = prepared.layer_map
    layers = sorted_point_layers(layer_map)
    columns = mirror_columns(layer_map, layers, MirrorGeometry.of(prepared, version))
    assert len(columns) == MIRROR_COLUMNS[version]
    has, gap_1m, gap_25cm, free = columns[:4]
    sorted_labels = labels[layer_map.order]
    ghost, window = (sorted_labels == 1) & (has == 1), (sorted_labels == 2) & (has == 1)
    # Both lie behind the wall, so both have a mirror image to look for.
    assert ghost.sum() > 0.8 * (sorted_labels == 1).sum() and window.sum() > 0.8 * (sorted_labels == 2).sum()
    # The ghosts' images are the real box: a return within a few decimetres...
    assert np.median(gap_1m[ghost]) < np.tanh(0.3)
    # ...the window's images are in air the scanner looked through, to the floor or the far wall.
    assert np.median(gap_1m[window]) > np.tanh(1.0)
    assert np.median(free[window]) > 0.3 > np.median(free[ghost])
    assert np.median(gap_25cm[ghost]) < np.median(gap_25cm[window])
    # The wall itself (the first surface) has no image where it faces the scanner; seen at a
    # grazing angle, one coarse pixel spans more than MIRROR_MIN_DEPTH of it.
    facing = (np.abs(points[layer_map.order, 0] - 8.0) < 1e-6) & (np.abs(points[layer_map.order, 1]) < 3.0)
    assert (has[(sorted_labels == 0) & facing] == 0).mean() > 0.9


def test_point_features_append_the_mirror_columns_only_when_asked():
    points, _ = room_with_a_window_view()
    prepared = prepare(points, PIPELINE, [0])
    layer_map = prepared.layer_map
    layers = sorted_point_layers(layer_map, np.arange(0, len(layer_map.order), 7))
    prob = np.random.default_rng(0).random(layer_map.ranges.shape).astype(np.float32)
    plain = point_features(layer_map, layers, prob)
    with_mirror = point_features(layer_map, layers, prob, mirror=MirrorGeometry.of(prepared))
    assert with_mirror.shape == (plain.shape[0], plain.shape[1] + MIRROR_COLUMNS[MirrorGeometry.of(prepared).version])
    np.testing.assert_array_equal(with_mirror[:, :plain.shape[1]], plain)
    assert np.isfinite(with_mirror).all() and (np.abs(with_mirror[:, plain.shape[1]:]) <= 1).all()
