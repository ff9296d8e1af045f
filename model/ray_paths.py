"""Reflection paths (Eqs. 3-4) and the attention keys they give every query pixel, at every U-Net level.

For a pixel whose returns span [t_min, t_max], the first surface hit is p_1 = t_min * r. A return
recorded at range t_min + s along r, if it is virtual, was really reflected at p_1 and travelled s
further along r_bar = r - 2 (r . n) n: its real counterpart lies at q(s) = p_1 + s r_bar. (The
paper writes q(t) = o + t r_bar from the origin, but every such point projects to one pixel; the
path must leave the surface, see DESIGN.md.) We sample s uniformly over [0, t_max - t_min] and also
at exactly the ranges the pixel's layers sampled (where the counterparts of its returns must lie),
project every sample with Eq. 1 and give the query the K nearest pixels of each sample as keys.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, Field

from model.normals import FirstSurface
from model.projection import LayerMap, angles_to_pixels


class PathConfig(BaseModel):
    """How paths are sampled and how many keys each sample contributes."""

    uniform_samples: int = Field(8, ge=2, description="samples of s spread evenly over [0, t_max - t_min]")
    return_samples: bool = Field(True, description="also sample s at each distinct range the layers sampled")
    k_nearest: int = Field(4, ge=1, le=9, description="K nearest pixels of every sample become keys")
    min_span: float = Field(0.5, ge=0.0, description=(
        "metres; a pixel whose returns span less has no path: they are one surface seen by several "
        "rays (dense scanners put many rays in one pixel), not a surface and a reflection"))


def reflect(rays: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Eq. 3's reflected direction r_bar = r - 2 (r . n) n for rows of unit rays and normals."""
    dot = np.einsum("ij,ij->i", rays, normals)
    return rays - 2.0 * dot[:, None] * normals


@dataclass(frozen=True)
class PathSamples:
    """Every path sample as a flat list: the query pixel it belongs to and its continuous ERP
    position at full resolution."""

    query: np.ndarray   # (S,) int64 flat pixel (v * W + u) of the pixel whose path it samples
    u: np.ndarray       # (S,) float64 continuous column
    v: np.ndarray       # (S,) float64 continuous row
    height: int
    width: int


def sample_paths(layer_map: LayerMap, surface: FirstSurface, normals: np.ndarray, points: np.ndarray,
                 config: PathConfig = PathConfig()) -> PathSamples:
    """Samples q(s) = p_1 + s r_bar along every pixel's reflected ray, projected with Eq. 1.

    `points` is the sensor-frame cloud the map was built from. The samples at the sampled returns
    use each return's own ray rather than the pixel's: a return p at range t_min + s along its ray
    has its mirror counterpart at p - 2 ((p - p_1) . n) n, which is q(s) for that ray. A pixel spans
    about 0.7 degrees at 256 x 512, so the pixel's own ray can miss the counterpart's pixel by one
    or two pixels where the exact ray does not.
    """
    h, w = layer_map.height, layer_map.width
    span = (layer_map.t_max - layer_map.t_min).reshape(-1)
    has_path = (layer_map.count.reshape(-1) >= 2) & surface.valid.reshape(-1) & (span >= config.min_span)
    flat_points = surface.points.reshape(-1, 3)
    flat_normals = normals.reshape(-1, 3)
    query = np.flatnonzero(has_path)
    p1 = flat_points[query]
    rays = p1 / np.linalg.norm(p1, axis=1, keepdims=True)
    r_bar = reflect(rays, flat_normals[query])
    s = np.linspace(0.0, 1.0, config.uniform_samples)[None, :] * span[query][:, None]
    positions = [(p1[:, None, :] + s[..., None] * r_bar[:, None, :]).reshape(-1, 3)]
    owners = [np.repeat(query, config.uniform_samples)]

    if config.return_samples:
        # The distinct returns the layers sampled are the sorted points with layer_count > 0.
        sorted_pixel = layer_map.sorted_pixel
        chosen = (layer_map.layer_count > 0) & has_path[sorted_pixel]
        owner = sorted_pixel[chosen]
        returns = points[layer_map.order[chosen]]
        n = flat_normals[owner]
        offset = np.einsum("ij,ij->i", returns - flat_points[owner], n)
        positions.append(returns - 2.0 * offset[:, None] * n)
        owners.append(owner)
    q = np.concatenate(positions)
    owner = np.concatenate(owners)
    dist = np.linalg.norm(q, axis=1)
    ok = dist > 1e-9
    q, owner, dist = q[ok], owner[ok], dist[ok]
    azimuth = np.arctan2(q[:, 1], q[:, 0])
    elevation = np.arcsin(np.clip(q[:, 2] / dist, -1.0, 1.0))
    u, v = angles_to_pixels(azimuth, elevation, h, w, continuous=True)
    return PathSamples(query=owner, u=u, v=v, height=h, width=w)


@dataclass(frozen=True)
class PathKeys:
    """Key pixels of every query pixel at one grid resolution, as (query, key) pairs sorted by query.

    Deduplicated; `padded()` gives the dense (P, K_max) form with -1 padding and its mask.
    """

    row: np.ndarray  # (E,) int64 query pixel (flat, this level's grid)
    col: np.ndarray  # (E,) int64 key pixel
    height: int
    width: int

    @property
    def num_pixels(self) -> int:
        return self.height * self.width

    def flipped(self) -> "PathKeys":
        """The keys of the horizontally flipped map (u -> W - 1 - u on this grid), which is the map
        of the cloud mirrored in y: training flips samples with it, and inference with
        `flip_average` runs the network on both (tests/test_training.py checks the mirror)."""
        w = self.width

        def mirror(flat):
            return (flat // w) * w + (w - 1 - flat % w)
        row, col = mirror(self.row), mirror(self.col)
        order = np.lexsort((col, row))
        return PathKeys(row=row[order], col=col[order], height=self.height, width=w)

    def padded(self) -> tuple[np.ndarray, np.ndarray]:
        counts = np.bincount(self.row, minlength=self.num_pixels)
        k_max = int(counts.max()) if self.row.size else 0
        keys = np.full((self.num_pixels, max(k_max, 1)), -1, dtype=np.int64)
        start = np.cumsum(counts) - counts
        slot = np.arange(self.row.size) - start[self.row]
        keys[self.row, slot] = self.col
        return keys, keys >= 0


def _nearest_pixels(u: np.ndarray, v: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k pixels (integer column, row) whose centres are nearest each continuous position.

    Returns (..., k) arrays; not yet wrapped or clipped to the grid.
    """
    if k == 1:
        return np.floor(u)[..., None], np.floor(v)[..., None]
    if k == 4:  # the 2 x 2 block of centres around the position, exactly the 4 nearest
        u0 = np.floor(u - 0.5)[..., None]
        v0 = np.floor(v - 0.5)[..., None]
        return u0 + np.array([0, 1, 0, 1]), v0 + np.array([0, 0, 1, 1])
    du, dv = np.meshgrid(np.arange(-1, 2), np.arange(-1, 2))
    cu = np.floor(u)[..., None] + du.reshape(-1)
    cv = np.floor(v)[..., None] + dv.reshape(-1)
    dist = (cu + 0.5 - u[..., None]) ** 2 + (cv + 0.5 - v[..., None]) ** 2
    pick = np.argsort(dist, axis=-1, kind="stable")[..., :k]
    return np.take_along_axis(cu, pick, -1), np.take_along_axis(cv, pick, -1)


def path_keys(samples: PathSamples, level: int = 0, k_nearest: int = 4) -> PathKeys:
    """Keys on the grid of U-Net level `level` (each level halves H and W).

    A coarse query pixel gathers the samples of every fine pixel it covers; the same continuous
    samples are projected onto the coarse grid. Paths may cross the azimuth seam (u wraps).
    """
    return path_keys_per_level(samples, [level], k_nearest)[0]


def path_keys_per_level(samples: PathSamples, levels: list[int], k_nearest: int = 4) -> list[PathKeys]:
    """`path_keys` for several levels at once, each level deduplicating the previous one's samples.

    Samples are first reduced to unique (query pixel, half-pixel cell) pairs: consecutive samples
    of a path often share a cell, more so on coarse grids, and for K = 1 or 4 the K nearest pixels
    of a position change only at half-pixel lines, so one representative per half-cell is exact.
    A level's half-cells are unions of the finer level's, so each level starts from the last.
    """
    if k_nearest not in (1, 4):
        return [_keys_from_positions(samples.query, samples.u, samples.v, samples, lv, k_nearest)
                for lv in levels]
    fine_w = samples.width
    row_u, row_v = samples.query % fine_w, samples.query // fine_w
    cell_u = np.floor(samples.u * 2.0).astype(np.int64) % (2 * fine_w)
    cell_v = np.floor(samples.v * 2.0).astype(np.int64)
    done_level, out = 0, []
    for level in sorted(levels):
        shift = level - done_level
        row_u, row_v, cell_u, cell_v = row_u >> shift, row_v >> shift, cell_u >> shift, cell_v >> shift
        done_level = level
        h, w = samples.height >> level, samples.width >> level
        base = (2 * h + 2) * (2 * w)
        packed = np.unique(((row_v * w + row_u) * base) + cell_v * (2 * w) + cell_u)
        row, cell = packed // base, packed % base
        row_u, row_v = row % w, row // w
        cell_u, cell_v = cell % (2 * w), cell // (2 * w)
        centre_u = (cell_u + 0.5) / 2.0
        centre_v = (cell_v + 0.5) / 2.0
        out.append(_keys_from_positions(row, centre_u, centre_v, samples, level, k_nearest, on_grid=True))
    order = np.argsort(np.argsort(levels))
    return [out[i] for i in order]


def _keys_from_positions(query, u, v, samples: PathSamples, level: int, k: int,
                         on_grid: bool = False) -> PathKeys:
    """(query, key) pairs from continuous positions: `on_grid` when both are already at `level`."""
    h, w = samples.height >> level, samples.width >> level
    if not on_grid:
        scale = 2 ** level
        query = ((query // samples.width) // scale) * w + (query % samples.width) // scale
        u, v = u / scale, v / scale
    ku, kv = _nearest_pixels(u, v, k)
    ku = ku.astype(np.int64) % w
    kv = np.clip(kv.astype(np.int64), 0, h - 1)
    pairs = np.unique(np.repeat(query, ku.shape[-1]) * (h * w) + (kv * w + ku).reshape(-1))
    return PathKeys(row=pairs // (h * w), col=pairs % (h * w), height=h, width=w)
