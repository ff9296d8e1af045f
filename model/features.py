"""Per-cell input features of the network, computed from a Layer-Wise Nearest Point Map.

Ranges are given relative to what makes a ghost recognisable: how far behind the pixel's first
surface a layer's return lies, how far before its last, how far from the layer's reference
distance, and how the incident ray meets the first surface (grazing glass reflects most).
"""
from __future__ import annotations

import numpy as np

from model.projection import LayerMap

FEATURE_NAMES = (
    "valid",               # the cell sampled a return
    "range",               # M_i / 50 m
    "behind_first",        # (M_i - t_min) / 10 m: 0 for the first surface, > 0 for what lies beyond
    "before_last",         # (t_max - M_i) / 10 m
    "log_count",           # log(1 + returns in the pixel) / 3
    "off_reference",       # |M_i - d_i| / 5 m, clipped to 4: how well layer i's reference fits
    "new_return",          # layer i samples another return than layer i - 1
    "incidence",           # |cos| of the angle between the ray and the first surface's normal
)


def cell_features(layer_map: LayerMap, normals: np.ndarray, first_points: np.ndarray) -> np.ndarray:
    """(L, F, H, W) float32 features; all zero where a cell is invalid."""
    m = layer_map.ranges
    valid = layer_map.valid
    t_min = layer_map.t_min[None]
    t_max = layer_map.t_max[None]
    d = layer_map.ref_dists.astype(np.float32)[:, None, None]
    new_return = np.ones_like(valid)
    new_return[1:] = layer_map.index[1:] != layer_map.index[:-1]
    norm = np.linalg.norm(first_points, axis=-1)
    rays = first_points / np.maximum(norm, 1e-9)[..., None]
    incidence = np.abs(np.einsum("hwc,hwc->hw", rays, normals)).astype(np.float32)
    count = np.log1p(layer_map.count.astype(np.float32))[None] / 3.0
    feats = np.stack([
        valid.astype(np.float32),
        m / 50.0,
        (m - t_min) / 10.0,
        (t_max - m) / 10.0,
        np.broadcast_to(count, m.shape),
        np.minimum(np.abs(m - d) / 5.0, 4.0),
        new_return.astype(np.float32),
        np.broadcast_to(incidence[None], m.shape),
    ], axis=1).astype(np.float32)
    feats *= valid[:, None]
    return feats
