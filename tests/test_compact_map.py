"""The map's compact bookkeeping (int32 / int16 per point, projection in chunks, float32 scans kept
as float32) gives exactly what the wide arrays gave: docs/PERFORMANCE.md, "Memory at 10M points"."""
import io

import numpy as np
import pytest

import model.projection as projection_module
from model.checkpoint import load_bundle
from model.clean import clean_points
from model.projection import layerwise_nearest_map, project
from model.synth import ScannerParams, generate_scan
from model.unprojection import sorted_point_layers


def many_returns_per_pixel(seed: int = 5, points: int = 3000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(60, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return directions[rng.integers(0, 60, points)] * rng.uniform(0.5, 170, size=(points, 1))


def test_each_point_owns_the_run_of_layers_that_sample_it():
    points = many_returns_per_pixel()
    m = layerwise_nearest_map(points, 16, 32, np.geomspace(2.0, 160.0, 32))
    assert m.order.dtype == np.int32 and m.sorted_pixel.dtype == np.int32
    assert m.first_layer.dtype == np.int16 and m.layer_count.dtype == np.int16
    # The sort: by pixel, then by range.
    pixel = m.projection.pixel[m.order]
    assert np.array_equal(pixel, m.sorted_pixel)
    keys = pixel * 1000.0 + np.linalg.norm(points[m.order], axis=1)
    assert np.all(np.diff(keys) >= 0)
    # A point's layers are exactly the cells whose index is that point.
    index = m.index.reshape(m.num_layers, -1)
    owned = {}
    for layer, cell in zip(*np.nonzero(index >= 0)):
        owned.setdefault(int(index[layer, cell]), []).append(int(layer))
    hidden = 0
    for j, point in enumerate(m.order):
        first, count = int(m.first_layer[j]), int(m.layer_count[j])
        assert owned.get(int(point), []) == list(range(first, first + count))
        hidden += count == 0
    assert hidden > 0   # the case where a point owns no layer is exercised


def test_sorted_point_layers_are_wide_enough_for_flat_cell_indices():
    m = layerwise_nearest_map(many_returns_per_pixel(), 256, 512)
    layers = sorted_point_layers(m)
    # layer * H * W + pixel reaches 32 * 131,072: past int16 and the layers' own storage.
    flat = layers.nearest * (256 * 512) + layers.pixel
    assert layers.nearest.dtype == np.int64 and layers.pixel.dtype == np.int64
    assert np.array_equal(m.ranges.reshape(-1)[flat][layers.own_count > 0],
                          m.ranges.reshape(32, -1)[layers.nearest, layers.pixel][layers.own_count > 0])
    assert flat.max() > np.iinfo(np.int16).max


def test_projection_in_chunks_equals_one_pass(monkeypatch):
    points = many_returns_per_pixel(points=500)
    points[[3, 77, 450]] = 0.0          # dropped points inside several chunks
    whole = project(points, 64, 128)
    monkeypatch.setattr(projection_module, "PROJECT_CHUNK", 7)
    chunked = project(points, 64, 128)
    for field in ("u", "v", "ranges", "kept"):
        assert np.array_equal(getattr(whole, field), getattr(chunked, field)), field
    assert whole.dropped == 3 and (whole.u[[3, 77, 450]] == -1).all()
    # And the pixels are Eq. 1's for the points in float64.
    azimuth = np.arctan2(points[:, 1], points[:, 0])
    u = np.minimum(np.floor(128 / (2 * np.pi) * (azimuth + np.pi)).astype(np.int64), 127)
    assert np.array_equal(whole.u[whole.kept], u[whole.kept])


def judged_alike(points: np.ndarray, intensity: np.ndarray | None = None):
    """clean_points of float32 points and of the same values in float64: (float32 result, float64 result)."""
    bundle = load_bundle()
    single = points.astype(np.float32)
    as_float32 = clean_points(single, bundle, intensity=intensity)
    as_float64 = clean_points(single.astype(np.float64), bundle, intensity=intensity)
    assert np.array_equal(as_float32.scores, as_float64.scores)
    assert np.array_equal(as_float32.labels, as_float64.labels)
    assert as_float32.region_gate_kept == as_float64.region_gate_kept
    assert as_float32.outside_band == as_float64.outside_band
    return as_float32, as_float64


def test_a_float32_scan_is_judged_as_its_float64_copy():
    """`clean_points` keeps a float32 scan as it is (an NPY scan is read as a view of the file; no
    240 MB float64 copy at 10M points): every stage must judge it exactly as it judges the same
    values in float64, heads, vote and gate."""
    scan = generate_scan("office", 7, ScannerParams(step_deg=0.5), randomize_scanner=False)
    judged, _ = judged_alike(scan.points, scan.intensity)
    assert judged.intensity_used and judged.removed > 100 and judged.region_gate_kept > 0


def test_a_float32_scan_keeps_the_same_points_outside_the_elevation_band():
    from bench.empty_room import bare_room

    # Down to -85 degrees and up to the zenith: both edges of the model's band are crossed.
    judged, _ = judged_alike(bare_room(40_000, low_deg=-85.0))
    assert judged.outside_band > 1000


def test_too_many_layers_is_a_clear_error():
    with pytest.raises(ValueError, match="at most 32767 layers"):
        layerwise_nearest_map(many_returns_per_pixel(points=10), 4, 8, np.arange(1.0, 40000.0))


@pytest.mark.parametrize("name", ["pdal_simple_binary.ply", "pdal_simple_text.ply", "pdal_utm17_space.pcd"])
def test_files_of_float32_coordinates_are_read_as_float32(name):
    from plyfile import PlyData

    from model.scan_io import read_scan
    from tests.conftest import real_fixtures_dir

    scan = read_scan(real_fixtures_dir() / name)
    assert scan.points.dtype == np.float32
    if name.endswith(".ply"):
        raw = (real_fixtures_dir() / name).read_bytes()   # PDAL's "ply " first line, as test_scan_io reads it
        vertex = PlyData.read(io.BytesIO(b"ply\n" + raw.split(b"\n", 1)[1]))["vertex"].data
        assert np.array_equal(scan.points, np.column_stack([vertex["x"], vertex["y"], vertex["z"]]))


def test_npy_coordinates_are_read_where_they_lie(tmp_path):
    from model.scan_io import read_scan

    values = many_returns_per_pixel(points=50)
    for dtype, expected in ((np.float32, np.float32), (np.float64, np.float64), (np.int32, np.float64)):
        np.save(tmp_path / "scan.npy", np.column_stack([values, np.zeros(len(values))]).astype(dtype))
        scan = read_scan(tmp_path / "scan.npy")
        assert scan.points.dtype == expected
        assert np.array_equal(scan.points, values.astype(dtype))
        if dtype != np.int32:
            assert not scan.points.flags.writeable   # a view of the file, which nothing may change


def test_vpr_clean_labels_a_float32_npy_as_its_float64_copy(tmp_path):
    from tests.test_cli_clean import run_vpr

    scan = generate_scan("street", 11, ScannerParams(step_deg=0.5), randomize_scanner=False)
    for dtype in ("float32", "float64"):
        folder = tmp_path / dtype
        folder.mkdir()
        np.save(folder / "scan.npy", scan.points.astype(np.float32).astype(dtype))
        np.save(folder / "scan.intensity.npy", scan.intensity)
        result = run_vpr("clean", folder / "scan.npy", "-o", folder / "out.npy", "--labels-out", folder / "labels.npy")
        assert result.returncode == 0, result.stderr
    single, double = np.load(tmp_path / "float32" / "labels.npy"), np.load(tmp_path / "float64" / "labels.npy")
    assert single.sum() > 100
    assert np.array_equal(single, double)
