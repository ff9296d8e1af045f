"""ERP projection (Eq. 1) and the Layer-Wise Nearest Point Map (Eq. 2), with the naive interval map.

Points are in the sensor frame (the scanner at the origin). Everything here is vectorized: one sort of
the points by (pixel, range) and linear passes over the sorted arrays, never a loop over points or
pixels.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from model.errors import ScanInputError
from model.indices import compact_indices

DEFAULT_HEIGHT = 256
DEFAULT_WIDTH = 512
DEFAULT_REF_DISTS = 5.0 * np.arange(1, 33)  # d_i = 5, 10, ..., 160 m (L = 32)
# LayerMap keeps each point's layers as int16.
MAX_LAYERS = 2**15 - 1


def check_points(points: np.ndarray) -> np.ndarray:
    """Returns `points` as an (N, 3) float array or raises ScanInputError naming what is wrong."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ScanInputError(f"expected an N x 3 array of x, y, z coordinates, got shape {points.shape}")
    if not np.issubdtype(points.dtype, np.number):
        raise ScanInputError(f"coordinates must be numbers, got dtype {points.dtype}")
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise ScanInputError(
            f"{bad.size} point(s) have NaN or infinite coordinates (first at index {bad[0]}); "
            "remove them or mark them invalid before cleaning")
    return points


@dataclass(frozen=True)
class Projection:
    """Eq. 1 for every input point. `u`, `v` are -1 where the point was dropped (zero range)."""

    u: np.ndarray       # (N,) int32 column: azimuth
    v: np.ndarray       # (N,) int32 row: elevation, row 0 at the zenith
    ranges: np.ndarray  # (N,) float64 ||p||
    kept: np.ndarray    # (N,) bool, False for zero-range points
    height: int
    width: int

    @property
    def dropped(self) -> int:
        return int((~self.kept).sum())

    @property
    def pixel(self) -> np.ndarray:
        """Flat pixel index v * W + u (-1 for dropped points)."""
        return np.where(self.kept, self.v.astype(np.int64) * self.width + self.u, -1)


def angles_to_pixels(azimuth: np.ndarray, elevation: np.ndarray, height: int, width: int,
                     continuous: bool = False):
    """Eq. 1 on angles: u = W/(2 pi) (theta + pi), v = H/pi (pi/2 - phi); floored and clipped unless
    `continuous` (the ray-path code needs sub-pixel positions to find the K nearest pixels)."""
    u = (width / (2.0 * np.pi)) * (azimuth + np.pi)
    v = (height / np.pi) * (np.pi / 2.0 - elevation)
    if continuous:
        return u, v
    # theta = pi gives u == W and phi = -pi/2 gives v == H: clip them onto the last column/row.
    return (np.minimum(np.floor(u).astype(np.int64), width - 1),
            np.minimum(np.floor(v).astype(np.int64), height - 1))


# Points projected at a time: the float64 copy and the angles of a 10M-point float32 scan at once
# were 0.5 GB of temporaries (docs/PERFORMANCE.md, "Memory at 10M points"); a million rows keep them at 50 MB.
PROJECT_CHUNK = 1 << 20


def project(points: np.ndarray, height: int = DEFAULT_HEIGHT, width: int = DEFAULT_WIDTH) -> Projection:
    """Eq. 1 for every point (atan2 for the azimuth: full circle), in float64 whatever the input's
    precision. Zero-range points are dropped. Pixels are int32: a map has far fewer than 2**31."""
    points = check_points(points)
    count = len(points)
    u, v = np.empty(count, np.int32), np.empty(count, np.int32)
    ranges, kept = np.empty(count, np.float64), np.empty(count, bool)
    for start in range(0, count, PROJECT_CHUNK):
        rows = slice(start, start + PROJECT_CHUNK)
        p = points[rows].astype(np.float64, copy=False)
        r = np.sqrt(np.einsum("ij,ij->i", p, p))
        k = r > 0.0
        azimuth = np.arctan2(p[:, 1], p[:, 0])
        elevation = np.arcsin(np.clip(p[:, 2] / np.where(k, r, 1.0), -1.0, 1.0))
        pu, pv = angles_to_pixels(azimuth, elevation, height, width)
        u[rows], v[rows] = np.where(k, pu, -1), np.where(k, pv, -1)
        ranges[rows], kept[rows] = r, k
    return Projection(u=u, v=v, ranges=ranges, kept=kept, height=height, width=width)


def erp_pixels(points: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 1: the (u, v) pixel of every point; zero-range points get -1 (see `project` to count them)."""
    projection = project(points, height, width)
    return projection.u, projection.v


@dataclass(frozen=True)
class LayerMap:
    """A multi-layer range map over an H x W ERP grid with L layers.

    `ranges[i, v, u]` is the range of the return layer i sampled at pixel (u, v) and `index[i, v, u]`
    which input point that was; `t_min`, `t_max`, `count` describe the pixel's whole return set
    S(u, v) (Eq. 3). `point_pixel`, `point_range` and `order` are kept so unprojection and the ray
    paths need not project again.
    """

    ranges: np.ndarray       # (L, H, W) float32, 0 where invalid
    index: np.ndarray        # (L, H, W) int64, -1 where invalid
    valid: np.ndarray        # (L, H, W) bool
    t_min: np.ndarray        # (H, W) float32, 0 where the pixel has no return
    t_max: np.ndarray        # (H, W) float32
    count: np.ndarray        # (H, W) int32 returns per pixel
    ref_dists: np.ndarray    # (L,) float64
    projection: Projection
    # The points sorted by (pixel, range): the order every per-pixel operation walks. Compact
    # integers (int32 where a scan has under 2**31 points, int16 layers): at 10M points int64 would
    # be 320 MB, these 100 MB. Arithmetic that could pass their range (layer * H * W) widens first,
    # as model.unprojection.sorted_point_layers does.
    order: np.ndarray        # (M,) int32 (int64 past 2**31 points) indices of kept points, sorted
    sorted_pixel: np.ndarray  # (M,) int32 flat pixel of each sorted point (the sort's own key)
    first_layer: np.ndarray  # (M,) int16 first layer that samples the sorted point (Eq. 2)
    layer_count: np.ndarray  # (M,) int16 how many layers sample it (0: none, the point is hidden)

    @property
    def height(self) -> int:
        return self.projection.height

    @property
    def width(self) -> int:
        return self.projection.width

    @property
    def num_layers(self) -> int:
        return int(self.ref_dists.size)


def _sort_by_pixel_and_range(projection: Projection) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of kept points sorted by (pixel, range), with their pixels and ranges.

    Sorted by range first, then stably by pixel: numpy's stable sort of integers is a radix sort,
    so the second pass is linear, and the order is exact (a combined float key pixel * span + range
    would reorder near-equal ranges by rounding). Temporaries are freed as soon as they are used:
    at 10M points each index array is 80 MB.
    """
    if projection.kept.all():   # the usual case: no copy of the ranges and pixels, no index of the kept
        kept_idx, rng, pixel = None, projection.ranges, projection.v * projection.width + projection.u
    else:
        kept_idx = np.flatnonzero(projection.kept)
        rng = projection.ranges[kept_idx]
        pixel = projection.v[kept_idx] * projection.width + projection.u[kept_idx]
    by_range = np.argsort(rng)
    by_pixel = stable_argsort_pixels(pixel[by_range])
    order_in_kept = by_range[by_pixel]
    del by_range, by_pixel
    order = order_in_kept if kept_idx is None else kept_idx[order_in_kept]
    return order, pixel[order_in_kept], rng[order_in_kept]


def stable_argsort_pixels(pixel: np.ndarray) -> np.ndarray:
    """np.argsort(pixel, kind="stable") for pixel ids below 2**32, in 16-bit radix passes.

    numpy's stable sort is a radix sort only for 16-bit and smaller integers; on int64 it is a
    timsort, which on range-ordered (so scattered) pixel ids took 0.07 s at 1M points against
    0.01 s for one 16-bit pass. Maps up to 65,536 pixels (128 x 256, 256 x 256) need one pass;
    larger ones sort by the low 16 bits, then stably by the high 16 bits (least significant digit
    first), which orders by the whole id and keeps equal ids in their input order.
    """
    if pixel.size == 0 or int(pixel.max()) < 1 << 16:
        return np.argsort(pixel.astype(np.uint16), kind="stable")
    if int(pixel.max()) >= 1 << 32:
        return np.argsort(pixel, kind="stable")
    by_low = np.argsort((pixel & 0xFFFF).astype(np.uint16), kind="stable")
    by_high = np.argsort((pixel[by_low] >> 16).astype(np.uint16), kind="stable")
    return by_low[by_high]


def _segments(sorted_pixel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For sorted pixel ids: whether each entry shares its pixel with the previous and the next."""
    same_prev = np.zeros(sorted_pixel.size, dtype=bool)
    same_prev[1:] = sorted_pixel[1:] == sorted_pixel[:-1]
    same_next = np.zeros(sorted_pixel.size, dtype=bool)
    same_next[:-1] = same_prev[1:]
    return same_prev, same_next


def _pixel_statistics(sorted_pixel, sorted_range, height, width):
    """t_min, t_max and the return count per pixel (Eq. 3), from the sorted points."""
    npix = height * width
    count = np.bincount(sorted_pixel, minlength=npix).astype(np.int32)
    t_min = np.zeros(npix, dtype=np.float32)
    t_max = np.zeros(npix, dtype=np.float32)
    if sorted_pixel.size:
        same_prev, same_next = _segments(sorted_pixel)
        t_min[sorted_pixel[~same_prev]] = sorted_range[~same_prev]  # first of each pixel: nearest
        t_max[sorted_pixel[~same_next]] = sorted_range[~same_next]  # last: farthest
    return (t_min.reshape(height, width), t_max.reshape(height, width),
            count.reshape(height, width))


def layerwise_nearest_map(points: np.ndarray, height: int = DEFAULT_HEIGHT, width: int = DEFAULT_WIDTH,
                          ref_dists: np.ndarray = DEFAULT_REF_DISTS) -> LayerMap:
    """Eq. 2: layer i of pixel (u, v) samples the return of S(u, v) whose range is nearest d_i.

    Within a pixel's sorted ranges r_1 <= ... <= r_k, return j is the nearest one for every d in
    ((r_{j-1} + r_j) / 2, (r_j + r_{j+1}) / 2]; so each return owns a contiguous run of layers found
    with one searchsorted over the L reference distances, and the map is filled with np.repeat.
    Ties go to the nearer return, as argmin over the sorted set would.
    """
    ref_dists = _checked_layer_count(ref_dists)
    if ref_dists.ndim != 1 or ref_dists.size == 0 or np.any(np.diff(ref_dists) <= 0):
        raise ScanInputError("ref_dists must be a non-empty, strictly increasing 1-D array of ranges")
    projection = project(points, height, width)
    order, spix, srng = _sort_by_pixel_and_range(projection)
    first_layer, layer_count = _owned_layers(spix, srng, ref_dists)

    cells_point = np.repeat(np.arange(srng.size), layer_count)
    run_start = np.cumsum(layer_count) - layer_count
    cells_layer = first_layer[cells_point] + (np.arange(cells_point.size) - run_start[cells_point])
    flat_cell = cells_layer * (height * width) + spix[cells_point]
    return _assemble(projection, ref_dists, order, spix, srng, flat_cell, cells_point, first_layer, layer_count)


def _checked_layer_count(ref_dists) -> np.ndarray:
    """The reference distances as float64, refused by name where LayerMap's int16 layers cannot count them."""
    ref_dists = np.asarray(ref_dists, dtype=np.float64)
    if ref_dists.size > MAX_LAYERS:
        raise ScanInputError(f"at most {MAX_LAYERS} layers, got {ref_dists.size}")
    return ref_dists


def _owned_layers(spix: np.ndarray, srng: np.ndarray, ref_dists: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first layer, number of layers) each sorted point owns (Eq. 2, see layerwise_nearest_map),
    as int16. A return's run of layers ends where the next return of its pixel begins (its first
    layer), or at the last layer for a pixel's farthest return: no second boundary array is needed."""
    same_prev, same_next = _segments(spix)
    # lower[j]: the midpoint between return j and the one in front of it in its pixel (-inf: none).
    lower = np.empty(srng.size)
    if srng.size:
        lower[0] = -np.inf
        np.add(srng[1:], srng[:-1], out=lower[1:])
        lower[1:] *= 0.5
        lower[~same_prev] = -np.inf
    first_layer = np.searchsorted(ref_dists, lower, side="right").astype(np.int16)
    del lower
    layer_end = np.full(srng.size, ref_dists.size, dtype=np.int16)
    layer_end[:-1][same_next[:-1]] = first_layer[1:][same_next[:-1]]
    return first_layer, layer_end - first_layer


def _assemble(projection, ref_dists, order, spix, srng, flat_cell, cell_point, first_layer, layer_count) -> LayerMap:
    """The LayerMap whose cell `flat_cell[k]` (layer * H * W + pixel) samples sorted point
    `cell_point[k]`."""
    height, width = projection.height, projection.width
    shape = (ref_dists.size, height, width)
    ranges = np.zeros(ref_dists.size * height * width, dtype=np.float32)
    index = np.full(ref_dists.size * height * width, -1, dtype=np.int64)
    ranges[flat_cell] = srng[cell_point]
    index[flat_cell] = order[cell_point]
    t_min, t_max, count = _pixel_statistics(spix, srng, height, width)
    return LayerMap(ranges=ranges.reshape(shape), index=index.reshape(shape),
                    valid=index.reshape(shape) >= 0, t_min=t_min, t_max=t_max, count=count,
                    ref_dists=ref_dists, projection=projection, order=compact_indices(order, projection.kept.size),
                    sorted_pixel=compact_indices(spix, height * width),
                    first_layer=first_layer.astype(np.int16, copy=False),
                    layer_count=layer_count.astype(np.int16, copy=False))


def interval_map(points: np.ndarray, height: int = DEFAULT_HEIGHT, width: int = DEFAULT_WIDTH,
                 ref_dists: np.ndarray = DEFAULT_REF_DISTS) -> LayerMap:
    """The naive multi-layer range map of the ablation: layer i takes, among the returns inside its
    bin [d_i - h, d_i + h) (h half the layer spacing: 2.5 m by default), the one nearest d_i. A pixel
    whose returns all fall in one bin has a single valid layer, unlike Eq. 2."""
    ref_dists = _checked_layer_count(ref_dists)
    projection = project(points, height, width)
    order, spix, srng = _sort_by_pixel_and_range(projection)
    edges = np.concatenate([[ref_dists[0] - 0.5 * (ref_dists[1] - ref_dists[0])
                             if ref_dists.size > 1 else ref_dists[0] - 2.5],
                            0.5 * (ref_dists[1:] + ref_dists[:-1]),
                            [ref_dists[-1] + 0.5 * (ref_dists[-1] - ref_dists[-2])
                             if ref_dists.size > 1 else ref_dists[0] + 2.5]])
    bin_of = np.searchsorted(edges, srng, side="right") - 1
    inside = (bin_of >= 0) & (bin_of < ref_dists.size)
    cand = np.flatnonzero(inside)
    cell = bin_of[cand] * (height * width) + spix[cand]
    distance = np.abs(srng[cand] - ref_dists[bin_of[cand]])
    # Nearest to d_i within each (layer, pixel): sort by cell then distance, keep each cell's first.
    best = np.lexsort((distance, cell))
    cell_sorted = cell[best]
    first = np.ones(cell_sorted.size, dtype=bool)
    first[1:] = cell_sorted[1:] != cell_sorted[:-1]
    chosen = cand[best[first]]
    chosen_cell = cell_sorted[first]

    # Layer ownership in sorted order, for the unprojection rules: a point "owns" its bin's layer
    # only where it was the one chosen there.
    first_layer = np.where(inside, bin_of, 0)
    layer_count = np.zeros(srng.size, dtype=np.int64)
    layer_count[chosen] = 1
    return _assemble(projection, ref_dists, order, spix, srng, chosen_cell, chosen, first_layer, layer_count)
