"""Eq. 1 and Eq. 2: hand-computed pixels, the Layer-Wise Nearest Point Map against a brute force."""
import numpy as np
import pytest

from model.errors import ScanInputError
from model.projection import erp_pixels, interval_map, layerwise_nearest_map, project, stable_argsort_pixels

H, W = 256, 512


def test_points_on_the_axes_and_poles():
    points = np.array([
        [1.0, 0.0, 0.0],    # theta 0       -> u = W/2, phi 0 -> v = H/2
        [0.0, 1.0, 0.0],    # theta pi/2    -> u = 3W/4
        [0.0, -1.0, 0.0],   # theta -pi/2   -> u = W/4
        [-1.0, 0.0, 0.0],   # theta pi      -> u = W, clipped to W-1
        [-1.0, -1e-12, 0.0],  # theta just above -pi -> u = 0
        [0.0, 0.0, 2.0],    # zenith        -> v = 0
        [0.0, 0.0, -3.0],   # nadir         -> v = H, clipped to H-1
    ])
    u, v = erp_pixels(points, H, W)
    assert u.tolist() == [W // 2, 3 * W // 4, W // 4, W - 1, 0, W // 2, W // 2]
    assert v.tolist() == [H // 2, H // 2, H // 2, H // 2, H // 2, 0, H - 1]


def test_atan2_separates_opposite_directions():
    # arctan(y/x) would put (1, 1) and (-1, -1) in the same column; atan2 does not.
    u, _ = erp_pixels(np.array([[1.0, 1.0, 0.0], [-1.0, -1.0, 0.0]]), H, W)
    assert u[0] != u[1]
    assert abs(int(u[0]) - int(u[1])) == W // 2


def test_zero_range_points_are_dropped_and_counted():
    projection = project(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), H, W)
    assert projection.dropped == 2
    assert projection.kept.tolist() == [False, True, False]
    assert projection.u[0] == -1


@pytest.mark.parametrize("bad, message", [
    (np.array([[0.0, np.nan, 1.0]]), "NaN"),
    (np.array([[np.inf, 0.0, 1.0]]), "NaN or infinite"),
    (np.zeros((4, 2)), "N x 3"),
    (np.zeros(3), "N x 3"),
])
def test_bad_coordinates_are_clear_errors(bad, message):
    with pytest.raises(ScanInputError, match=message):
        layerwise_nearest_map(bad, H, W)


def test_constructed_pixel_with_real_at_12_and_virtual_at_27():
    direction = np.array([0.6, 0.0, 0.8])
    points = np.stack([12.0 * direction, 27.0 * direction])
    m = layerwise_nearest_map(points, H, W)
    u, v = erp_pixels(points[:1], H, W)
    column = m.index[:, v[0], u[0]]
    # The midpoint 19.5 m splits the layers: d = 5, 10, 15 sample 12 m; 20 ... 160 sample 27 m.
    assert column[:3].tolist() == [0, 0, 0]
    assert column[3:].tolist() == [1] * 29
    assert np.allclose(m.ranges[:3, v[0], u[0]], 12.0) and np.allclose(m.ranges[3:, v[0], u[0]], 27.0)
    assert m.t_min[v[0], u[0]] == pytest.approx(12.0) and m.t_max[v[0], u[0]] == pytest.approx(27.0)
    assert m.count[v[0], u[0]] == 2
    assert m.valid.sum() == 32  # the only pixel with returns: every layer valid there

    naive = interval_map(points, H, W)
    column = naive.index[:, v[0], u[0]]
    # Bins [d - 2.5, d + 2.5): 12 m only in layer 2 (d = 10), 27 m only in layer 5 (d = 25).
    assert np.flatnonzero(column >= 0).tolist() == [1, 4]
    assert column[1] == 0 and column[4] == 1


def brute_force_map(points, h, w, ref_dists):
    u, v = erp_pixels(points, h, w)
    r = np.linalg.norm(points, axis=1)
    index = np.full((len(ref_dists), h, w), -1)
    for pixel in set(zip(u.tolist(), v.tolist())):
        members = np.flatnonzero((u == pixel[0]) & (v == pixel[1]))
        for i, d in enumerate(ref_dists):
            index[i, pixel[1], pixel[0]] = members[np.argmin(np.abs(r[members] - d))]
    return index


def test_map_equals_brute_force_argmin():
    rng = np.random.default_rng(3)
    # Few pixels, many returns per pixel: the interesting case for Eq. 2.
    directions = rng.normal(size=(40, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = directions[rng.integers(0, 40, 2000)] * rng.uniform(1, 170, size=(2000, 1))
    m = layerwise_nearest_map(points, 16, 32)
    expected = brute_force_map(points, 16, 32, 5.0 * np.arange(1, 33))
    r = np.linalg.norm(points, axis=1)
    # Equal up to ties: where both differ they must be equally near d_i.
    differ = m.index != expected
    assert np.allclose(m.ranges[differ], r[expected[differ]]) if differ.any() else True
    assert (m.index >= 0).sum() == (expected >= 0).sum()
    assert np.allclose(m.ranges[m.valid], r[m.index[m.valid]])


def test_pixel_statistics():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(5000, 3)) * 20
    m = layerwise_nearest_map(points, 32, 64)
    u, v = erp_pixels(points, 32, 64)
    r = np.linalg.norm(points, axis=1)
    assert m.count.sum() == 5000
    pixel = (v[0], u[0])
    members = (u == u[0]) & (v == v[0])
    assert m.t_min[pixel] == pytest.approx(r[members].min(), rel=1e-6)
    assert m.t_max[pixel] == pytest.approx(r[members].max(), rel=1e-6)


def test_geometric_layers_span_the_same_ranges_and_separate_near_returns():
    from model.config import PipelineConfig

    uniform = PipelineConfig()
    geometric = PipelineConfig(layer_scheme="geometric", first_layer_distance=2.0)
    assert uniform.ref_dists[0] == 5.0 and uniform.ref_dists[-1] == 160.0
    assert geometric.ref_dists[0] == pytest.approx(2.0) and geometric.ref_dists[-1] == pytest.approx(160.0)
    assert geometric.ref_dists.size == 32 and np.all(np.diff(geometric.ref_dists) > 0)
    with pytest.raises(ValueError, match="first_layer_distance"):
        PipelineConfig(layer_scheme="geometric", first_layer_distance=200.0)
    # A wall at 3 m and a ghost 1 m behind it on the same ray: 5 m layers sample only the ghost
    # (nearest 5 m; the wall has no cell), geometric ones both.
    points = np.array([[3.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    sampled = {}
    for name, config in (("uniform", uniform), ("geometric", geometric)):
        layer_map = layerwise_nearest_map(points, 64, 128, config.ref_dists)
        sampled[name] = set(layer_map.index[layer_map.valid].tolist())
    assert sampled == {"uniform": {1}, "geometric": {0, 1}}


@pytest.mark.parametrize("num_pixels", [1, 300, 1 << 16, (1 << 16) + 1, 512 * 1024, 1 << 33])
def test_pixel_sort_is_numpys_stable_sort(num_pixels):
    # Many repeats per id, so the order of equal ids (the range order) is what is tested too.
    rng = np.random.default_rng(num_pixels % 1000)
    pixel = rng.integers(0, num_pixels, size=20_000, dtype=np.int64)
    pixel[:5] = num_pixels - 1                     # the largest id, whatever the draw
    pixel[5:4000] = pixel[5:4000] % 97             # runs of equal ids
    assert np.array_equal(stable_argsort_pixels(pixel), np.argsort(pixel, kind="stable"))
    assert stable_argsort_pixels(pixel[:0]).size == 0
