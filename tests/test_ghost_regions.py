"""The region gate: the scanner's step read from a scan, flagged points linked into regions, and
specks kept in the scan unless a ghost region is near them."""
import numpy as np
import pytest

from model.config import RegionGate
from model.ghost_regions import (CORE_CAP, angular_step_deg, core_level, gate_scores, gated, region_sizes,
                                 step_from_counts)


def patch(azimuth_deg: float, elevation_deg: float, side: int, step_deg: float, range_m: float) -> np.ndarray:
    """A side x side grid of returns at `range_m`, one every `step_deg`, its corner at the direction given."""
    az = np.radians(azimuth_deg + step_deg * np.arange(side))
    el = np.radians(elevation_deg + step_deg * np.arange(side))
    a, e = np.meshgrid(az, el)
    a, e = a.ravel(), e.ravel()
    return range_m * np.column_stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def full_scan(step_deg: float) -> np.ndarray:
    """Every direction of -40..+60 degrees at one step, the range growing with azimuth (8-20 m)."""
    az = np.radians(np.arange(-180, 180, step_deg))
    el = np.radians(np.arange(-40, 60, step_deg))
    a, e = np.meshgrid(az, el)
    a, e = a.ravel(), e.ravel()
    r = 8 + 12 * (a + np.pi) / (2 * np.pi)
    return r[:, None] * np.column_stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


@pytest.mark.parametrize("step", [0.2, 0.35, 0.5])
def test_the_step_is_read_from_the_returns_per_panorama_pixel(step):
    assert angular_step_deg(full_scan(step)) == pytest.approx(step, rel=0.05)


def test_a_region_is_linked_by_direction_and_range_but_not_across_a_range_gap():
    step = 0.3
    body = patch(0, 0, 30, step, 20.0)                       # 900 returns at 20 m
    beside = patch(30 * step + 0.5 * step, 0, 5, step, 20.0)  # touching it, the same range
    behind = patch(0, 0, 5, step, 30.0)                       # the same directions, 10 m farther
    sizes = region_sizes(np.concatenate([body, beside, behind]), step)
    assert set(sizes[:900 + 25]) == {925}
    assert set(sizes[925:]) == {25}


def scan_with(ghost: bool, speck_azimuth: float, step: float = 0.3):
    """Background returns, an optional 900-return ghost at azimuth 0, and a 16-return speck."""
    background = patch(-150, -20, 40, step, 12.0)
    parts = [background]
    if ghost:
        parts.append(patch(0, 0, 30, step, 25.0))
    parts.append(patch(speck_azimuth, 0, 4, step, 25.0))
    points = np.concatenate(parts)
    removed = np.zeros(len(points), dtype=bool)
    removed[len(background):] = True
    return points, removed


def test_a_speck_alone_stays_in_a_scan_without_a_ghost_region():
    points, removed = scan_with(ghost=False, speck_azimuth=60)
    out = gated(points, removed, RegionGate(min_size=100, near_steps=None, unit="points"), step_deg=0.3)
    assert not out.any()


def test_a_large_region_goes_and_so_does_a_speck_near_it():
    points, removed = scan_with(ghost=True, speck_azimuth=30 * 0.3 + 3 * 0.3)   # 3 steps past the ghost's edge
    out = gated(points, removed, RegionGate(min_size=100, near_steps=10, unit="points"), step_deg=0.3)
    np.testing.assert_array_equal(out, removed)


def test_a_speck_far_from_the_ghost_stays_unless_the_gate_reads_the_whole_scan():
    points, removed = scan_with(ghost=True, speck_azimuth=60)
    near = gated(points, removed, RegionGate(min_size=100, near_steps=10, unit="points"), step_deg=0.3)
    assert near[removed].sum() == 900                  # the ghost goes, the speck 50 degrees off stays
    anywhere = gated(points, removed, RegionGate(min_size=100, near_steps=None, unit="points"), step_deg=0.3)
    np.testing.assert_array_equal(anywhere, removed)


def test_nothing_flagged_gives_nothing_removed_and_the_step_is_estimated_when_not_given():
    points, removed = scan_with(ghost=True, speck_azimuth=60)
    assert not gated(points, np.zeros(len(points), bool), RegionGate(min_size=100, near_steps=10, unit="points")).any()
    assert gated(points, removed, RegionGate(min_size=100, near_steps=10, unit="points")).sum() >= 900


def test_a_gate_in_square_degrees_judges_a_region_by_the_solid_angle_it_covers():
    # The ghost: 900 returns at 0.3 degrees, 81 square degrees; the speck 16 returns, 1.44.
    points, removed = scan_with(ghost=True, speck_azimuth=60)
    out = gated(points, removed, RegionGate(min_size=50, near_steps=10, unit="deg2"), step_deg=0.3)
    assert out[removed].sum() == 900
    assert not gated(points, removed, RegionGate(min_size=100, near_steps=10, unit="deg2"), step_deg=0.3).any()


def test_gated_scores_fall_just_below_the_threshold_so_that_the_threshold_gives_the_gates_choice():
    points, removed = scan_with(ghost=False, speck_azimuth=60)
    scores = np.where(removed, 0.9, 0.1).astype(np.float32)
    out, kept = gate_scores(points, scores, 0.35, RegionGate(min_size=30, unit="deg2"))
    assert kept == removed.sum() == 16
    assert not (out >= 0.35).any() and (out[removed] > 0.3499).all()
    np.testing.assert_array_equal(out[~removed], scores[~removed])
    points, removed = scan_with(ghost=True, speck_azimuth=60)
    scores = np.where(removed, 0.9, 0.1).astype(np.float32)
    out, kept = gate_scores(points, scores, 0.35, RegionGate(min_size=30, unit="deg2"))
    assert kept == 0 and out is scores


def test_at_a_threshold_of_zero_what_the_gate_keeps_is_still_below_it():
    speck = patch(60, 0, 4, 0.3, 25.0)                  # 16 returns, 1.44 square degrees
    scores = np.zeros(len(speck), dtype=np.float32)
    out, kept = gate_scores(speck, scores, 0.0, RegionGate(min_size=30, unit="deg2"), step_deg=0.3)
    assert kept == len(speck) and not (out >= 0.0).any()


def test_a_region_across_the_azimuths_seam_is_one_region():
    step = 0.3
    seam = patch(180 - 10 * step, 0, 20, step, 15.0)      # azimuths 177..183 degrees: -180 is +180
    assert set(region_sizes(seam, step)) == {400}


def test_the_step_from_the_maps_returns_per_pixel_is_the_step_from_the_points():
    from model.projection import layerwise_nearest_map

    points = full_scan(0.35)
    layer_map = layerwise_nearest_map(points, 128, 256, np.geomspace(2.0, 160.0, 32))
    assert step_from_counts(layer_map.count) == pytest.approx(angular_step_deg(points), rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_components_are_scipys_on_random_graphs(seed):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from model.ghost_regions import component_roots

    rng = np.random.default_rng(seed)
    nodes = 3000
    src, dst = rng.integers(0, nodes, 2500), rng.integers(0, nodes, 2500)
    roots = component_roots(nodes, src, dst)
    _, theirs = connected_components(coo_matrix((np.ones(len(src)), (src, dst)), shape=(nodes, nodes)), directed=False)
    # The same partition: each of our components is one of theirs and the other way round.
    pairs = np.unique(np.column_stack([roots, theirs]), axis=0)
    assert len(pairs) == len(np.unique(roots)) == len(np.unique(theirs))
    assert np.all(roots <= np.arange(nodes))


def test_a_long_thin_region_is_one_component():
    from model.ghost_regions import component_roots

    chain = np.arange(9999)
    roots = component_roots(10000, chain[::-1], chain[::-1] + 1)   # a path, listed from its far end
    assert np.all(roots == 0)


def scored_scan(step: float = 0.3):
    """Background returns (score 0.1); a 900-return ghost whose 20 x 30 body scores 0.7 and whose
    10 x 30 fringe, beside it, scores 0.4; a 900-return region the model is half sure of (0.4)
    elsewhere. The gate below tests regions of 100 returns or more."""
    background = patch(-150, -20, 40, step, 12.0)
    ghost = patch(0, 0, 30, step, 25.0)
    fringe_rows = np.arange(len(ghost)) >= 600          # the patch's last ten rows of elevation
    unsure = patch(60, 0, 30, step, 25.0)
    points = np.concatenate([background, ghost, unsure])
    scores = np.concatenate([np.full(len(background), 0.1), np.where(fringe_rows, 0.4, 0.7),
                             np.full(len(unsure), 0.4)]).astype(np.float32)
    return points, scores, len(background), len(ghost)


def test_with_a_core_margin_a_ghosts_fringe_goes_with_its_core_and_a_region_without_a_core_stays():
    points, scores, b, g = scored_scan()
    plain = RegionGate(min_size=100, near_steps=None, unit="points")
    cored = plain.model_copy(update={"core_margin": 0.2})
    without, _ = gate_scores(points, scores, 0.35, plain, step_deg=0.3)
    assert (without >= 0.35).sum() == 1800                      # ghost, fringe and the unsure region
    gated_scores, kept = gate_scores(points, scores, 0.35, cored, step_deg=0.3)
    removed = gated_scores >= 0.35
    assert removed[b:b + g].all() and not removed[:b].any()     # the ghost with its fringe
    assert not removed[b + g:].any() and kept == 900            # the region with no core at 0.55


def test_with_a_core_margin_a_scan_whose_cores_are_specks_keeps_everything():
    points, scores, b, g = scored_scan()
    scores[b:b + g][scores[b:b + g] == np.float32(0.7)] = 0.4
    scores[b:b + 9] = 0.7                                        # a core of 9 returns only
    cored = RegionGate(min_size=100, near_steps=None, unit="points", core_margin=0.2)
    gated_scores, kept = gate_scores(points, scores, 0.35, cored, step_deg=0.3)
    assert not (gated_scores >= 0.35).any() and kept == 1800


def test_the_core_level_is_the_threshold_plus_the_margin_capped_below_one():
    cored = RegionGate(min_size=30, core_margin=0.2)
    assert core_level(0.35, cored) == pytest.approx(0.55)
    assert core_level(0.9, cored) == pytest.approx(CORE_CAP)
    assert core_level(0.97, cored) == pytest.approx(0.97)
    assert core_level(0.35, RegionGate(min_size=30)) == 0.35
