"""The elevations a model was trained on, and keeping the points outside them away from it.

Every scan the shipped network learned from spans -40..+60 degrees of elevation (the generator's
scanner, model/synth/scanner.py), so the ERP rows above and below were always empty in training.
A scanner with a wider field of view (most phase-based ones cover -60..+90) fills them, and the
network then misreads the walls in between: a bare 20 x 3 m corridor scanned from 1.6 m over
-60..+90 lost 2-7 % of its points as "virtual", the same corridor cut to -40..+60 none
(`python -m bench.empty_room`, docs/RESULTS.md "Scanners with a wider field of view"). A model
therefore judges only the points inside the band it was trained on
(PipelineConfig.elevation_band_deg) and keeps the others unjudged, out of its map altogether.
"""
from __future__ import annotations

import numpy as np

# Added on both sides of the training scans' extent: the generator's pulses carry an angular
# jitter of up to 0.05 degrees (sigma), so a scan of the same field of view reaches a little
# beyond its nominal edge.
EDGE_MARGIN_DEG = 0.25


def elevations_deg(points: np.ndarray) -> np.ndarray:
    """Elevation of every point above the sensor's horizontal plane, degrees; 0 at the origin."""
    points = np.asarray(points)
    ranges = np.sqrt(np.einsum("ij,ij->i", points, points, dtype=np.float64))
    safe = np.where(ranges > 0.0, ranges, 1.0)
    return np.degrees(np.arcsin(np.clip(points[:, 2] / safe, -1.0, 1.0)))


def inside_band(points: np.ndarray, band: tuple[float, float] | None) -> np.ndarray | None:
    """Which points the model judges: a mask, or None when it judges them all (no band, the
    whole sphere, or every point inside). Points at the origin count as inside: projection
    drops them on its own and counts them."""
    if band is None or (band[0] <= -90.0 and band[1] >= 90.0) or not len(points):
        return None
    # z against r sin(edge), not arcsin per point, and in place: fresh 80 MB arrays at 10M points
    # cost more in page faults than the arithmetic.
    # Squared in float64 whatever the points' precision: float32 squares put points straight
    # overhead a rounding above their own range, outside a band that ends at +90.
    ranges = np.square(points[:, 0], dtype=np.float64)
    ranges += np.square(points[:, 1], dtype=np.float64)
    ranges += np.square(points[:, 2], dtype=np.float64)
    np.sqrt(ranges, out=ranges)
    z = points[:, 2]
    inside = z >= ranges * np.sin(np.radians(band[0]))
    inside &= z <= ranges * np.sin(np.radians(band[1]))
    return None if inside.all() else inside


def scans_extent(point_sets, pole_snap_deg: float = 0.0) -> tuple[float, float] | None:
    """The band that covers every point of the given clouds (sensor frames), widened by
    EDGE_MARGIN_DEG and kept within -90..+90; None for no points. An edge that comes within
    `pole_snap_deg` of a pole goes to the pole: scanners that reach the zenith put as many points
    in each of its last rows as in any other, and a band stopping short of it would leave them
    unjudged on every such scan (`with_training_band` passes one ERP row, the network's finest
    unit of elevation)."""
    low, high = np.inf, -np.inf
    for points in point_sets:
        if len(points):
            elevation = elevations_deg(points)
            low, high = min(low, float(elevation.min())), max(high, float(elevation.max()))
    if low > high:
        return None
    low, high = widened(low, high)
    return (-90.0 if low <= -90.0 + pole_snap_deg else low), (90.0 if high >= 90.0 - pole_snap_deg else high)


def widened(low: float, high: float) -> tuple[float, float]:
    """A field of view from `low` to `high` degrees as a band: EDGE_MARGIN_DEG wider on both
    sides, kept within -90..+90."""
    return max(-90.0, low - EDGE_MARGIN_DEG), min(90.0, high + EDGE_MARGIN_DEG)


def union(band: tuple[float, float] | None, other: tuple[float, float] | None) -> tuple[float, float] | None:
    """The smallest band holding both (None: no band known on that side)."""
    if band is None or other is None:
        return band or other
    return min(band[0], other[0]), max(band[1], other[1])


def outside_band_warning(outside: int, total: int, band: tuple[float, float]) -> str:
    return (f"{outside:,} of {total:,} points ({100 * outside / total:.1f} %) lie outside the elevations "
            f"{band[0]:+.1f}..{band[1]:+.1f} degrees the model was trained on: they are kept, unjudged "
            "(a reflection ghost there is not removed)")
