"""Eqs. 3-4: reflected directions, and the real counterpart of a virtual point among the path keys."""
import numpy as np
import pytest

from model.normals import estimate_normals, first_surface
from model.projection import erp_pixels, layerwise_nearest_map
from model.ray_paths import PathConfig, path_keys, reflect, sample_paths


def test_reflection_direction_for_a_known_normal():
    ray = np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2)
    normal = np.array([[-1.0, 0.0, 0.0]])  # a wall at x = const facing the sensor
    assert np.allclose(reflect(ray, normal), [[-1.0, 1.0, 0.0]] / np.sqrt(2))
    # Head-on: straight back.
    assert np.allclose(reflect(np.array([[0.0, 0.0, -1.0]]), np.array([[0.0, 0.0, 1.0]])), [[0, 0, 1.0]])


def mirror_scene(rng):
    """A mirror wall x = 8 in front of the scanner, a real box beside the scanner at y ~ 6, and the
    box's virtual copy: its mirror image behind the wall (x -> 16 - x), seen through the mirror."""
    wall = np.stack(np.meshgrid(np.linspace(-4, 12, 160), np.linspace(-2, 4, 60)), -1).reshape(-1, 2)
    wall = np.column_stack([np.full(len(wall), 8.0), wall])
    box = rng.uniform([2.0, 5.0, -0.5], [4.0, 7.0, 1.5], size=(3000, 3))
    virtual = box.copy()
    virtual[:, 0] = 16.0 - box[:, 0]
    # Only virtual points whose ray crosses the wall patch exist.
    t = 8.0 / virtual[:, 0]
    hit = virtual * t[:, None]
    seen = (hit[:, 1] > -4) & (hit[:, 1] < 12) & (hit[:, 2] > -2) & (hit[:, 2] < 4)
    return wall, box[seen], virtual[seen]


def test_real_counterpart_of_a_virtual_point_is_among_its_keys():
    rng = np.random.default_rng(0)
    wall, box, virtual = mirror_scene(rng)
    points = np.concatenate([wall, box, virtual])
    h, w = 256, 512
    m = layerwise_nearest_map(points, h, w)
    surface = first_surface(m, points)
    normals = estimate_normals(surface, "pca")
    samples = sample_paths(m, surface, normals, points)
    keys = path_keys(samples, level=0, k_nearest=4)
    pairs = set(zip(keys.row.tolist(), keys.col.tolist()))

    # The virtual returns the map sampled (the cells the network labels): their ranges are path samples.
    sampled = np.unique(m.index[m.valid])
    sampled = sampled[sampled >= len(wall) + len(box)] - len(wall) - len(box)
    assert sampled.size > 100
    vu, vv = erp_pixels(virtual[sampled], h, w)
    ru, rv = erp_pixels(box[sampled], h, w)
    query = vv * w + vu
    counterpart = rv * w + ru
    found = np.array([(q, c) in pairs for q, c in zip(query, counterpart)])
    # The counterpart's exact pixel is among the keys for (nearly) every virtual point; misses
    # come from rays at the wall's border, where a pixel mixes the wall with what lies beside it.
    assert found.mean() > 0.95, found.mean()
    # A coarser level keeps the property on its own grid.
    coarse = path_keys(samples, level=2, k_nearest=4)
    coarse_pairs = set(zip(coarse.row.tolist(), coarse.col.tolist()))
    cq = (vv // 4) * (w // 4) + vu // 4
    cc = (rv // 4) * (w // 4) + ru // 4
    assert np.mean([(q, c) in coarse_pairs for q, c in zip(cq, cc)]) > 0.95


def test_single_return_pixels_have_no_path_and_keys_are_deduplicated():
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(500, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = directions * 10.0
    m = layerwise_nearest_map(points, 64, 128)
    surface = first_surface(m, points)
    samples = sample_paths(m, surface, estimate_normals(surface, "gradient"), points)
    keys = path_keys(samples)
    multi = set(np.flatnonzero(m.count.reshape(-1) >= 2).tolist())
    assert set(keys.row.tolist()) <= multi
    pair_ids = keys.row * keys.num_pixels + keys.col
    assert np.unique(pair_ids).size == pair_ids.size
    padded, mask = keys.padded()
    assert padded.shape[0] == 64 * 128 and (padded[~mask] == -1).all()


def test_paths_cross_the_azimuth_seam():
    # A wall behind the scanner (x = -10) seen at azimuth ~ +-pi, both sides of the seam.
    ys = np.linspace(-3, 3, 400)
    zs = np.linspace(-1, 1, 40)
    yy, zz = np.meshgrid(ys, zs)
    wall = np.column_stack([np.full(yy.size, -10.0), yy.ravel(), zz.ravel()])
    behind = wall * 1.5  # second returns behind it: a path from every wall pixel
    points = np.concatenate([wall, behind])
    m = layerwise_nearest_map(points, 64, 128)
    surface = first_surface(m, points)
    samples = sample_paths(m, surface, estimate_normals(surface, "gradient"), points,
                           PathConfig(uniform_samples=8, k_nearest=4))
    keys = path_keys(samples)
    cols = keys.col % 128
    assert cols.min() == 0 and cols.max() == 127


def test_perturbed_normals_tilt_by_the_asked_angles():
    from model.normals import perturb_normals

    rng = np.random.default_rng(0)
    normals = np.tile(np.array([0.0, 0.0, 1.0]), (2000, 1))
    tilted = perturb_normals(normals, 9.0, 0.0, rng)
    angle = np.degrees(np.arccos(np.clip(tilted[:, 2], -1, 1)))
    assert np.allclose(np.linalg.norm(tilted, axis=1), 1.0)
    assert angle.max() <= 9.0 + 1e-6 and angle.mean() == pytest.approx(4.5, abs=0.5)
    outliers = np.degrees(np.arccos(np.clip(perturb_normals(normals, 0.0, 0.2, rng)[:, 2], -1, 1)))
    assert np.mean(outliers >= 30) == pytest.approx(0.2, abs=0.03) and outliers.max() <= 50 + 1e-6
