"""The neighbourhood vote: a point's score re-judged with the scores of the points around it in 3D.

The refinement head judges each point from the map around its own pixel. Its errors come in
patches: part of a ghost kept while the rest of it goes, a few points of a real wall behind glass
removed among many kept. A ghost is a whole copy of a real surface, so the points near a point in
3D say a lot about it. For every point with a head score of at least VOTE_GATE the vote reads the
mean score and the point count of the voxel it falls in (over all the scan's points), on ten
grids (VOXEL_SIZES_M, each also shifted by half a voxel so that a point near a voxel face still
has a grid where it sits inside), beside its own score and range, and a
small MLP (VoteHead) gives the new score. It is the rule "voted" (model/inference.py): the
"refined" scores, then this.

Voxels are grouped by hashing their integer coordinates into a table of buckets (np.bincount),
which is linear in the points: two voxels sharing a bucket mix their means. With tables of a
fifth of a bucket per point F1 on validation moved by 0.002 (docs/RESULTS.md), so the table grows
with the scan up to MAX_TABLE_BITS and no exact grouping (a sort per grid) is paid for.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch
from torch import nn

from model.indices import compact_indices
from model.refinement import MIRROR_MIN_DEPTH, MirrorGeometry, _image_values, reflect_points
from model.unprojection import sorted_point_layers

# Every grid's voxel is a power-of-two multiple of BASE_VOXEL_M, so a point's cell on any grid
# is its integer cell on the base grid shifted right: one float floor per point for all ten grids.
BASE_VOXEL_M = 0.05
VOXEL_LEVELS = (1, 2, 3, 4, 5)           # voxels of 0.1, 0.2, 0.4, 0.8 and 1.6 m
VOXEL_SIZES_M = tuple(BASE_VOXEL_M * 2 ** level for level in VOXEL_LEVELS)
GRID_SHIFTS = (0.0, 0.5)                  # in voxels
GRIDS = tuple((level, shift) for level in VOXEL_LEVELS for shift in GRID_SHIFTS)
VOTE_FEATURES = 3 + 2 * len(GRIDS)
# The intensity vote's further inputs (IntensityTables): the point's intensity rank, its voxel's
# mean rank on each grid, four columns of its map pixel's returns and four of its mirror image's.
INTENSITY_FEATURES = 1 + len(GRIDS) + 4 + 4
# Points whose own score is below this keep it: far below any threshold validation chooses
# (0.3-0.5). Gating on the highest voxel mean around a point instead sent 2.5 times as many points
# through the vote for the same pooled F1 to four decimals (validation and test, docs/RESULTS.md).
VOTE_GATE = 0.05
MIN_TABLE_BITS, MAX_TABLE_BITS = 16, 20
VOTE_CHUNK = 1 << 16          # gated points scored at a time
# Points counted into the tables at a time. Each chunk's bincounts write every bucket: 256k-point
# chunks took 2.2 s for the tables of a 10M-point scan, most of it moving tables (docs/PERFORMANCE.md).
TABLE_CHUNK = 1 << 21
_HASH = (np.int32(73856093), np.int32(19349663), np.int32(83492791))


def table_bits(points: int) -> int:
    """log2 of each grid's bucket table: about one bucket per two points, within the bounds."""
    return int(np.clip(np.ceil(np.log2(max(points, 1) / 2)), MIN_TABLE_BITS, MAX_TABLE_BITS))


def base_cells(points: np.ndarray) -> np.ndarray:
    """(N, 3) int32 cells of BASE_VOXEL_M (points are in the sensor's frame, far inside int32's reach)."""
    return np.floor(np.asarray(points, dtype=np.float32) * np.float32(1 / BASE_VOXEL_M)).astype(np.int32)


def grid_buckets(cells: np.ndarray, level: int, shift: float, bits: int) -> np.ndarray:
    """(N,) bucket of each base cell's voxel on the grid of BASE_VOXEL_M * 2**level metres, shifted
    by `shift` voxels. int32 products wrap around, which a hash does not mind."""
    offset = np.int32(int(shift * (1 << level)))
    mixed = None
    # A column at a time: no copy of the whole (N, 3) cells (24 MB a 2M-point chunk, per thread).
    for axis in range(3):
        column = cells[:, axis] + offset
        column >>= level                    # an arithmetic shift: floor division, negatives too
        with np.errstate(over="ignore"):
            column *= _HASH[axis]
        mixed = column if mixed is None else np.bitwise_xor(mixed, column, out=mixed)
    mixed &= np.int32((1 << bits) - 1)
    return mixed


class VoxelTables:
    """Per grid, each bucket's mean score and log point count, over all the points of a scan."""

    def __init__(self, points: np.ndarray, scores: np.ndarray, workers: int = 1, rank: np.ndarray | None = None):
        """`rank`: the points' intensity ranks (model/intensity.py), for an intensity vote: each
        bucket's mean rank is counted in the same pass, on the same buckets."""
        self.points = points
        self.bits = table_bits(len(points))
        size = 1 << self.bits
        # float32 accumulators: exact for counts below 2**24 a bucket, and half the memory.
        counts = [np.zeros(size, np.float32) for _ in GRIDS]
        sums = [np.zeros(size, np.float32) for _ in GRIDS]
        rank_sums = [np.zeros(size, np.float32) for _ in GRIDS] if rank is not None else None
        # Points in chunks of TABLE_CHUNK: the base cells and buckets of a 10M-point scan at once
        # would be 200 MB beside the maps, and each chunk's bincounts write whole tables. The
        # grids of a chunk are counted side by side (each task adds to its own grid's tables
        # only): numpy releases the GIL inside the hashing.
        with ThreadPoolExecutor(workers, thread_name_prefix="vpr-vote") as pool:
            for start in range(0, len(points), TABLE_CHUNK):
                cells = base_cells(points[start:start + TABLE_CHUNK])
                weights = np.asarray(scores[start:start + TABLE_CHUNK], dtype=np.float64)
                ranks = None if rank is None else np.asarray(rank[start:start + TABLE_CHUNK], dtype=np.float64)

                def count(g: int) -> None:
                    level, shift = GRIDS[g]
                    buckets = grid_buckets(cells, level, shift, self.bits)
                    counts[g] += np.bincount(buckets, minlength=size)
                    sums[g] += np.bincount(buckets, weights=weights, minlength=size)
                    if ranks is not None:
                        rank_sums[g] += np.bincount(buckets, weights=ranks, minlength=size)

                list(pool.map(count, range(len(GRIDS))))   # list(): re-raises a task's error here
        for g, (total, count) in enumerate(zip(sums, counts)):
            total /= np.maximum(count, 1)           # in place: sums become means, counts log counts
            if rank_sums is not None:
                rank_sums[g] /= np.maximum(count, 1)
            np.log1p(count, out=count)
            count *= np.float32(0.2)
        self.means, self.log_counts, self.rank_means = sums, counts, rank_sums

    def features(self, rows: np.ndarray, scores: np.ndarray) -> np.ndarray:
        """(len(rows), VOTE_FEATURES) float32: the rows' logit/4, score, range/50 m, then per grid
        the voxel's mean score and log count / 5; with ranks counted, per grid the voxel's mean
        rank after those (len(GRIDS) more columns)."""
        points = np.asarray(self.points[rows], dtype=np.float32)
        own = np.asarray(scores, dtype=np.float32)[rows]
        clipped = np.clip(own, 1e-4, 1 - 1e-4)
        extra = 0 if self.rank_means is None else len(GRIDS)
        feats = np.empty((len(rows), VOTE_FEATURES + extra), dtype=np.float32)
        feats[:, 0] = np.log(clipped / (1 - clipped)) * 0.25
        feats[:, 1] = own
        feats[:, 2] = np.linalg.norm(points, axis=1) * (1 / 50.0)
        cells = base_cells(points)
        for g, (level, shift) in enumerate(GRIDS):
            buckets = grid_buckets(cells, level, shift, self.bits)
            feats[:, 3 + 2 * g] = self.means[g][buckets]
            feats[:, 4 + 2 * g] = self.log_counts[g][buckets]
            if extra:
                feats[:, VOTE_FEATURES + g] = self.rank_means[g][buckets]
        return feats


class ImageRanks:
    """A ghost's original is brighter than the ghost: for a point behind its pixel's first surface,
    the rank of the return nearest the point's mirror image in that surface's plane (where the
    refinement head's mirror columns look, model/refinement.py, version 2)."""

    def __init__(self, prepared, rank: np.ndarray):
        layer_map = prepared.layer_map
        self.prepared, self.rank = prepared, np.asarray(rank, dtype=np.float32)
        self.geometry = MirrorGeometry.of(prepared, 2)
        # The rank of the point each map cell sampled (layer_map.index, by input point): a table
        # of the map's cells, not of the scan's points (4 MB at 128 x 256 x 32, not 40 at 10M).
        input_rank = np.zeros(layer_map.projection.kept.size, np.float32)
        input_rank[layer_map.order] = self.rank
        self.cell_rank = input_rank[layer_map.index.reshape(-1)]

    def columns(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows), 4): a return lies near the image, its rank, the row's rank minus it, and the
        gap to it squashed at 0.25 m; zeros for first returns and where no return is near."""
        layer_map = self.prepared.layer_map
        layers = sorted_point_layers(layer_map, rows)
        depth = layers.range - layer_map.t_min.reshape(-1)[layers.pixel]
        behind = np.flatnonzero(depth > MIRROR_MIN_DEPTH)
        out = np.zeros((rows.size, 4), np.float32)
        if behind.size:
            pix = layers.pixel[behind]
            image = reflect_points(self.prepared.points[rows[behind]].astype(np.float64),
                                   self.geometry.surface[pix], self.geometry.normals[pix])
            values = _image_values(layer_map, self.geometry, image, nearest_cell=True)
            cell = values[-1]
            found = cell >= 0
            image_rank = np.where(found, self.cell_rank[np.maximum(cell, 0)], 0.0)
            out[behind, 0] = found
            out[behind, 1] = image_rank
            out[behind, 2] = np.where(found, self.rank[rows[behind]] - image_rank, 0.0)
            out[behind, 3] = values[2]
        return out


class IntensityTables:
    """The intensity evidence around each point (model/intensity.py's rank within its range band):
    a ghost seen in glass is dimmer than the room behind the same pane, a region of them dimmer
    than the real surfaces around it, and each dimmer than its original. The voxels' mean ranks
    come from VoxelTables (the same buckets); here, per map pixel, the rank of its nearest return,
    its mean and highest rank, and the mirror images' ranks (ImageRanks)."""

    def __init__(self, sorted_pixel: np.ndarray, rank: np.ndarray, images: ImageRanks):
        if rank.shape != sorted_pixel.shape:
            raise ValueError("rank and sorted_pixel need one value per point")
        self.rank, self.images = np.asarray(rank, dtype=np.float32), images
        # Points are sorted by (pixel, range): a pixel's returns are one run, its first the nearest.
        self.is_first = np.ones(len(rank), bool)
        self.is_first[1:] = sorted_pixel[1:] != sorted_pixel[:-1]
        self.first = np.flatnonzero(self.is_first)
        self.run = np.cumsum(self.is_first, dtype=np.int32) - 1   # int32: 40 MB at 10M points, not 80
        if self.first.size:
            run_size = np.diff(np.append(self.first, len(rank)))
            self.pixel_mean = (np.add.reduceat(self.rank, self.first, dtype=np.float64) / run_size).astype(np.float32)
            self.pixel_max = np.maximum.reduceat(self.rank, self.first)

    def head_columns(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows), HEAD_INTENSITY_FEATURES) for a refinement head that reads the intensity:
        the rows' rank, their pixel's nearest return's and mean rank, and ImageRanks' columns."""
        run = self.run[rows]
        return np.column_stack([self.rank[rows], self.rank[self.first[run]], self.pixel_mean[run],
                                self.images.columns(rows)]).astype(np.float32, copy=False)

    @classmethod
    def of(cls, prepared, rank: np.ndarray) -> "IntensityTables":
        """For a prepared map and its points' ranks (sorted order)."""
        return cls(prepared.layer_map.sorted_pixel, rank, ImageRanks(prepared, rank))


def vote_features(tables: VoxelTables, rows: np.ndarray, scores: np.ndarray,
                  brightness: IntensityTables | None = None) -> np.ndarray:
    """What a vote head reads for `rows`: VoxelTables' VOTE_FEATURES; for an intensity vote
    (tables with ranks, and `brightness`) INTENSITY_FEATURES more: the rows' rank, per grid the
    voxel's mean rank, the rank of the pixel's nearest return, whether the row is that return,
    the pixel's mean and highest rank, then ImageRanks' four columns."""
    feats = tables.features(rows, scores)
    if brightness is None:
        return feats
    run = brightness.run[rows]
    return np.column_stack([feats[:, :VOTE_FEATURES], brightness.rank[rows], feats[:, VOTE_FEATURES:],
                            brightness.rank[brightness.first[run]], brightness.is_first[rows].astype(np.float32),
                            brightness.pixel_mean[run], brightness.pixel_max[run],
                            brightness.images.columns(rows)]).astype(np.float32, copy=False)


def gated(scores: np.ndarray) -> np.ndarray:
    """Rows the vote judges (the others keep their scores); int32 where the scan allows."""
    return compact_indices(np.flatnonzero(np.asarray(scores) >= VOTE_GATE), len(scores))


class VoteHead(nn.Module):
    """A small MLP over VoxelTables.features: per-point logit of being virtual."""

    def __init__(self, in_features: int = VOTE_FEATURES, hidden: int = 32):
        super().__init__()
        self.in_features, self.hidden = in_features, hidden
        self.mlp = nn.Sequential(nn.Linear(in_features, hidden), nn.GELU(),
                                 nn.Linear(hidden, hidden), nn.GELU(),
                                 nn.Linear(hidden, 1))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.mlp(features).squeeze(-1)


@torch.inference_mode()
def vote_scores(head: VoteHead, points: np.ndarray, scores: np.ndarray, in_place: bool = False,
                brightness: IntensityTables | None = None) -> np.ndarray:
    """The voted score of every point (same order as `points` and `scores`). `in_place`: written
    over `scores` (float32), which saves a copy of 40 MB at 10M points: each chunk reads its own
    rows' scores before writing them, and the tables are built before any chunk runs. With
    `brightness` (IntensityTables of the map whose sorted points `points` are) the head is an
    intensity vote and reads its columns too."""
    rank = None if brightness is None else brightness.rank
    if in_place and scores.dtype != np.float32:
        raise ValueError("in-place voting needs float32 scores")
    expected = VOTE_FEATURES + (INTENSITY_FEATURES if rank is not None else 0)
    if head.in_features != expected:
        raise ValueError(f"this vote head reads {head.in_features} features, "
                         f"{'an intensity vote' if rank is not None else 'a geometry vote'} gives {expected}")
    out = scores if in_place else np.asarray(scores, dtype=np.float32).copy()
    rows = gated(scores)
    if rows.size == 0:
        return out
    workers = max(1, torch.get_num_threads())     # the cores the process owns (model.clean.set_cpu_threads)
    tables = VoxelTables(points, scores, workers, rank)

    def vote_chunk(start: int) -> None:           # chunks write disjoint rows of `out`
        chunk = rows[start:start + VOTE_CHUNK]
        feats = vote_features(tables, chunk, scores, brightness)
        with torch.inference_mode():
            out[chunk] = torch.sigmoid(head(torch.from_numpy(feats))).numpy()

    with ThreadPoolExecutor(workers, thread_name_prefix="vpr-vote") as pool:
        list(pool.map(vote_chunk, range(0, rows.size, VOTE_CHUNK)))
    return out
