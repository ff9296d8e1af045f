"""bench.removed_where: which real points a model removes, and where they lie."""
import numpy as np
import pytest

from bench.removed_where import removed_where


def test_the_removed_real_points_are_located_by_range_elevation_and_floor():
    # A floor at z = -2 from 5 to 14 m and a wall at x = 10; ghosts count as removed but are not real.
    floor = np.column_stack([np.arange(5.0, 15.0), np.zeros(10), np.full(10, -2.0)])
    wall = np.column_stack([np.full(10, 10.0), np.zeros(10), np.linspace(-1.0, 3.0, 10)])
    ghost = np.array([[20.0, 0.0, 0.0]])
    xyz = np.vstack([floor, wall, ghost])
    labels = np.r_[np.zeros(20, bool), True]
    scores = np.zeros(21)
    scores[[7, 8, 9]] = 0.9      # the far floor: 12-14 m
    scores[20] = 0.9             # the ghost: found, not a real point lost
    figures = removed_where(xyz, labels, scores, 0.5)
    assert figures["real_removed"] == 3
    assert figures["real_removed_percent"] == pytest.approx(15.0)
    assert figures["on_floor_share"] == pytest.approx(1.0)
    low, median, high = figures["range_m_p5_p50_p95"]
    assert 12.0 < low < median < high < 14.2
    assert figures["elevation_deg_p5_p50_p95"][1] == pytest.approx(np.degrees(np.arctan2(-2.0, 13.0)))
    assert figures["largest_horizontal_range_m"] == pytest.approx(20.0)
    assert figures["scanner_above_floor_m"] == pytest.approx(2.0)


def test_a_scan_that_loses_nothing_has_no_locations():
    xyz = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, -1.0]])
    figures = removed_where(xyz, np.zeros(2, bool), np.array([0.1, 0.2]), 0.5)
    assert figures["real_removed"] == 0 and figures["real_removed_percent"] == 0.0
    assert "range_m_p5_p50_p95" not in figures
