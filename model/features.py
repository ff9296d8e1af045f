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
    """(L, F, H, W) float32 features; all zero where a cell is invalid.

    Written feature by feature into one preallocated float32 array: the map has L x H x W cells
    (4 M at the default size), and float64 temporaries or a final np.stack would triple the time.
    """
    m = layer_map.ranges
    valid = layer_map.valid
    num_layers, h, w = m.shape
    out = np.empty((num_layers, len(FEATURE_NAMES), h, w), dtype=np.float32)
    d = layer_map.ref_dists.astype(np.float32)[:, None, None]
    norm = np.linalg.norm(first_points, axis=-1)
    rays = first_points / np.maximum(norm, 1e-9)[..., None]
    incidence = np.abs(np.einsum("hwc,hwc->hw", rays, normals)).astype(np.float32)

    out[:, 0] = valid
    np.multiply(m, np.float32(1 / 50.0), out=out[:, 1])
    np.subtract(m, layer_map.t_min[None], out=out[:, 2])
    out[:, 2] *= np.float32(0.1)
    np.subtract(layer_map.t_max[None], m, out=out[:, 3])
    out[:, 3] *= np.float32(0.1)
    out[:, 4] = (np.log1p(layer_map.count.astype(np.float32)) / np.float32(3.0))[None]
    np.subtract(m, d, out=out[:, 5])
    np.abs(out[:, 5], out=out[:, 5])
    out[:, 5] *= np.float32(0.2)
    np.minimum(out[:, 5], np.float32(4.0), out=out[:, 5])
    out[0, 6] = 1.0
    np.not_equal(layer_map.index[1:], layer_map.index[:-1], out=out[1:, 6], casting="unsafe")
    out[:, 7] = incidence[None]
    out *= valid[:, None]
    return out
