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
    """The sampled path of every query pixel, as continuous ERP positions at full resolution."""

    query: np.ndarray   # (Q,) int64 flat pixel (v * W + u) of each pixel that has a path
    u: np.ndarray       # (Q, S) float64 continuous column of each sample
    v: np.ndarray       # (Q, S) float64 continuous row
    valid: np.ndarray   # (Q, S) bool
    height: int
    width: int


def sample_paths(layer_map: LayerMap, surface: FirstSurface, normals: np.ndarray, points: np.ndarray,
                 config: PathConfig = PathConfig()) -> PathSamples:
    """Samples q(s) = p_1 + s r_bar along every pixel's reflected ray, projected with Eq. 1.

    `points` is the sensor-frame cloud the map was built from. The samples at the sampled
    returns use each return's own ray rather than the pixel's: a return p at range t_min + s along
    its ray has its mirror counterpart at p - 2 ((p - p_1) . n) n, which is q(s) for that ray. A
    pixel spans about 0.7 degrees at 256 x 512, so the pixel's own ray can miss the counterpart's
    pixel by one or two pixels where the exact ray does not.
    """
    h, w = layer_map.height, layer_map.width
    span = (layer_map.t_max - layer_map.t_min).reshape(-1)
    has_path = (layer_map.count.reshape(-1) >= 2) & surface.valid.reshape(-1) & (span >= config.min_span)
    query = np.flatnonzero(has_path)
    p1 = surface.points.reshape(-1, 3)[query]
    n = normals.reshape(-1, 3)[query]
    rays = p1 / np.linalg.norm(p1, axis=1, keepdims=True)
    r_bar = reflect(rays, n)

    s = np.linspace(0.0, 1.0, config.uniform_samples)[None, :] * span[query][:, None]
    positions = [p1[:, None, :] + s[..., None] * r_bar[:, None, :]]
    valid = [np.ones(s.shape, dtype=bool)]
    if config.return_samples:
        index = layer_map.index.reshape(layer_map.num_layers, -1)[:, query].T  # (Q, L)
        distinct = np.ones(index.shape, dtype=bool)
        distinct[:, 1:] = index[:, 1:] != index[:, :-1]
        distinct &= index >= 0
        returns = points[np.maximum(index, 0)]
        offset = np.einsum("qlc,qc->ql", returns - p1[:, None, :], n)
        positions.append(returns - 2.0 * offset[..., None] * n[:, None, :])
        valid.append(distinct)
    q = np.concatenate(positions, axis=1)
    valid = np.concatenate(valid, axis=1)

    dist = np.linalg.norm(q, axis=2)
    valid &= dist > 1e-9
    azimuth = np.arctan2(q[..., 1], q[..., 0])
    elevation = np.arcsin(np.clip(q[..., 2] / np.maximum(dist, 1e-9), -1.0, 1.0))
    u, v = angles_to_pixels(azimuth, elevation, h, w, continuous=True)
    return PathSamples(query=query, u=u, v=v, valid=valid, height=h, width=w)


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

    def padded(self) -> tuple[np.ndarray, np.ndarray]:
        counts = np.bincount(self.row, minlength=self.num_pixels)
        k_max = int(counts.max()) if counts.size and self.row.size else 0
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
    scale = 2 ** level
    h, w = samples.height // scale, samples.width // scale
    fine_u = samples.query % samples.width
    fine_v = samples.query // samples.width
    query = (fine_v // scale) * w + (fine_u // scale)

    # Deduplicate samples per query cell before expanding to K pixels: consecutive samples of one
    # path often fall in the same cell, more so on coarse grids. Quantizing to half a pixel keeps
    # the K-nearest set exact for K = 1 and K = 4 (it changes only at half-pixel lines).
    su = samples.u / scale
    sv = samples.v / scale
    half_u = np.floor(su * 2.0).astype(np.int64)
    half_v = np.clip(np.floor(sv * 2.0).astype(np.int64), -2, 2 * h + 1)
    if k_nearest in (1, 4):
        row = np.broadcast_to(query[:, None], su.shape)[samples.valid]
        cell = (half_v[samples.valid] + 2) * (4 * w + 8) + (half_u[samples.valid] % (2 * w))
        unique_pairs = np.unique(row * ((2 * h + 4) * (4 * w + 8)) + cell)
        row = unique_pairs // ((2 * h + 4) * (4 * w + 8))
        cell = unique_pairs % ((2 * h + 4) * (4 * w + 8))
        su = ((cell % (4 * w + 8)) + 0.5) / 2.0
        sv = ((cell // (4 * w + 8)) - 2 + 0.5) / 2.0
    else:
        row = np.broadcast_to(query[:, None], su.shape)[samples.valid]
        su, sv = su[samples.valid], sv[samples.valid]

    ku, kv = _nearest_pixels(su, sv, k_nearest)
    ku = ku.astype(np.int64) % w
    kv = np.clip(kv.astype(np.int64), 0, h - 1)
    pairs = np.unique(np.repeat(row, ku.shape[-1]) * (h * w) + (kv * w + ku).reshape(-1))
    return PathKeys(row=pairs // (h * w), col=pairs % (h * w), height=h, width=w)
