"""From a point cloud in the sensor frame to everything the network reads: the map, the first
surface and its normals, the per-cell features and the path keys of every U-Net level."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from model.config import PipelineConfig
from model.features import cell_features
from model.normals import FirstSurface, estimate_normals, first_surface, perturb_normals
from model.projection import LayerMap, interval_map, layerwise_nearest_map
from model.ray_paths import PathKeys, path_keys_per_level, sample_paths

# Preparing a map needs no torch (`vpr clean` imports it beside the preparation,
# model/bundle_loader.py); only batch_csr, which feeds the network, does.
if TYPE_CHECKING:
    from model.path_attention import PathCSR


@dataclass
class PreparedMap:
    layer_map: LayerMap
    surface: FirstSurface
    normals: np.ndarray          # (H, W, 3)
    features: np.ndarray         # (L, F, H, W) float32
    keys: list[PathKeys]         # one per block level, finest first
    # The kept points in the map's sorted order (float32): the refinement head's mirror features
    # reflect each point itself, not its pixel's ray, in the first surface's plane.
    points: np.ndarray           # (M, 3) float32


def build_map(points: np.ndarray, config: PipelineConfig) -> LayerMap:
    build = layerwise_nearest_map if config.projection == "layerwise" else interval_map
    return build(points, config.height, config.width, config.ref_dists)


def prepare(points: np.ndarray, config: PipelineConfig, levels: list[int],
            timings: dict | None = None) -> PreparedMap:
    """Every pre-network stage, with path keys on the grid `levels` the blocks run at (0 = full
    resolution); `timings` (if given) receives seconds per stage."""
    import time

    clock = time.perf_counter
    t0 = clock()
    layer_map = build_map(points, config)
    t1 = clock()
    surface = first_surface(layer_map, points)
    normals = estimate_normals(surface, config.normals)
    if config.normal_noise_deg or config.normal_outliers:
        seed = int(np.abs(points[:16]).sum() * 1000) % (2**32)  # repeatable per scan
        normals = perturb_normals(normals, config.normal_noise_deg, config.normal_outliers,
                                  np.random.default_rng(seed))
    t2 = clock()
    features = cell_features(layer_map, normals, surface.points)
    samples = sample_paths(layer_map, surface, normals, points, config.paths)
    keys = path_keys_per_level(samples, levels, config.paths.k_nearest)
    t3 = clock()
    if timings is not None:
        timings.update(projection=t1 - t0, normals=t2 - t1, paths_and_features=t3 - t2)
    return PreparedMap(layer_map, surface, normals, features, keys, gather_float32(points, layer_map.order))


def gather_float32(points: np.ndarray, order: np.ndarray, chunk: int = 1 << 20) -> np.ndarray:
    """points[order] as float32, a million rows at a time: the float64 gather of a 10M-point scan
    at once would be a 240 MB temporary for a 120 MB result."""
    out = np.empty((order.size, 3), dtype=np.float32)
    for start in range(0, order.size, chunk):
        out[start:start + chunk] = points[order[start:start + chunk]]
    return out


def batch_csr(keys_per_sample: list[PathKeys]) -> PathCSR:
    """One CSR over a batch: sample b's pixels are offset by b * H * W (the network's flattening)."""
    import torch

    from model.path_attention import PathCSR

    rows, cols = [], []
    offset = 0
    for keys in keys_per_sample:
        rows.append(keys.row + offset)
        cols.append(keys.col + offset)
        offset += keys.num_pixels
    row = torch.from_numpy(np.concatenate(rows))
    col = torch.from_numpy(np.concatenate(cols))
    crow = torch.zeros(offset + 1, dtype=torch.int64)
    crow[1:] = torch.cumsum(torch.bincount(row, minlength=offset), 0)
    return PathCSR(crow=crow, col=col, row=row, num_pixels=offset)
