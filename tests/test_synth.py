"""The synthetic-data generator: pulse physics on hand-built scenes, labels, determinism, layout, CLI."""
from __future__ import annotations

import argparse
import json
import os
from dataclasses import replace

import numpy as np
import open3d as o3d
import pytest

from model.errors import ScanInputError
from model.synth import (SCENE_KINDS, ScannerParams, ScannerRanges, SceneBuilder, generate_scan,
                         generate_scan_from_base, load_base, pulse_directions, randomize, read_3drn,
                         simulate, standard_palette, write_3drn)
from model.synth.echoes import merge_close_returns
from model.synth.primitives import box, rectangle
from model.synth.raytrace import reflect
from tests.conftest import real_fixtures_dir

# A noise-free scanner: exact geometry, every return detected.
EXACT = ScannerParams(step_deg=1.0, jitter_deg=0.0, range_noise_a=0.0, range_noise_b=0.0,
                      intensity_noise=0.0, detection_threshold=0.0, echo_separation=0.1, min_range=0.1)
BOX_MIN, BOX_MAX = np.array([-1.5, 1.0, -1.0]), np.array([-0.5, 2.0, 0.5])   # beside the scanner
PLANE_X = 5.0                                                                # reflector plane x = 5


def palette(**glass_overrides):
    materials = standard_palette()
    materials["glass"] = replace(materials["glass"], **glass_overrides)
    return materials


def pane(x: float, half_y: float = 4.0, half_z: float = 3.0):
    return rectangle([x, -half_y, -half_z], [0.0, 2 * half_y, 0.0], [0.0, 0.0, 2 * half_z])


def hits_pane(directions: np.ndarray, x: float, half_y: float = 4.0, half_z: float = 3.0) -> np.ndarray:
    """Whether rays from the origin along `directions` cross pane(x, half_y, half_z)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(directions[:, 0] > 0.0, x / directions[:, 0], np.inf)
        crossing = t[:, None] * directions[:, 1:]
    return np.isfinite(t) & (np.abs(crossing[:, 0]) < half_y) & (np.abs(crossing[:, 1]) < half_z)


def trace(builder: SceneBuilder, scanner: ScannerParams = EXACT, seed: int = 0) -> dict:
    return simulate(builder.build(), scanner, np.random.default_rng(seed))


def distance_to_box_surface(points: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    outside = np.linalg.norm(np.maximum(np.maximum(low - points, points - high), 0.0), axis=1)
    inside = np.minimum(points - low, high - points).min(axis=1)
    return np.where(outside > 0.0, outside, inside)


def ray_box_distance(origins: np.ndarray, directions: np.ndarray, low, high) -> np.ndarray:
    """Slab-method distance along each ray to the box (inf where it misses)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (low - origins) / directions, (high - origins) / directions
    near = np.nanmax(np.minimum(t1, t2), axis=1)
    far = np.nanmin(np.maximum(t1, t2), axis=1)
    return np.where((far >= near) & (far > 0.0), np.maximum(near, 0.0), np.inf)


def test_mirror_virtual_points_are_the_mirror_image_of_the_box_along_the_original_rays():
    builder = SceneBuilder("mirror", palette()).add(pane(PLANE_X), "mirror").add(box(BOX_MIN, BOX_MAX), "paint")
    scan = trace(builder)
    points, labels = scan["points"].astype(np.float64), scan["labels"]
    virtual = points[labels == 1]
    assert len(virtual) > 20
    assert np.all(virtual[:, 0] > PLANE_X)              # seen behind the mirror ...
    assert np.all(points[labels == 0][:, 0] < 0.0)     # ... and every real point is on the box
    # Reflected across the mirror plane, each virtual point lies on the real box.
    image = virtual * [-1.0, 1.0, 1.0] + [2.0 * PLANE_X, 0.0, 0.0]
    assert distance_to_box_surface(image, BOX_MIN, BOX_MAX).max() < 1e-4
    # Each lies along its pulse's original direction at range t1 + s2.
    directions = pulse_directions(EXACT)[scan["pulse"][labels == 1]]
    ranges = np.linalg.norm(virtual, axis=1)
    np.testing.assert_allclose(virtual / ranges[:, None], directions, atol=1e-6)
    t1 = PLANE_X / directions[:, 0]
    hit = t1[:, None] * directions
    s2 = ray_box_distance(hit, reflect(directions, np.array([[1.0, 0.0, 0.0]])), BOX_MIN, BOX_MAX)
    np.testing.assert_allclose(ranges, t1 + s2, atol=1e-4)
    # Every pulse whose reflection reaches the box gives a virtual point: none is lost.
    all_directions = pulse_directions(EXACT)
    t_all = PLANE_X / np.where(all_directions[:, 0] > 0, all_directions[:, 0], np.nan)
    on_mirror = np.isfinite(t_all)
    on_mirror &= np.all(np.abs((t_all[:, None] * all_directions)[:, 1:]) < [4.0, 3.0], axis=1)
    origins = np.nan_to_num(t_all)[:, None] * all_directions
    reach = ray_box_distance(origins, reflect(all_directions, np.array([[1.0, 0.0, 0.0]])), BOX_MIN, BOX_MAX)
    assert np.isfinite(reach[on_mirror]).sum() == len(virtual)


def test_glass_gives_transmitted_real_returns_and_virtual_ones_mirrors_do_not_transmit():
    def scene(material: str) -> dict:
        builder = SceneBuilder(material, palette(surface_return_prob=1.0))
        builder.add(pane(PLANE_X), material).add(pane(9.0, 8.0, 6.0), "concrete")
        return trace(builder.add(box(BOX_MIN, BOX_MAX), "paint"))

    glass = scene("glass")
    x, labels, pulse = glass["points"][:, 0], glass["labels"], glass["pulse"]
    behind = (x > 8.9) & (x < 9.1)                 # the wall (its larger part seen through the pane)
    assert np.all(labels[behind] == 0)
    surface = np.abs(x - PLANE_X) < 0.01           # the pane's weak surface returns, real
    assert surface.sum() > 100 and np.all(labels[surface] == 0)
    # Every pulse through the pane also returns from the wall behind it: the transmitted return.
    assert set(pulse[surface]) <= set(pulse[behind])
    assert np.all(labels[x > 10.0] == 1) and (labels == 1).sum() > 20      # the box's reflection
    assert glass["echo"].max() == 2                                        # surface, wall, virtual

    mirror = scene("mirror")
    through = hits_pane(pulse_directions(EXACT)[mirror["pulse"]], PLANE_X)
    assert through.sum() > 20 and np.all(mirror["labels"][through] == 1)   # nothing real behind it
    x_mirror = mirror["points"][:, 0]
    assert not np.any(through & (x_mirror > 8.9) & (x_mirror < 9.1))       # no transmitted return
    assert (mirror["labels"] == 1).sum() == (labels == 1).sum()


def test_second_bounce_is_virtual_at_the_total_path_length():
    # Mirrors at x = 5 and x = -6 facing each other, the box beside the scanner between them.
    # Unfolded, the box's first image via the far mirror lies at x = 10 - x_box (10.5..11.5) and
    # its second-order image (far mirror, then near mirror) at x = 22 + x_box (20.5..21.5); from
    # the scanner the latter shows under the former in a band of azimuths.
    builder = SceneBuilder("corridor", palette())
    builder.add(pane(PLANE_X), "mirror").add(pane(-6.0, 8.0, 6.0), "mirror").add(box(BOX_MIN, BOX_MAX), "paint")
    scanner = replace(EXACT, step_deg=0.5)
    single = trace(builder, replace(scanner, max_bounces=1))
    assert single["points"][single["labels"] == 1][:, 0].max() <= 11.5 + 1e-3
    double = trace(builder, replace(scanner, max_bounces=3))
    virtual = double["points"][double["labels"] == 1].astype(np.float64)
    second = virtual[(virtual[:, 0] > 20.0) & (virtual[:, 0] < 22.0)]
    assert len(second) > 5
    # Unfolded back across both mirrors, each second-order point lies on the real box.
    assert distance_to_box_surface(second - [22.0, 0.0, 0.0], BOX_MIN, BOX_MAX).max() < 1e-4
    # Third-order images (far, near, far mirror) at x = 32 - x_box; nothing else beyond x = 12.
    third = virtual[virtual[:, 0] > 22.0]
    image = third * [-1.0, 1.0, 1.0] + [32.0, 0.0, 0.0]
    assert distance_to_box_surface(image, BOX_MIN, BOX_MAX).max() < 1e-4
    assert not np.any((virtual[:, 0] > 11.5 + 1e-3) & (virtual[:, 0] < 20.5 - 1e-3))


def test_close_echoes_merge_and_far_ones_do_not():
    # A glass pane with a surface return on every pulse, a wall 0.3 m behind it.
    builder = SceneBuilder("double", palette(surface_return_prob=1.0))
    builder.add(pane(PLANE_X), "glass").add(pane(PLANE_X + 0.3, 8.0, 6.0), "concrete")
    through = hits_pane(pulse_directions(EXACT), PLANE_X)
    merged = trace(builder, replace(EXACT, echo_separation=0.5))
    split = trace(builder, replace(EXACT, echo_separation=0.1))
    assert np.bincount(merged["pulse"], minlength=len(through)).max() == 1   # one echo per pulse
    assert np.all(np.bincount(split["pulse"], minlength=len(through))[through] == 2)
    behind = through[merged["pulse"]]
    direction = pulse_directions(EXACT)[merged["pulse"][behind]]
    ranges = np.linalg.norm(merged["points"][behind].astype(np.float64), axis=1)
    near, far = PLANE_X / direction[:, 0], (PLANE_X + 0.3) / direction[:, 0]
    assert np.all((ranges > near + 1e-3) & (ranges < far - 1e-3))          # weighted mean, between


def test_merge_chains_and_weights_by_intensity():
    pulse = np.array([0, 0, 0, 1, 1])
    distance = np.array([10.0, 10.4, 10.8, 5.0, 9.0])
    intensity = np.array([1.0, 1.0, 2.0, 1.0, 1.0])
    label = np.array([0, 0, 1, 0, 1], np.uint8)
    p, d, i, lab, share = merge_close_returns(pulse, distance, intensity, label, separation=0.5)
    np.testing.assert_array_equal(p, [0, 1, 1])
    np.testing.assert_allclose(d, [(10.0 + 10.4 + 2 * 10.8) / 4.0, 5.0, 9.0])
    np.testing.assert_allclose(i, [4.0, 1.0, 1.0])
    np.testing.assert_array_equal(lab, [0, 0, 1])   # half the merged energy is virtual: not a majority
    np.testing.assert_allclose(share, [0.5, 0.0, 1.0])


def test_at_most_max_echoes_per_pulse_the_first_ones_kept():
    builder = SceneBuilder("panes", palette(surface_return_prob=1.0, transmittance=0.98, reflectance0=0.01))
    for x in (3.0, 4.0, 5.0, 6.0, 7.0, 8.0):
        builder.add(pane(x, 8.0, 6.0), "glass")
    builder.add(pane(10.0, 8.0, 6.0), "concrete")
    capped = trace(builder, replace(EXACT, max_echoes=4))
    assert np.bincount(capped["pulse"]).max() == 4
    assert capped["points"][:, 0].max() < 6.01        # the first four panes only
    uncapped = trace(builder, replace(EXACT, max_echoes=10))
    assert np.bincount(uncapped["pulse"]).max() >= 7  # six panes, the wall (and inter-pane ghosts)
    first_four = uncapped["echo"] < 4
    np.testing.assert_array_equal(capped["pulse"], uncapped["pulse"][first_four])
    np.testing.assert_array_equal(capped["points"], uncapped["points"][first_four])


def test_returns_beyond_max_range_are_dropped():
    builder = SceneBuilder("far", palette()).add(pane(30.0, 10.0, 10.0), "concrete")
    assert len(trace(builder, replace(EXACT, max_range=20.0))["points"]) == 0
    assert len(trace(builder, replace(EXACT, max_range=60.0))["points"]) > 0


def test_same_seed_is_identical_and_another_seed_differs(tmp_path):
    scanner = ScannerParams(step_deg=1.0)
    first = generate_scan("street", 3, scanner, randomize_scanner=False)
    again = generate_scan("street", 3, scanner, randomize_scanner=False)
    other = generate_scan("street", 4, scanner, randomize_scanner=False)
    for name in ("points", "labels", "intensity", "pulse", "echo"):
        assert getattr(first, name).tobytes() == getattr(again, name).tobytes()
    assert first.points.shape != other.points.shape or not np.array_equal(first.points, other.points)
    paths_a = write_3drn(first, tmp_path / "a" / "scan")
    paths_b = write_3drn(again, tmp_path / "b" / "scan")
    for key in paths_a:
        assert paths_a[key].read_bytes() == paths_b[key].read_bytes()
    # Writing the same scan again leaves the files (and their mtimes, the map cache's key) alone;
    # another scan under the same name replaces them.
    for path in paths_a.values():
        os.utime(path, ns=(0, 10**9))
    write_3drn(again, tmp_path / "a" / "scan")
    assert all(path.stat().st_mtime_ns == 10**9 for path in paths_a.values())
    write_3drn(other, tmp_path / "a" / "scan")
    assert all(path.stat().st_mtime_ns != 10**9 for path in paths_a.values())
    assert np.load(paths_a["points"]).shape == (len(other), 4)


def test_randomized_scanner_varies_with_the_seed_and_stays_in_its_ranges():
    defaults = ScannerRanges()
    for seed in range(20):
        params = randomize(np.random.default_rng(seed))
        assert defaults.step_deg[0] <= params.step_deg <= defaults.step_deg[1]
        assert defaults.echo_separation[0] <= params.echo_separation <= defaults.echo_separation[1]
        assert params.jitter_deg <= 0.1 * params.step_deg
    coarse = ScannerRanges(step_deg=(0.8, 1.5))
    scans = [generate_scan("office", seed, ranges=coarse) for seed in (0, 1)]
    assert scans[0].scanner != scans[1].scanner
    assert all(0.8 <= scan.scanner.step_deg <= 1.5 for scan in scans)
    fixed = generate_scan("office", 2, ranges=coarse.with_fixed_step(1.25))
    assert fixed.scanner.step_deg == 1.25


@pytest.mark.parametrize("kind", ["no_reflector", "symmetric", "bare_room"])
def test_scenes_without_reflectors_have_no_virtual_points(kind):
    for seed in range(3):
        scan = generate_scan(kind, seed, ScannerParams(step_deg=1.0), randomize_scanner=False)
        assert len(scan) > 5000 and scan.virtual_count == 0


@pytest.mark.parametrize("kind", ["street", "office", "plaza", "plant_room"])
def test_reflector_scenes_have_a_real_share_of_virtual_points(kind):
    for seed in range(2):
        scan = generate_scan(kind, seed, ScannerParams(step_deg=1.0), randomize_scanner=False)
        assert len(scan) > 5000
        assert 0.01 <= scan.virtual_share <= 0.30, (kind, seed, scan.virtual_share)
        assert scan.points.dtype == np.float32 and scan.labels.dtype == np.uint8
        assert scan.echo.max() < scan.scanner.max_echoes
        ranges = np.linalg.norm(scan.points, axis=1)
        assert ranges.max() <= scan.scanner.max_range + 0.5


def test_write_3drn_layout(tmp_path):
    scan = generate_scan("plant_room", 0, ScannerParams(step_deg=1.0), randomize_scanner=False)
    paths = write_3drn(scan, tmp_path / "plant_0000")
    table = np.load(paths["points"])
    assert table.dtype == np.float32 and table.shape == (len(scan), 4)
    np.testing.assert_array_equal(table[:, :3], scan.points)
    np.testing.assert_array_equal(table[:, 3], scan.labels.astype(np.float32))
    assert set(np.unique(table[:, 3])) <= {0.0, 1.0}
    intensity = np.load(tmp_path / "plant_0000.intensity.npy")
    assert intensity.shape == (len(scan),) and intensity.dtype == np.float32
    meta = json.loads((tmp_path / "plant_0000.json").read_text())
    assert meta["kind"] == "plant_room" and meta["seed"] == 0
    assert meta["counts"]["virtual"] == scan.virtual_count and meta["scanner"]["step_deg"] == 1.0
    points, labels, _ = read_3drn(tmp_path / "plant_0000.npy")
    np.testing.assert_array_equal(labels, scan.labels)


def _room_mesh_path(tmp_path):
    mesh = o3d.geometry.TriangleMesh.create_box(24.0, 18.0, 6.0)
    mesh.translate([-12.0, -9.0, -1.6])
    mesh.compute_triangle_normals()
    path = tmp_path / "room.ply"
    o3d.io.write_triangle_mesh(str(path), mesh)
    return path


def test_from_base_mesh_and_cloud_get_reflectors_and_virtual_points(tmp_path):
    mesh_path = _room_mesh_path(tmp_path)
    base = load_base(mesh_path)
    assert not base.from_points and base.origin == (0.0, 0.0, 0.0)
    scans = [generate_scan_from_base(base, seed, ScannerParams(step_deg=1.0), randomize_scanner=False)
             for seed in range(3)]
    assert all(scan.kind == "from_base" for scan in scans)
    assert sum(scan.virtual_count for scan in scans) > 0
    again = generate_scan_from_base(mesh_path, 0, ScannerParams(step_deg=1.0), randomize_scanner=False)
    assert again.points.tobytes() == scans[0].points.tobytes()

    # The same room as a point cloud: a 0.25 m grid on its floor and four walls.
    a, b = np.meshgrid(np.arange(0.0, 1.0, 0.01), np.arange(0.0, 1.0, 0.02), indexing="ij")
    a, b = a.ravel(), b.ravel()
    low, size = np.array([-12.0, -9.0, -1.6]), np.array([24.0, 18.0, 6.0])
    faces = [np.stack([a, b, 0 * a], 1), np.stack([0 * a, a, b], 1), np.stack([0 * a + 1, a, b], 1),
             np.stack([a, 0 * a, b], 1), np.stack([a, 0 * a + 1, b], 1)]
    points = low + size * np.concatenate(faces)
    cloud_path = tmp_path / "room_points.ply"
    o3d.io.write_point_cloud(str(cloud_path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)))
    splatted = load_base(cloud_path)
    assert splatted.from_points and len(splatted.triangles) == 2 * len(points)
    scan = generate_scan_from_base(splatted, 1, ScannerParams(step_deg=1.0), randomize_scanner=False)
    assert len(scan) > 10000


def test_bad_input_raises_scan_input_error(tmp_path):
    with pytest.raises(ScanInputError, match="unknown scene kind"):
        generate_scan("moon", 0)
    with pytest.raises(ScanInputError, match="does not exist"):
        load_base(tmp_path / "missing.ply")
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"not a ply at all")
    with pytest.raises(ScanInputError):
        load_base(junk)
    with pytest.raises(ScanInputError, match="seed"):
        generate_scan("street", -1)


def test_cli_writes_scans_and_rejects_unknown_kinds(tmp_path, capsys):
    from cli import synth_command

    parser = argparse.ArgumentParser(prog="vpr")
    synth_command.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["synth", "-o", str(tmp_path), "--kinds", "office,symmetric",
                              "--count", "2", "--seed", "5", "--step", "1.0"])
    assert args.func(args) == 0
    names = sorted(p.name for p in tmp_path.glob("*.json"))
    assert names == ["office_000005.json", "office_000006.json", "symmetric_000005.json",
                     "symmetric_000006.json"]
    assert json.loads((tmp_path / "office_000006.json").read_text())["scanner"]["step_deg"] == 1.0
    assert "office" in capsys.readouterr().err
    bad = parser.parse_args(["synth", "-o", str(tmp_path), "--kinds", "office,moon"])
    with pytest.raises(ScanInputError, match="moon"):
        bad.func(bad)


def test_scene_kinds_are_the_documented_ones():
    assert set(SCENE_KINDS) == {"street", "office", "plaza", "plant_room", "symmetric", "no_reflector",
                                "random_reflectors", "bare_room", "bare_room_reflectors", "bare_hall_high",
                                "bare_hall_high_reflectors"}


def test_high_bare_halls_are_scanned_from_four_to_eight_metres_above_an_empty_floor():
    # The case the 256 x 512 candidates failed (docs/RESULTS.md): a tall hall, the scanner high up.
    for seed in range(4):
        scan = generate_scan("bare_hall_high", seed, ScannerParams(step_deg=1.0), randomize_scanner=False)
        assert scan.virtual_share == 0.0
        above_floor = -scan.points[:, 2].min()
        assert 4.0 - 0.05 <= above_floor <= 8.0 + 0.05, (seed, above_floor)
        horizontal = np.hypot(scan.points[:, 0], scan.points[:, 1])
        assert horizontal.max() > 10.0      # a hall: its far floor and walls are well out


def test_random_reflectors_stand_free_in_a_stripped_layout():
    # The layout's own glass and mirrors are gone (they have hundreds of reflector triangles);
    # what reflects are the 1-4 inserted rectangles (two triangles each), and they give ghosts.
    from model.synth import build_scene

    with_ghosts = 0
    for seed in range(6):
        scene = build_scene("random_reflectors", seed)
        reflector = np.array([scene.materials[i].is_reflector for i in scene.material_index])
        assert 2 <= reflector.sum() <= 8, (seed, int(reflector.sum()))
        scan = generate_scan("random_reflectors", seed, ScannerParams(step_deg=1.0), randomize_scanner=False)
        assert scan.virtual_share <= 0.45
        with_ghosts += scan.virtual_share >= 0.01
    assert with_ghosts >= 4


@pytest.mark.parametrize("kind", ["bare_room_reflectors", "bare_hall_high_reflectors"])
def test_bare_rooms_with_reflectors_hold_free_standing_reflectors_that_give_ghosts(kind):
    # The room's own surfaces reflect nothing (they come first); what reflects are the 1-4
    # inserted rectangles (two triangles each), added after them, and they give ghosts.
    from model.synth import build_scene

    with_ghosts = 0
    for seed in range(6):
        scene = build_scene(kind, seed)
        assert scene.kind == kind
        reflector = np.array([scene.materials[i].is_reflector for i in scene.material_index])
        assert 2 <= reflector.sum() <= 8, (seed, int(reflector.sum()))
        assert np.argmax(reflector) >= 12   # the first reflector comes after floor, ceiling and 4 walls
        scan = generate_scan(kind, seed, ScannerParams(step_deg=1.0), randomize_scanner=False)
        assert scan.virtual_share <= 0.45
        with_ghosts += scan.virtual_share >= 0.01
    assert with_ghosts >= 4


def test_cli_base_scene(tmp_path):
    from cli import synth_command

    parser = argparse.ArgumentParser(prog="vpr")
    synth_command.register(parser.add_subparsers(dest="command"))
    mesh_path = _room_mesh_path(tmp_path)
    args = parser.parse_args(["synth", "-o", str(tmp_path / "out"), "--base", str(mesh_path),
                              "--count", "1", "--step", "1.0"])
    assert args.func(args) == 0
    meta = json.loads((tmp_path / "out" / "from_base_000000.json").read_text())
    assert meta["kind"] == "from_base" and meta["base"] == "room.ply"
    missing = parser.parse_args(["synth", "-o", str(tmp_path / "out"), "--base", str(tmp_path / "nope.ply")])
    with pytest.raises(ScanInputError, match="does not exist"):
        missing.func(missing)


def test_a_real_scan_file_is_a_base_scene(tmp_path):
    # The real plant-room E57 (a scan in its sensor frame): its points become splats around the
    # file's own origin, and the inserted reflectors give ghosts in the ray-traced scan.
    real = real_fixtures_dir()
    base = load_base(real / "pumpAVisualReferenceImage.e57")
    assert base.from_points and base.origin == (0.0, 0.0, 0.0)
    assert len(base.triangles) == 2 * 155_201
    scans = [generate_scan_from_base(base, seed, ScannerParams(step_deg=0.5), randomize_scanner=False)
             for seed in range(6)]
    # The scan covers a narrow field of view: reflectors are cast towards what it holds and half
    # of them aimed at it, so most scans get ghosts (reflectors cast at random azimuths mostly
    # missed it: at 0.3 degrees 5 of 6 seeds had none).
    with_ghosts = sum(scan.virtual_count >= 0.01 * len(scan) for scan in scans)
    assert with_ghosts >= 4
    with pytest.raises(ScanInputError, match="corrupt_crc.e57"):
        load_base(real / "corrupt_crc.e57")


def test_an_aimed_reflector_mirrors_the_scanner_ray_onto_its_target():
    from model.synth.reflector_placement import aimed_normal

    center, target = np.array([6.0, 2.0, 0.5]), np.array([3.0, 7.0, 1.0])
    normal = aimed_normal(center, target)
    ray = center / np.linalg.norm(center)
    reflected = ray - 2.0 * (ray @ normal) * normal
    towards = (target - center) / np.linalg.norm(target - center)
    assert np.allclose(reflected, towards)
    assert normal @ -ray > 0.0   # it faces the scanner
    assert aimed_normal(center, 2.0 * center) is None             # straight behind: grazing
    assert aimed_normal(center, center + [0.0, 0.0, 0.5]) is None  # too near
    assert aimed_normal(center, np.array([6.0, 2.0, -20.0])) is None  # a floor-like plane, not a window


def test_a_wide_field_of_view_is_drawn_last_so_every_other_parameter_stays_as_it_was():
    wide = ScannerRanges().with_wide_field_of_view()
    for seed in range(10):
        narrow_params = randomize(np.random.default_rng(seed))
        wide_params = randomize(np.random.default_rng(seed), ranges=wide)
        assert (narrow_params.elevation_min_deg, narrow_params.elevation_max_deg) == (-40.0, 60.0)
        assert -72.0 <= wide_params.elevation_min_deg <= -40.0 and 60.0 <= wide_params.elevation_max_deg <= 90.0
        assert replace(wide_params, elevation_min_deg=-40.0, elevation_max_deg=60.0) == narrow_params


def test_cli_field_of_view_options(tmp_path):
    from cli import synth_command

    parser = argparse.ArgumentParser(prog="vpr")
    synth_command.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["synth", "-o", str(tmp_path / "fixed"), "--kinds", "plant_room", "--step", "2.0",
                              "--elevation", "-60", "90"])
    assert args.func(args) == 0
    scanner = json.loads((tmp_path / "fixed" / "plant_room_000000.json").read_text())["scanner"]
    assert (scanner["elevation_min_deg"], scanner["elevation_max_deg"]) == (-60.0, 90.0)
    points = np.load(tmp_path / "fixed" / "plant_room_000000.npy")[:, :3]
    elevation = np.degrees(np.arcsin(points[:, 2] / np.linalg.norm(points, axis=1)))
    assert elevation.min() < -50 and elevation.max() > 70      # floor and ceiling near the poles
    args = parser.parse_args(["synth", "-o", str(tmp_path / "wide"), "--kinds", "office", "--step", "2.0",
                              "--count", "3", "--wide-elevation"])
    assert args.func(args) == 0
    lows = {json.loads(p.read_text())["scanner"]["elevation_min_deg"] for p in (tmp_path / "wide").glob("*.json")}
    assert len(lows) == 3 and all(-72.0 <= low <= -40.0 for low in lows)
    bad = parser.parse_args(["synth", "-o", str(tmp_path), "--elevation", "60", "-40"])
    with pytest.raises(ScanInputError, match="--elevation"):
        bad.func(bad)
    with pytest.raises(SystemExit):
        parser.parse_args(["synth", "-o", str(tmp_path), "--elevation", "-60", "90", "--wide-elevation"])


def test_bare_rooms_are_closed_boxes_around_the_scanner_of_every_shape():
    # Every return lies on a box around the scanner (walls, floor, ceiling, columns): nothing
    # stands in it, and shapes (room, corridor, hall) and heights vary. Scenes are turned by a
    # random yaw, so a box's sides are measured along the principal axes of its points.
    heights, narrowest = [], []
    for seed in range(8):
        scan = generate_scan("bare_room", seed, ScannerParams(step_deg=2.0), randomize_scanner=False)
        assert scan.points[:, 2].min() < 0 < scan.points[:, 2].max()
        centre = scan.points[:, :2].mean(axis=0)
        axes = np.linalg.eigh((scan.points[:, :2] - centre).T @ (scan.points[:, :2] - centre))[1]
        sides = (scan.points[:, :2] - centre) @ axes
        scanner = -centre @ axes                    # the scanner (the origin) in the same frame
        assert np.all(sides.min(axis=0) < scanner) and np.all(scanner < sides.max(axis=0))
        heights.append(np.ptp(scan.points[:, 2]))
        narrowest.append(np.ptp(sides, axis=0).min())
    assert max(heights) > 2 * min(heights)          # rooms and halls
    assert min(narrowest) < 4.5                      # a corridor
