"""The per-point refinement head: classifies each input point, not each cell.

A cell holds one sampled return; every point of its pixel near that layer inherits its label, which
caps what the paper's unprojection can reach (DESIGN.md, "The ceiling of the representation"). In
the spirit of RangeNet++'s range-aware post-processing, this head looks at each point's own range
against the sampled ranges of its pixel's layers and of the eight neighbouring pixels, the cell
probabilities there, and the network's last features at its cell, and predicts the point's label.
It is trained on per-point labels with the network frozen.

Heads trained since vpr-cpu-v4 also read the reflection geometry of each point directly
(`mirror_columns`): where its mirror image across its pixel's first surface lies, and whether the
scan has a return there. The trained network barely uses the ray paths (perturbing every normal
costs the v3 model 0.007 F1, docs/RESULTS.md), so the head is given the evidence in plain form.
The head's `mirror` number says which version of these columns it was trained on (MIRROR_COLUMNS).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from model.projection import LayerMap, angles_to_pixels
from model.ray_paths import reflect
from model.unprojection import SortedPointLayers, layer_cumsum, own_layer_mean

NEIGHBOUR_OFFSETS = [(du, dv) for dv in (-1, 0, 1) for du in (-1, 0, 1) if (du, dv) != (0, 0)]
GEOMETRY_FEATURES = 14 + 3 * len(NEIGHBOUR_OFFSETS)
# Versions of the mirror columns, and how many each gives. 1 (vpr-cpu-v4): the image of a point is
# taken along its pixel's first-surface ray, which at 1.4 degree pixels puts it up to decimetres off
# at 20 m. 2: the point itself is reflected in the first surface's plane (exact for a planar
# reflector); the free space is also read at the image's own pixel, not only the 3 x 3 best, and a
# pixel without a return (sky) counts as free. 3: version 2's, plus for first returns (a mirror's
# ghosts: a mirror gives no return) an enclosure column and the image columns in the plane of a
# nearer surface around the pixel (wall_planes). 4: version 3's, plus for points behind their
# first surface how near they lie to the plane of a first surface around their pixel (seen_planes).
MIRROR_COLUMNS = {1: 4, 2: 5, 3: 11, 4: 13}
MIRROR_VERSION = 2            # what heads are trained with now
MIRROR_FEATURES = MIRROR_COLUMNS[MIRROR_VERSION]
# The columns of point_features that are the network's cell probabilities, by position among the
# GEOMETRY_FEATURES (own-layer mean, the Eq. 5 cell, the layers below and above, the pixel's most
# likely layer, then each neighbour's probability); the network's cell features follow all others.
PROBABILITY_COLUMNS = (5, 7, 9, 11, 13) + tuple(14 + 3 * k + 1 for k in range(len(NEIGHBOUR_OFFSETS)))
# What a head that reads the intensity gets (model.vote.IntensityTables.head_columns): the point's
# rank, its pixel's nearest return's and mean rank, and its mirror image's four columns.
HEAD_INTENSITY_FEATURES = 7
# A return less than this behind its pixel's first one is taken as the same surface (as the ray
# paths' min_span): it has no mirror image to look for.
MIRROR_MIN_DEPTH = 0.5
# wall_planes: how far out (pixels) and in which directions (opposite ones paired) a nearer
# surface is looked for, and in how many axes a pixel must have one on both sides to be a hole.
WALL_SEARCH_PIXELS = (2, 4, 8, 16, 32)
WALL_DIRECTIONS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1))
WALL_MIN_AXES = 2
# seen_planes: the pixels around a pixel whose first surfaces are read, by distance (pixels) in
# the eight directions of WALL_DIRECTIONS; a column for the nearest ring, one for all of them.
SEEN_PLANE_PIXELS = (1, 2, 3)


def _clip_gap(gap: np.ndarray, scale: float = 2.0) -> np.ndarray:
    """Range differences squashed to [-1, 1]: what matters is near or far, within metres. In
    float32 (numpy's float32 tanh is several times faster than float64's, and the features are
    float32 anyway); +-inf (nothing there) gives +-1, NaN gives 0."""
    squashed = np.tanh(np.multiply(gap, np.float32(1.0 / scale), dtype=np.float32))
    return np.nan_to_num(squashed, copy=False)


@dataclass(frozen=True)
class MapTables:
    """Per-map arrays every point reads: the layers' running sums and each pixel's highest cell.
    Computed once per map by a caller that scores it in chunks."""

    cumulative: np.ndarray   # (L + 1, H * W), layer_cumsum(prob)
    pixel_max: np.ndarray    # (H * W,)

    @classmethod
    def of(cls, prob: np.ndarray) -> "MapTables":
        return cls(layer_cumsum(prob), prob.max(axis=0).reshape(-1))


@dataclass(frozen=True)
class MirrorGeometry:
    """Per pixel, the plane a later return of that pixel would have been reflected in: the first
    surface's point and its normal (the ray paths' p_1 and n)."""

    surface: np.ndarray   # (H * W, 3) float64, sensor frame
    normals: np.ndarray   # (H * W, 3) unit, 0 where the pixel has no return
    points: np.ndarray    # (M, 3) float32 the kept points in the map's sorted order
    scanned_row: np.ndarray   # (H,) bool rows with any return: the rows the scanner covered
    version: int = MIRROR_VERSION   # one of MIRROR_COLUMNS (load_bundle refuses others)

    @classmethod
    def of(cls, prepared, version: int = MIRROR_VERSION) -> "MirrorGeometry":
        return cls(prepared.surface.points.reshape(-1, 3), prepared.normals.reshape(-1, 3), prepared.points,
                   (prepared.layer_map.t_min > 0).any(axis=1), version)


def reflect_points(points: np.ndarray, plane_points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Each point mirrored in the plane through its plane point with its unit normal (row-wise)."""
    return points - (2.0 * np.einsum("ij,ij->i", points - plane_points, normals))[:, None] * normals


def mirror_columns(layer_map: LayerMap, layers: SortedPointLayers, mirror: MirrorGeometry) -> list[np.ndarray]:
    """MIRROR_COLUMNS[mirror.version] columns: is there a return where the point would really be,
    were it a reflection?

    A return x behind its pixel's first surface p_1 (normal n), if virtual, is the image of a real
    point q = x - 2 ((x - p_1) . n) n, its reflection in that plane (version 1 took
    q = p_1 + s r_bar, s = ||x|| - ||p_1||, r_bar the pixel's ray reflected in n: Eq. 3-4). At q's
    pixel and its eight neighbours we look for a sampled return at q's range, in the layers whose
    reference distances bracket it (a layer samples the return nearest its distance, so a return
    at that range is in one of them: 27 lookups, not 9 x L), and at the first surface there: in
    front of q (the view to q is blocked, nothing known), or behind it (the scanner saw through q:
    nothing is there, so the point is not an image). Columns: the point has a mirror image;
    the gap to the nearest return at q's range, squashed at 1 m and at 0.25 m; the free space
    beyond q, the most over the 3 x 3 pixels. Version 2 adds the free space at q's own pixel, and
    counts a pixel without a return, in a row the scanner covered, as seen through to any range.
    Version 3 adds six for first returns, which have no surface in front: an enclosure, and the
    same five image columns in the plane of a surface around them (wall_planes). Version 4 adds
    two for points behind their first surface: their distance to the nearest plane of a first
    surface around their pixel, over the eight neighbours and over three pixels out, squashed at
    0.5 m (seen_planes; 0 for first returns, which lie in their own pixel's).
    """
    flat_t_min = layer_map.t_min.reshape(-1)
    depth = layers.range - flat_t_min[layers.pixel]
    columns = [np.zeros(depth.size, dtype=np.float32) for _ in range(MIRROR_COLUMNS[mirror.version])]
    # Only points behind their first surface have an image; most candidates are first returns,
    # and skipping them is most of this function's cost saved. The others' columns stay 0.
    behind = np.flatnonzero(depth > MIRROR_MIN_DEPTH)
    if behind.size:
        pix = layers.pixel[behind]
        first, normal = mirror.surface[pix], mirror.normals[pix]
        if mirror.version == 1:
            rays = first / np.maximum(np.linalg.norm(first, axis=1, keepdims=True), 1e-9)
            image = first + depth[behind, None] * reflect(rays, normal)
        else:
            image = reflect_points(mirror.points[layers.position[behind]].astype(np.float64), first, normal)
        values = _image_values(layer_map, mirror, image)
        for column, value in zip(columns, values):   # the first 4 (version 1) or 5 columns
            column[behind] = value
    if mirror.version >= 3:
        _wall_mirror_columns(layer_map, layers, mirror, depth, columns[MIRROR_COLUMNS[2]:MIRROR_COLUMNS[3]])
    if mirror.version >= 4 and behind.size:
        for column, distance in zip(columns[MIRROR_COLUMNS[3]:], seen_planes(layer_map, layers, mirror, behind)):
            column[behind] = _clip_gap(distance, 0.5)
    return columns


def seen_planes(layer_map: LayerMap, layers: SortedPointLayers, mirror: MirrorGeometry,
                rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For the points `rows` (indices into `layers`; points behind their pixel's first surface):
    the distance (m) from each to the nearest plane of a first surface around its
    pixel, over the eight neighbours, and over SEEN_PLANE_PIXELS in eight directions; inf where
    none has a return.

    A real surface seen past the edge of a nearer object (a far facade beside a pole, a tree, a
    column, at grazing angles several surfaces to a pixel) is the first surface of a pixel next
    to it: it lies in that pixel's plane. A ghost lies behind its reflector, which is what its
    neighbours see first, so it lies in none of their planes, unless it is the image of a surface
    square to the reflector (a pavement's image in a storefront lies in the pavement's own
    plane), which the head weighs with the rest. Reflector-free street scans lost real
    points of the first kind (docs/RESULTS.md)."""
    _, h, w = layer_map.ranges.shape
    pad = max(SEEN_PLANE_PIXELS)
    # Each pixel's plane as (normal, -offset), float32, in a table padded by `pad` pixels: columns
    # wrapped around (the scan is a full turn), rows above and below NaN like a pixel without a
    # return (a zero normal), which np.fmin passes over. One take (several times faster than fancy
    # indexing) and one dot product a lookup.
    has_plane = (layer_map.t_min.reshape(-1) > 0) & (np.abs(mirror.normals).sum(axis=1) > 0)
    planes = np.full((h * w, 4), np.nan, dtype=np.float32)
    planes[has_plane, :3] = mirror.normals[has_plane]
    planes[has_plane, 3] = -np.einsum("ij,ij->i", mirror.surface[has_plane], mirror.normals[has_plane])
    planes = planes.reshape(h, w, 4)
    planes = np.concatenate([planes[:, -pad:], planes, planes[:, :pad]], axis=1)
    padded_w = w + 2 * pad
    nan_rows = np.full((pad, padded_w, 4), np.nan, dtype=np.float32)
    table = np.concatenate([nan_rows, planes, nan_rows]).reshape(-1, 4)
    points = np.ones((rows.size, 4), dtype=np.float32)
    points[:, :3] = mirror.points[layers.position[rows]]
    pix = layers.pixel[rows]
    here = (pix // w + pad) * padded_w + pix % w + pad
    nearest = np.full(rows.size, np.inf, dtype=np.float32)
    rings = []
    for distance in SEEN_PLANE_PIXELS:
        for du, dv in WALL_DIRECTIONS:
            gap = np.abs(np.einsum("ij,ij->i", points, table.take(here + (dv * distance * padded_w + du * distance), axis=0)))
            np.fmin(nearest, gap, out=nearest)
        rings.append(nearest.copy())
    return rings[0], rings[-1]


def wall_planes(layer_map: LayerMap, mirror: MirrorGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, a surface around it that a mirror set into it would lie in.

    A mirror gives no return of its own, so a ghost in it is its pixel's first return, with no
    surface in front to reflect it in (mirror_columns' first versions skip it). Mirrors in walls
    and cabinets sit in a surface the ghost lies behind: walking out from the pixel in eight
    directions (2 to 32 pixels), the first pixel whose first surface's plane has this pixel's
    first return more than MIRROR_MIN_DEPTH on its far side (from the scanner). A plane, not a
    range: a wall seen at a slant is nearer on one side, but its points lie in each other's
    plane. Returns the pixel whose surface gives the plane (the nearest such, -1 where none) and
    in how many of the four axes the pixel has one on both sides (a hole in a surface has 2 or
    more: a mirror, a window, a doorway; past the edge of a building, 1)."""
    _, h, w = layer_map.ranges.shape
    t_min = layer_map.t_min.reshape(-1)
    here = np.flatnonzero(t_min > 0)
    v, u = here // w, here % w
    own = mirror.surface[here]
    found = np.zeros((len(WALL_DIRECTIONS), here.size), dtype=bool)
    plane_pixel = np.full(h * w, -1, dtype=np.int64)
    chosen = np.full(here.size, -1, dtype=np.int64)
    for distance in WALL_SEARCH_PIXELS:
        for d, (du, dv) in enumerate(WALL_DIRECTIONS):
            nv = v + dv * distance
            q = np.clip(nv, 0, h - 1) * w + (u + du * distance) % w
            point, normal = mirror.surface[q], mirror.normals[q]
            # Oriented towards the scanner (at the origin), so that behind is negative.
            facing = np.where(np.einsum("ij,ij->i", point, normal) > 0, -1.0, 1.0)
            behind = -facing * np.einsum("ij,ij->i", own - point, normal)
            plane = (nv >= 0) & (nv < h) & (t_min[q] > 0) & (behind > MIRROR_MIN_DEPTH) & ~found[d]
            found[d] |= plane
            take = plane & (chosen < 0)
            chosen[take] = q[take]
    plane_pixel[here] = chosen
    enclosed = np.zeros(h * w, dtype=np.int64)
    enclosed[here] = sum((found[2 * axis] & found[2 * axis + 1]).astype(np.int64) for axis in range(4))
    return plane_pixel, enclosed


def _wall_mirror_columns(layer_map: LayerMap, layers: SortedPointLayers, mirror: MirrorGeometry,
                         depth: np.ndarray, out: list[np.ndarray]) -> None:
    """Version 3's columns for first returns (filled into `out`): the pixel's enclosure (axes of
    wall_planes / 4), and, where it is a hole in a surface (2 axes or more), the image columns of
    the point reflected in that surface's plane."""
    plane_pixel, enclosed = wall_planes(layer_map, mirror)
    first_return = depth <= MIRROR_MIN_DEPTH
    pix = layers.pixel
    out[0][first_return] = enclosed[pix[first_return]] / np.float32(4.0)
    hole = np.flatnonzero(first_return & (enclosed[pix] >= WALL_MIN_AXES))
    if hole.size == 0:
        return
    plane = plane_pixel[pix[hole]]
    image = reflect_points(mirror.points[layers.position[hole]].astype(np.float64), mirror.surface[plane],
                           mirror.normals[plane])
    for column, value in zip(out[1:], _image_values(layer_map, mirror, image)):
        column[hole] = value


def _image_values(layer_map: LayerMap, mirror: MirrorGeometry, image: np.ndarray,
                  nearest_cell: bool = False) -> list[np.ndarray]:
    """The image columns of mirror_columns for mirror images q (K, 3): has an image; the gap from
    q's range to the nearest return at q's pixel and its eight neighbours (in the layers
    bracketing q's range), squashed at 1 m and at 0.25 m; the most free space beyond q over those
    pixels; and (version 2 on) the free space at q's own pixel. `nearest_cell`: also, last, the
    flat cell (layer * H * W + pixel) of that nearest return, -1 where there is none."""
    num_layers, h, w = layer_map.ranges.shape
    hw = h * w
    flat_rng, flat_valid, flat_t_min = layer_map.ranges.ravel(), layer_map.valid.ravel(), layer_map.t_min.reshape(-1)
    image_range = np.linalg.norm(image, axis=1)
    safe = np.maximum(image_range, 1e-9)
    u, v = angles_to_pixels(np.arctan2(image[:, 1], image[:, 0]),
                            np.arcsin(np.clip(image[:, 2] / safe, -1.0, 1.0)), h, w)
    above = np.searchsorted(layer_map.ref_dists, image_range)
    image_range = image_range.astype(np.float32)   # the lookups below compare with float32 maps
    nearest_gap = np.full(len(image), np.inf, dtype=np.float32)
    nearest = np.full(len(image), -1, dtype=np.int64) if nearest_cell else None
    free_space = np.full(len(image), -np.inf, dtype=np.float32)
    own_free = free_space
    for dv in (-1, 0, 1):
        nv = v + dv
        inside = (nv >= 0) & (nv < h)
        row = np.clip(nv, 0, h - 1) * w
        for du in (-1, 0, 1):
            cell = row + (u + du) % w
            for layer in (above - 1, above, above + 1):
                flat = np.clip(layer, 0, num_layers - 1) * hw + cell
                ok = inside & flat_valid.take(flat)
                gap = np.where(ok, np.abs(flat_rng.take(flat) - image_range), np.float32(np.inf))
                if nearest is not None:
                    nearest = np.where(gap < nearest_gap, flat, nearest)
                nearest_gap = np.minimum(nearest_gap, gap)
            t_min = flat_t_min.take(cell)
            if mirror.version >= 2:
                # No return in a row the scanner covered: the pulse found nothing within its range
                # (sky, open space), so the scanner saw through q. Rows it never covered say nothing.
                t_min = np.where((t_min == 0) & mirror.scanned_row[np.clip(nv, 0, h - 1)], np.float32(np.inf), t_min)
            free = np.where(inside & (t_min > 0), t_min - image_range, np.float32(-np.inf))
            free_space = np.maximum(free_space, free)
            if du == dv == 0:
                own_free = free
    values = [np.ones(len(image), dtype=np.float32), _clip_gap(nearest_gap, 1.0), _clip_gap(nearest_gap, 0.25),
              _clip_gap(free_space, 2.0)]
    if mirror.version >= 2:
        values.append(_clip_gap(own_free, 2.0))
    if nearest is not None:
        values.append(nearest)
    return values


def point_features(layer_map: LayerMap, layers: SortedPointLayers, prob: np.ndarray,
                   cell_features: np.ndarray | None = None, tables: MapTables | None = None,
                   mirror: MirrorGeometry | None = None, brightness=None,
                   min_range_m: float = 0.0) -> np.ndarray:
    """(M, GEOMETRY_FEATURES [+ MIRROR_FEATURES] [+ HEAD_INTENSITY_FEATURES] + C) float32 features
    for the kept points, in the map's sorted order (a transposed view of a feature-major array).

    `prob` is (L, H, W); `cell_features` (T, H, W, C) the network's last tokens (T = L / layer
    group: a point reads the token of its nearest sampled layer), or None; `tables` the map's
    MapTables (computed here when not given); `mirror` the map's MirrorGeometry, for heads that
    read `mirror_columns` (None: heads trained before them); `brightness` the map's
    model.vote.IntensityTables, for a head that reads the intensity (its `head_columns`);
    `min_range_m` the head's floor under the range column (RefinementHead.min_range_m).
    """
    tables = tables or MapTables.of(prob)
    num_layers, h, w = prob.shape
    hw = h * w
    # Gathers by flat index (layer * H * W + pixel) into the raveled maps: np.take on one index
    # array is several times faster than 2-D fancy indexing, and each index serves three maps.
    flat_prob, flat_rng, flat_valid = prob.ravel(), layer_map.ranges.ravel(), layer_map.valid.ravel()
    # float32 throughout: mixing in the float64 ranges would double every column's arithmetic.
    pix, rng = layers.pixel, layers.range.astype(np.float32)
    t_min = layer_map.t_min.reshape(-1)[pix]
    t_max = layer_map.t_max.reshape(-1)[pix]
    below = np.clip(layers.below, 0, num_layers - 1) * hw + pix
    above = np.clip(layers.above, 0, num_layers - 1) * hw + pix
    eq5_layer_start = layers.eq5 * hw
    eq5 = eq5_layer_start + pix
    has_below = (layers.below >= 0).astype(np.float32)
    has_above = (layers.above < num_layers).astype(np.float32)

    columns = [
        np.maximum(rng, np.float32(min_range_m)) * np.float32(1 / 50.0),
        _clip_gap(rng - t_min, 10.0),
        _clip_gap(t_max - rng, 10.0),
        np.log1p(layer_map.count.reshape(-1)[pix], dtype=np.float32) * np.float32(1 / 3.0),
        (layers.own_count > 0).astype(np.float32),
        own_layer_mean(layer_map, prob, layers, tables.cumulative),
        _clip_gap(np.abs(flat_rng.take(layers.nearest * hw + pix) - rng)),
        flat_prob.take(eq5),
        _clip_gap(flat_rng.take(eq5) - rng),
        has_below * flat_prob.take(below),
        has_below * _clip_gap(rng - flat_rng.take(below)),
        has_above * flat_prob.take(above),
        has_above * _clip_gap(flat_rng.take(above) - rng),
        tables.pixel_max.take(pix),   # the pixel's most likely layer
    ]
    u, v = pix % w, pix // w
    for du, dv in NEIGHBOUR_OFFSETS:
        nv = v + dv
        inside = (nv >= 0) & (nv < h)
        nb = eq5_layer_start + np.clip(nv, 0, h - 1) * w + (u + du) % w
        ok = inside & flat_valid.take(nb)
        columns += [ok.astype(np.float32),
                    ok * flat_prob.take(nb),
                    ok * _clip_gap(flat_rng.take(nb) - rng)]
    if mirror is not None:
        columns += mirror_columns(layer_map, layers, mirror)
    if brightness is not None:
        columns += list(brightness.head_columns(layers.position).T)
    extra = 0 if cell_features is None else cell_features.shape[-1]
    # Filled feature-major (each column a contiguous row) and handed over transposed: stacking
    # 40-odd columns point-major is a strided copy that cost more than computing them.
    feats = np.empty((len(columns) + extra, pix.size), dtype=np.float32)
    for row, column in enumerate(columns):
        feats[row] = column
    if cell_features is not None:
        num_tokens = cell_features.shape[0]
        flat_cells = cell_features.reshape(num_tokens, h * w, -1)
        token = layers.nearest // (num_layers // num_tokens)
        feats[len(columns):] = flat_cells[token, pix].T
    feats = feats.T
    return feats


def network_columns(in_features: int, mirror: int, intensity: bool) -> np.ndarray:
    """The positions, among a head's `in_features` input columns, of what the network gives (its
    cell probabilities and its cell features), for a head reading mirror columns of version
    `mirror` (0: none) and, with `intensity`, the intensity columns; the rest is geometry."""
    first_cell = _first_intensity_column(mirror) + (HEAD_INTENSITY_FEATURES if intensity else 0)
    return np.array(list(PROBABILITY_COLUMNS) + list(range(first_cell, in_features)), dtype=np.int64)


def intensity_columns(mirror: int) -> np.ndarray:
    """The positions of the HEAD_INTENSITY_FEATURES columns of a head that reads the intensity and
    mirror columns of version `mirror` (0: none): after the geometry and mirror columns."""
    first = _first_intensity_column(mirror)
    return np.arange(first, first + HEAD_INTENSITY_FEATURES, dtype=np.int64)


def _first_intensity_column(mirror: int) -> int:
    """Where the columns after the geometry and the mirror columns (version `mirror`) begin."""
    return GEOMETRY_FEATURES + (MIRROR_COLUMNS[mirror] if mirror else 0)


# GELU: every head through vpr-cpu-v5. ReLU scored the same on validation (docs/RESULTS.md); its
# speed gain was within this machine's noise (bench/head_cost.py).
ACTIVATIONS = {"gelu": nn.GELU, "relu": nn.ReLU}


class RefinementHead(nn.Module):
    """A small MLP over `point_features`: per-point logit of being virtual."""

    def __init__(self, in_features: int, hidden: int = 48, mirror: int = 0, activation: str = "gelu",
                 intensity: bool = False, min_range_m: float = 0.0):
        super().__init__()
        self.intensity = bool(intensity)    # reads HEAD_INTENSITY_FEATURES after the mirror columns
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; choose from {sorted(ACTIVATIONS)}")
        self.in_features, self.hidden, self.activation = in_features, hidden, activation
        # The version of mirror_columns it reads (MIRROR_COLUMNS), 0 for none (heads before
        # vpr-cpu-v4). Files of v4 saved True, which is version 1.
        self.mirror = int(mirror)
        # A floor (m) under the range it reads, 0 for none (every head before vpr-cpu-v37). Heads
        # were trained on few points nearer than 2 m, and they took for ghosts a wall 0.3 m beside
        # the scanner where the field of view ends below (up to 0.95 % of a bare room, all under
        # 2 m, docs/RESULTS.md, "A range floor for the heads"); read as 2 m, those points are kept.
        self.min_range_m = float(min_range_m)
        act = ACTIVATIONS[activation]
        self.mlp = nn.Sequential(
            nn.Linear(in_features, hidden), act(),
            nn.Linear(hidden, hidden), act(),
            nn.Linear(hidden, 1))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.mlp(features).squeeze(-1)
