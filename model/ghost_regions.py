"""The region gate: a point is removed only as part of a ghost region, not as a speck on its own.

A ghost is a copy of a real surface seen in a reflector: the points a scanner records there form
one region, hundreds to hundreds of thousands of returns, neighbours of each other at the
scanner's angular step and at about the same range. The real points a model wrongly removes in a
scan with no reflector at all come in specks: a few to a hundred returns at the edge of a pole or
a column, the far street seen past it (docs/RESULTS.md, "Real streets seen past poles"). So the
points the scores flag are linked into regions (two flagged points are neighbours when their
directions lie within REGION_LINK_STEPS of the scanner's step and their ranges within
REGION_RANGE_SHARE of each other), and a region of fewer than `min_points` points stays in the
scan unless it lies within `near_steps` of a region that large: a ghost's fringe beside its body
goes with it, a speck alone stays.

The scanner's step is read from the scan itself (angular_step_deg): the returns per pixel of a
coarse panorama, so it needs nothing the file may not have.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

REGION_LINK_STEPS = 2.5
REGION_RANGE_SHARE = 0.05
# Neighbours looked at per flagged point: a radius graph would list every pair (tens per point on
# a dense ghost); the nearest few within the radius link the same regions at a bounded cost.
LINK_NEIGHBOURS = 8
# The panorama the step is read from: 1.4-degree pixels hold tens of returns at any real step.
STEP_PANORAMA = (128, 256)


@dataclass(frozen=True)
class RegionGate:
    min_size: float
    near_steps: float | None     # None: a scan keeps its specks only where it has a large region at all
    # "points": returns in the region; "deg2": the solid angle it covers (returns x step squared),
    # the same for one ghost whether the scanner sampled it at 0.15 or at 0.5 degrees.
    unit: str = "points"

    def large(self, sizes: np.ndarray, step_deg: float) -> np.ndarray:
        return (sizes * step_deg ** 2 if self.unit == "deg2" else sizes) >= self.min_size

    def describe(self) -> str:
        near = "anywhere in the scan" if self.near_steps is None else f"within {self.near_steps:g} steps"
        unit = "points" if self.unit == "points" else "square degrees"
        return f"regions of >= {self.min_size:g} {unit}, smaller ones {near} of one"


def angular_step_deg(points: np.ndarray) -> float:
    """The scanner's angular step, from the mean number of returns per pixel of a coarse panorama."""
    rows, cols = STEP_PANORAMA
    xyz = np.asarray(points[:, :3], dtype=np.float64)
    rng = np.linalg.norm(xyz, axis=1)
    valid = rng > 0
    xyz, rng = xyz[valid], rng[valid]
    if len(rng) == 0:
        return 180.0 / rows
    azimuth = np.arctan2(xyz[:, 1], xyz[:, 0])
    elevation = np.arcsin(np.clip(xyz[:, 2] / rng, -1.0, 1.0))
    col = np.clip(((azimuth + np.pi) / (2 * np.pi) * cols).astype(np.int64), 0, cols - 1)
    row = np.clip(((np.pi / 2 - elevation) / np.pi * rows).astype(np.int64), 0, rows - 1)
    counts = np.bincount(row * cols + col, minlength=rows * cols).reshape(rows, cols)
    # Pixels inside the scanned area (their four neighbours have returns too), so that the edges of
    # the field of view and of the sky do not count; their mean, because at coarse steps a pixel
    # holds a whole number of rows and columns (2 or 3 at 0.5 degrees) and the median is one of
    # them; returns beyond 1.5 x the median (several echoes through glass) left out.
    occupied = counts > 0
    inside = occupied.copy()
    inside[1:-1] &= occupied[:-2] & occupied[2:]
    inside &= np.roll(occupied, 1, axis=1) & np.roll(occupied, -1, axis=1)
    per_pixel = counts[inside] if inside.any() else counts[occupied]
    per_pixel = per_pixel[per_pixel <= 1.5 * np.median(per_pixel)]
    return float(180.0 / rows / np.sqrt(per_pixel.mean()))


def region_coordinates(points: np.ndarray, step_deg: float) -> np.ndarray:
    """(N, 4): the direction in units of the step, and the log range scaled so that a range share
    of REGION_RANGE_SHARE is as far as REGION_LINK_STEPS of angle."""
    xyz = np.asarray(points[:, :3], dtype=np.float64)
    rng = np.maximum(np.linalg.norm(xyz, axis=1), 1e-6)
    directions = xyz / rng[:, None] / np.radians(step_deg)
    log_range = np.log(rng) * (REGION_LINK_STEPS / REGION_RANGE_SHARE)
    return np.column_stack([directions, log_range])


def region_sizes(points: np.ndarray, step_deg: float) -> np.ndarray:
    """Per point, the number of points of the region it belongs to."""
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    coords = region_coordinates(points, step_deg)
    k = min(LINK_NEIGHBOURS + 1, n)
    dist, idx = cKDTree(coords).query(coords, k=k, distance_upper_bound=REGION_LINK_STEPS)
    dist, idx = dist.reshape(n, k), idx.reshape(n, k)
    linked = np.isfinite(dist)
    rows = np.repeat(np.arange(n), k)[linked.ravel()]
    cols = idx.ravel()[linked.ravel()]
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n, n))
    _, region = connected_components(graph, directed=False)
    return np.bincount(region)[region]


def kept_as_ghosts(flagged: np.ndarray, sizes: np.ndarray, gate: RegionGate, step_deg: float) -> np.ndarray:
    """Which of the flagged points (their coordinates and region sizes) the gate lets go."""
    large = gate.large(sizes, step_deg)
    small = ~large
    keep = large.copy()
    if large.any() and small.any():
        if gate.near_steps is None:
            keep[small] = True
        else:
            rng = np.maximum(np.linalg.norm(flagged, axis=1), 1e-6)[:, None]
            directions = flagged / rng
            dist, _ = cKDTree(directions[large]).query(
                directions[small], distance_upper_bound=np.radians(gate.near_steps * step_deg))
            keep[small] = np.isfinite(dist)
    return keep


def gated(points: np.ndarray, removed: np.ndarray, gate: RegionGate, step_deg: float | None = None) -> np.ndarray:
    """`removed` (a boolean mask of the scan's points) less the specks the gate keeps."""
    removed = np.asarray(removed, dtype=bool)
    where = np.flatnonzero(removed)
    out = np.zeros_like(removed)
    if len(where) == 0:
        return out
    step = angular_step_deg(points) if step_deg is None else step_deg
    flagged = np.asarray(points[where, :3], dtype=np.float64)
    out[where[kept_as_ghosts(flagged, region_sizes(flagged, step), gate, step)]] = True
    return out
