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


def columns_keeping_the_previous_versions(points, version):
    """The map, its sorted layers and the mirror columns of `version`, checked to begin with the
    previous version's columns unchanged (a version only adds columns)."""
    prepared = prepare(points, PIPELINE, [0])
    layer_map = prepared.layer_map
    layers = sorted_point_layers(layer_map)
    columns = mirror_columns(layer_map, layers, MirrorGeometry.of(prepared, version))
    assert len(columns) == MIRROR_COLUMNS[version]
    previous = mirror_columns(layer_map, layers, MirrorGeometry.of(prepared, version - 1))
    np.testing.assert_array_equal(np.stack(columns[:len(previous)]), np.stack(previous))
    return layer_map, layers, columns


def wall_with_a_mirror_and_a_doorway(seed=0):
    """A wall at x = 8 with two holes: a mirror (it gives no return; the ghosts of a box in front
    of it are first returns behind the wall's plane, label 1) and a doorway (real points in the
    room behind it, whose mirror images in the wall's plane are air; label 2)."""
    rng = np.random.default_rng(seed)
    wall = np.column_stack([np.full(40000, 8.0), rng.uniform(-9, 12, 40000), rng.uniform(-1.6, 4, 40000)])
    in_mirror = (wall[:, 1] > 2.5) & (wall[:, 1] < 5.0) & (np.abs(wall[:, 2]) < 1.3)
    in_doorway = (wall[:, 1] > -6.0) & (wall[:, 1] < -3.5) & (wall[:, 2] < 1.5)
    wall = wall[~in_mirror & ~in_doorway]
    floor = np.column_stack([rng.uniform(-10, 8, 8000), rng.uniform(-10, 10, 8000), np.full(8000, -1.6)])
    box = rng.uniform([2.0, 5.0, -1.5], [4.0, 7.0, 1.5], size=(6000, 3))
    # What the scanner sees in the mirror: the image of the box's face towards it (x = 4).
    ghost = np.column_stack([np.full(4000, 12.0), rng.uniform(5.3, 6.7, 4000), rng.uniform(-1.2, 1.2, 4000)])
    beyond = np.column_stack([np.full(4000, 12.0), rng.uniform(-8.0, -5.5, 4000), rng.uniform(-0.5, 1.0, 4000)])
    points = np.concatenate([wall, floor, box, ghost, beyond])
    labels = np.concatenate([np.zeros(len(wall) + len(floor) + len(box)), np.ones(len(ghost)),
                             np.full(len(beyond), 2)]).astype(np.uint8)
    return points, labels


def test_a_mirror_in_a_wall_gives_its_first_return_ghosts_an_image_in_the_walls_plane():
    points, labels = wall_with_a_mirror_and_a_doorway()
    layer_map, layers, columns = columns_keeping_the_previous_versions(points, 3)
    enclosure, has, gap_1m, _, free, _ = columns[5:]
    sorted_labels = labels[layer_map.order]
    depth = layers.range - layer_map.t_min.reshape(-1)[layers.pixel]
    first = depth <= 0.5
    ghost, doorway = first & (sorted_labels == 1), first & (sorted_labels == 2)
    assert ghost.sum() > 0.8 * (sorted_labels == 1).sum() and doorway.sum() > 0.8 * (sorted_labels == 2).sum()
    # Both are holes in the wall, so both are reflected in its plane...
    assert (has[ghost] == 1).mean() > 0.8 and (has[doorway] == 1).mean() > 0.8
    assert np.median(enclosure[ghost]) >= 0.5 and np.median(enclosure[doorway]) >= 0.5
    # ...and only the ghosts find the box there; the doorway's images are air the scanner saw through.
    assert np.median(gap_1m[ghost & (has == 1)]) < np.tanh(0.3)
    assert np.median(gap_1m[doorway & (has == 1)]) > np.tanh(1.0)
    assert np.median(free[doorway & (has == 1)]) > 0.3 > np.median(free[ghost & (has == 1)])
    # The wall and the box in front of it are no holes: no image.
    wall_or_box = (sorted_labels == 0) & (points[layer_map.order, 0] <= 8.0) & (points[layer_map.order, 2] > -1.5)
    assert (has[wall_or_box] == 0).mean() > 0.9


@pytest.mark.parametrize("mirror_version, intensity", [(0, False), (2, False), (2, True)])
def test_network_columns_are_exactly_the_columns_the_network_gives(mirror_version, intensity):
    """The head's evidence dropout swaps these columns: all that changes with the network's
    probabilities and cell features, and nothing the geometry alone gives."""
    from model.intensity import sorted_rank
    from model.refinement import network_columns
    from model.vote import IntensityTables
    points, _ = room_with_a_window_view()
    prepared = prepare(points, PIPELINE, [0])
    layer_map = prepared.layer_map
    layers = sorted_point_layers(layer_map, np.arange(0, len(layer_map.order), 7))
    rng = np.random.default_rng(1)
    mirror = MirrorGeometry.of(prepared, mirror_version) if mirror_version else None
    brightness = None
    if intensity:
        rank = sorted_rank(prepared, rng.random(len(points)).astype(np.float32))
        brightness = IntensityTables.of(prepared, rank)
    cell_shape = (1, *layer_map.ranges.shape[1:], 6)

    def features(seed):
        draw = np.random.default_rng(seed)
        prob = draw.random(layer_map.ranges.shape).astype(np.float32)
        cells = draw.standard_normal(cell_shape).astype(np.float32)
        return point_features(layer_map, layers, prob, cells, mirror=mirror, brightness=brightness)

    first, second = features(2), features(3)
    changed = np.flatnonzero((first != second).any(axis=0))
    np.testing.assert_array_equal(changed, np.sort(network_columns(first.shape[1], mirror_version, intensity)))


def test_swap_evidence_gives_the_share_of_rows_other_rows_network_columns_and_keeps_the_rest():
    import torch
    from model.training import swap_evidence
    feats = torch.arange(20000 * 5, dtype=torch.float32).reshape(20000, 5)
    columns = np.array([1, 3])
    batch = feats[torch.arange(4000)].clone()
    swapped = swap_evidence(batch.clone(), feats, columns, 0.25, np.random.default_rng(0))
    moved = (swapped[:, columns] != batch[:, columns]).any(dim=1)
    assert 0.22 < moved.float().mean().item() < 0.28
    np.testing.assert_array_equal(swapped[:, [0, 2, 4]].numpy(), batch[:, [0, 2, 4]].numpy())
    # A swapped row's two network columns come from one other row, together.
    donor_rows = (swapped[moved][:, 1] - 1) / 5
    np.testing.assert_array_equal(((swapped[moved][:, 3] - 3) / 5).numpy(), donor_rows.numpy())
    assert torch.equal(swap_evidence(batch.clone(), feats, columns, 0.0, np.random.default_rng(0)), batch)


@pytest.mark.parametrize("mirror_version", [0, 3])
def test_intensity_columns_are_exactly_the_block_an_intensity_head_reads_more(mirror_version):
    """The head's intensity dropout swaps these columns, one donor row for the whole block: taken
    out, the rest is what a head without intensity reads; and what changes with the scan's
    intensity lies within them."""
    from model.intensity import sorted_rank
    from model.refinement import HEAD_INTENSITY_FEATURES, intensity_columns
    from model.vote import IntensityTables
    points, _ = room_with_a_window_view()
    prepared = prepare(points, PIPELINE, [0])
    layer_map = prepared.layer_map
    layers = sorted_point_layers(layer_map, np.arange(0, len(layer_map.order), 7))
    mirror = MirrorGeometry.of(prepared, mirror_version) if mirror_version else None
    draw = np.random.default_rng(2)
    prob = draw.random(layer_map.ranges.shape).astype(np.float32)
    cells = draw.standard_normal((1, *layer_map.ranges.shape[1:], 6)).astype(np.float32)

    def features(seed):
        brightness = None
        if seed is not None:
            rank = sorted_rank(prepared, np.random.default_rng(seed).random(len(points)).astype(np.float32))
            brightness = IntensityTables.of(prepared, rank)
        return point_features(layer_map, layers, prob, cells, mirror=mirror, brightness=brightness)

    first, second, without = features(3), features(4), features(None)
    columns = intensity_columns(mirror_version)
    assert len(columns) == HEAD_INTENSITY_FEATURES
    np.testing.assert_array_equal(np.delete(first, columns, axis=1), without)
    changed = np.flatnonzero((first != second).any(axis=0))
    assert len(changed) >= 3 and np.isin(changed, columns).all()


def mirror_room_and_a_pole_before_a_far_wall(seed=0):
    """mirror_room (its ghosts label 1) and, behind the scanner, a thin pole 6 m out before a wall
    at 20 m: the wall's points in the pole's pixels lie behind their pixel's first surface, like a
    ghost, but are what the pixels beside the pole see first (label 2; the pole is label 3)."""
    points, labels = mirror_room(seed=seed, n_box=6000, n_wall=20000)
    rng = np.random.default_rng(seed)
    far_wall = np.column_stack([np.full(20000, -20.0), rng.uniform(-10, 10, 20000), rng.uniform(-1.6, 4, 20000)])
    angle, height = rng.uniform(0, 2 * np.pi, 3000), rng.uniform(-1.6, 3, 3000)
    pole = np.column_stack([-6 + 0.1 * np.cos(angle), 0.1 * np.sin(angle), height])
    pole = pole[pole[:, 0] > -6]   # the half facing the scanner
    return (np.concatenate([points, far_wall, pole]),
            np.concatenate([labels, np.full(len(far_wall), 2), np.full(len(pole), 3)]).astype(np.uint8))


def test_a_surface_seen_past_a_pole_lies_in_its_neighbours_plane_and_a_ghost_in_none():
    points, labels = mirror_room_and_a_pole_before_a_far_wall()
    layer_map, layers, columns = columns_keeping_the_previous_versions(points, 4)
    near, wide = columns[11:]
    sorted_labels = labels[layer_map.order]
    behind = layers.range - layer_map.t_min.reshape(-1)[layers.pixel] > 0.5
    past_the_pole, ghost = behind & (sorted_labels == 2), behind & (sorted_labels == 1)
    assert past_the_pole.sum() > 500 and ghost.sum() > 0.8 * (sorted_labels == 1).sum()
    # The far wall behind the pole is what the pixels beside it see first: in their plane.
    assert np.mean(near[past_the_pole] < np.tanh(0.1 / 0.5)) > 0.9
    # The ghosts lie behind the mirror wall, which is all their neighbours see: in no plane near,
    # and farther out (three pixels) mostly in none either.
    assert np.median(near[ghost]) > np.tanh(1.0 / 0.5) and np.median(wide[ghost]) > np.tanh(1.0 / 0.5)
    # Wider never finds a farther plane than nearer; first returns lie in their own pixel's plane.
    assert (wide <= near).all()
    assert (near[~behind] == 0).all() and (wide[~behind] == 0).all()
