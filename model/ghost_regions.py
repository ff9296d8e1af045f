"""The region gate: a point is removed only as part of a ghost region, not as a speck on its own.

A ghost is a copy of a real surface seen in a reflector: the points a scanner records there form
one region, hundreds to hundreds of thousands of returns, neighbours of each other at the
scanner's angular step and at about the same range. The real points a model wrongly removes in a
scan with no reflector at all come in specks: a few to a hundred returns at the edge of a pole or
a column, the far street seen past it (docs/RESULTS.md, "Real streets seen past poles"). So the
points the scores flag are linked into regions (binned by direction, in cells of a few of the
scanner's steps, and by range; points in adjacent cells are neighbours), and a region smaller
than the gate's size (model.config.RegionGate: returns, or square degrees of azimuth x
elevation) stays in the scan unless it lies within `near_steps` of a region that large, or, with
no `near_steps`, unless the scan has one at all: a ghost's fringe goes with its body, a speck in a
scan with no ghost region stays.

With a core margin (RegionGate.core_margin, vpr-cpu-v44) the test is made on the points the
model is surer of, at the threshold plus the margin, and a region of the points at the threshold
goes whole when it holds such core points the test lets go: a ghost's fringe, scored just below
its body, goes with it; a region the model is only half sure of everywhere stays.

The scanner's step is read from the scan itself (angular_step_deg, step_from_counts): the returns
per pixel of a coarse panorama, so it needs nothing the file may not have.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from model.config import RegionGate

# Flagged points are binned in cells of REGION_CELL_STEPS of the scanner's step in elevation and
# azimuth and REGION_RANGE_SHARE in range (log); points in the same or adjacent cells are linked.
# Two neighbouring returns of one surface (one step apart, nearly the same range) always are; two
# returns more than 2 x REGION_CELL_STEPS apart never. A grid and not a tree: at 10M points a
# scan's flagged million took 4.5 s to link by their nearest neighbours, 0.2-0.3 s by cells.
REGION_CELL_STEPS = 2.0
REGION_RANGE_SHARE = 0.05
# The neighbour offsets of a cell (elevation, azimuth, range) that link it: half of the 26, the
# other half being the same pairs seen from the other cell.
_FORWARD = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) > (0, 0, 0)]
# A core's score is capped here, so that a threshold of 0.8 with a margin of 0.2 still has cores
# to find (the scores are probabilities; 1.0 itself is rare).
CORE_CAP = 0.95
# The panorama the step is read from: 1.4-degree pixels hold tens of returns at any real step.
STEP_PANORAMA = (128, 256)


def is_large(sizes: np.ndarray, step_deg: float, gate: RegionGate) -> np.ndarray:
    """Per flagged point, whether its region is as large as the gate asks."""
    return (sizes * step_deg ** 2 if gate.unit == "deg2" else sizes) >= gate.min_size


def step_from_counts(counts: np.ndarray) -> float:
    """The scanner's angular step from the returns per pixel of an equirectangular panorama
    ((rows, cols), rows spanning 180 degrees; model.projection.LayerMap.count is one)."""
    rows = counts.shape[0]
    # Pixels inside the scanned area (their four neighbours have returns too), so that the edges of
    # the field of view and of the sky do not count; their mean, because at coarse steps a pixel
    # holds a whole number of rows and columns (2 or 3 at 0.5 degrees) and the median is one of
    # them; returns beyond 1.5 x the median (several echoes through glass) left out.
    occupied = counts > 0
    if not occupied.any():
        return 180.0 / rows
    inside = occupied.copy()
    inside[1:-1] &= occupied[:-2] & occupied[2:]
    inside &= np.roll(occupied, 1, axis=1) & np.roll(occupied, -1, axis=1)
    per_pixel = counts[inside] if inside.any() else counts[occupied]
    per_pixel = per_pixel[per_pixel <= 1.5 * np.median(per_pixel)]
    return float(180.0 / rows / np.sqrt(per_pixel.mean()))


def angular_step_deg(points: np.ndarray) -> float:
    """The scanner's angular step, from the mean number of returns per pixel of a coarse panorama
    (within 2.5 % of the true step on 92 ray-traced scans of 0.15-0.5 degrees)."""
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
    return step_from_counts(np.bincount(row * cols + col, minlength=rows * cols).reshape(rows, cols))


def region_cells(points: np.ndarray, step_deg: float, cell_steps: float = REGION_CELL_STEPS,
                 range_share: float = REGION_RANGE_SHARE) -> tuple[np.ndarray, int]:
    """Each point's cell (elevation row, azimuth column, log-range bin) and the number of azimuth
    columns (the azimuth wraps around)."""
    xyz = np.asarray(points[:, :3], dtype=np.float64)
    rng = np.maximum(np.linalg.norm(xyz, axis=1), 1e-6)
    cell = np.radians(step_deg * cell_steps)
    columns = max(1, int(np.ceil(2 * np.pi / cell)))
    # Columns of one azimuth width at every elevation: a scanner turns by the same azimuth step
    # at every elevation, so its neighbouring returns are half a column apart everywhere.
    col = np.minimum(((np.arctan2(xyz[:, 1], xyz[:, 0]) + np.pi) / cell).astype(np.int64), columns - 1)
    row = ((np.arcsin(np.clip(xyz[:, 2] / rng, -1.0, 1.0)) + np.pi / 2) / cell).astype(np.int64)
    depth = np.floor(np.log(rng) / range_share).astype(np.int64)
    return np.column_stack([row, col, depth - depth.min()]), columns


def region_labels(points: np.ndarray, step_deg: float, cell_steps: float = REGION_CELL_STEPS,
                  range_share: float = REGION_RANGE_SHARE) -> np.ndarray:
    """Per point, its region: the smallest cell index of the linked cells it lies in (ids are not
    consecutive; np.unique(..., return_inverse=True) makes them so). Cells of `cell_steps` of the
    scanner's step and `range_share` of range: the gate's own unless a bench asks for others."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    cells, columns = region_cells(points, step_deg, cell_steps, range_share)
    depth_span = int(cells[:, 2].max()) + 3

    def key(row, col, depth):
        return (row * columns + col) * depth_span + depth

    # Rows and depths shifted by one so that a neighbour one below the lowest stays non-negative.
    row, col, depth = cells[:, 0] + 1, cells[:, 1], cells[:, 2] + 1
    unique, point_cell = np.unique(key(row, col, depth), return_inverse=True)
    ur = unique // depth_span // columns
    uc = unique // depth_span % columns
    ud = unique % depth_span
    sources, targets = [], []
    for dr, dc, dd in _FORWARD:
        wanted = key(ur + dr, (uc + dc) % columns, ud + dd)
        at = np.minimum(np.searchsorted(unique, wanted), len(unique) - 1)
        hit = unique[at] == wanted
        sources.append(np.flatnonzero(hit))
        targets.append(at[hit])
    region = component_roots(len(unique), np.concatenate(sources), np.concatenate(targets))
    return region[point_cell.ravel()]


def region_sizes(points: np.ndarray, step_deg: float) -> np.ndarray:
    """Per point, the number of points of the region it belongs to."""
    region = region_labels(points, step_deg)
    if len(region) == 0:
        return region
    return np.bincount(region)[region]


def component_roots(nodes: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Per node, the smallest node of its connected component (edges src[i] - dst[i]).

    Hooking and pointer jumping in numpy rather than scipy's connected_components: importing
    scipy.sparse.csgraph takes 0.5-0.6 s, more than the gate itself at 10M points, and `vpr clean`
    pays it once per process. Each round hooks every edge's larger root onto its smaller one and
    then jumps pointers until every node points at a root; rounds needed grow with the log of a
    component's size, not its diameter."""
    parent = np.arange(nodes, dtype=np.int64)
    while True:
        low, high = np.minimum(parent[src], parent[dst]), np.maximum(parent[src], parent[dst])
        apart = low != high
        if not apart.any():
            return parent
        np.minimum.at(parent, high[apart], low[apart])
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped


def kept_as_ghosts(flagged: np.ndarray, sizes: np.ndarray, gate: RegionGate, step_deg: float) -> np.ndarray:
    """Which of the flagged points (their coordinates and region sizes) the gate lets go."""
    large = is_large(sizes, step_deg, gate)
    small = ~large
    keep = large.copy()
    if large.any() and small.any():
        if gate.near_steps is None:
            keep[small] = True
        else:
            from scipy.spatial import cKDTree   # only the gates measured in bench.region_gate

            rng = np.maximum(np.linalg.norm(flagged, axis=1), 1e-6)[:, None]
            directions = flagged / rng
            dist, _ = cKDTree(directions[large]).query(
                directions[small], distance_upper_bound=np.radians(gate.near_steps * step_deg))
            keep[small] = np.isfinite(dist)
    return keep


class Linked(NamedTuple):
    """Some of a scan's points linked into regions among themselves: their positions in the scan,
    their coordinates and their region labels (region_labels)."""
    where: np.ndarray
    xyz: np.ndarray
    region: np.ndarray


def linked(points: np.ndarray, mask: np.ndarray, step_deg: float) -> Linked:
    """The points in `mask` (a boolean mask of the scan's points), linked among themselves."""
    where = np.flatnonzero(mask)
    xyz = np.asarray(points[where, :3], dtype=np.float64)
    return Linked(where, xyz, region_labels(xyz, step_deg))


def gated_linked(regions: Linked, points_in_scan: int, gate: RegionGate, step_deg: float) -> np.ndarray:
    """gated() of points already linked: the mask of those the gate lets go."""
    out = np.zeros(points_in_scan, dtype=bool)
    if len(regions.where):
        sizes = np.bincount(regions.region)[regions.region]
        out[regions.where[kept_as_ghosts(regions.xyz, sizes, gate, step_deg)]] = True
    return out


def grown_linked(regions: Linked, seeds: np.ndarray) -> np.ndarray:
    """grown() of candidates already linked: those whose region holds a seed."""
    out = np.zeros_like(seeds)
    if len(regions.where) and seeds.any():
        region = regions.region
        out[regions.where[np.isin(region, region[seeds[regions.where]])]] = True
    return out


def gated(points: np.ndarray, removed: np.ndarray, gate: RegionGate, step_deg: float | None = None) -> np.ndarray:
    """`removed` (a boolean mask of the scan's points) less the specks the gate keeps."""
    removed = np.asarray(removed, dtype=bool)
    if not removed.any():
        return np.zeros_like(removed)
    step = angular_step_deg(points) if step_deg is None else step_deg
    return gated_linked(linked(points, removed, step), len(removed), gate, step)


def core_level(threshold: float, gate: RegionGate) -> float:
    """The score of a region's core: the threshold plus the gate's margin, but not above CORE_CAP
    (unless the threshold is), so that a high threshold still has cores to find."""
    if gate.core_margin is None:
        return threshold
    return min(threshold + gate.core_margin, max(threshold, CORE_CAP))


def grown(points: np.ndarray, candidates: np.ndarray, seeds: np.ndarray, step_deg: float) -> np.ndarray:
    """The candidate points (a mask) whose region, linked among the candidates alone, holds a seed
    (a mask within the candidates): a ghost's fringe below its core's scores goes with it."""
    if not candidates.any() or not seeds.any():
        return np.zeros_like(candidates)
    return grown_linked(linked(points, candidates, step_deg), seeds)


def gate_removed(points: np.ndarray, scores: np.ndarray, threshold: float, gate: RegionGate,
                 step_deg: float) -> np.ndarray:
    """The points the gate lets go at `threshold`: the size test on the core points, and with a
    core margin the regions at the threshold that hold the cores it lets go."""
    core = core_level(threshold, gate)
    removed = gated(points, scores >= core, gate, step_deg)
    if core > threshold:
        removed = grown(points, scores >= threshold, removed, step_deg)
    return removed


def gate_scores(points: np.ndarray, scores: np.ndarray, threshold: float, gate: RegionGate,
                step_deg: float | None = None) -> tuple[np.ndarray, int]:
    """The scores with the gate applied at `threshold`: a point the gate keeps gets the largest
    score below the threshold, so that `scores >= threshold` is what the gate removes. Returns
    the scores (a copy where any changed) and how many points the gate kept. `step_deg`: the
    scanner's step where the caller has it (step_from_counts of the map), else read here."""
    flagged = scores >= threshold
    if not flagged.any():
        return scores, 0
    step = angular_step_deg(points) if step_deg is None else step_deg
    kept = flagged & ~gate_removed(points, scores, threshold, gate, step)
    count = int(kept.sum())
    if count:
        scores = scores.copy()
        # Towards -1, not 0: at a threshold of 0 the next score below is negative, not 0 again.
        scores[kept] = np.nextafter(np.float32(threshold), np.float32(-1)).astype(scores.dtype)
    return scores, count


def gate_mapped_scores(points: np.ndarray, scores: np.ndarray, threshold: float, gate: RegionGate,
                       layer_map) -> tuple[np.ndarray, int]:
    """gate_scores for points already projected to `layer_map` (model.projection.LayerMap): the
    scanner's step from its returns per pixel, without a second projection. What `vpr clean` and
    `vpr evaluate` (model.method_scores) both run."""
    return gate_scores(points, scores, threshold, gate, step_from_counts(layer_map.count))
