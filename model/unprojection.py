"""2D-to-3D unprojection (Eq. 5): every input point gets a probability from the map's label map.

Three rules, selectable (the training issue picks the default by measurement):
- "eq5": the paper's rule: the layer whose reference distance d_i is nearest ||p||;
- "nearest_sampled": the layer whose sampled range M_i(u, v) is nearest ||p||. A point the map
  sampled itself takes the mean over the layers that sampled it; a point hidden between two
  sampled returns takes the nearer of the two layers around it;
- "refined": a learned per-point head (model.refinement) on top of the cell probabilities;
- "voted": the refined scores re-judged by the scores around each point in 3D (model.vote).
All return one value per input point, in input order; points dropped by the projection (zero
range) get probability 0 (kept as real).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from model.projection import LayerMap

UNPROJECTION_RULES = ("eq5", "nearest_sampled", "refined", "voted")


def eq5_layers(ranges: np.ndarray, ref_dists: np.ndarray) -> np.ndarray:
    """argmin_i | r - d_i | for every range (ties to the nearer layer, as argmin would)."""
    midpoints = 0.5 * (ref_dists[1:] + ref_dists[:-1])
    return np.searchsorted(midpoints, ranges, side="left")


@dataclass(frozen=True)
class SortedPointLayers:
    """For every kept point, in the map's sorted order: its pixel, range and related layers."""

    position: np.ndarray     # (M,) the point's place in the map's sorted order
    pixel: np.ndarray        # (M,) flat pixel
    range: np.ndarray        # (M,) float64
    nearest: np.ndarray      # (M,) layer whose sampled range is nearest (one of the own layers)
    own_first: np.ndarray    # (M,) first layer that sampled the point itself (if layer_count > 0)
    own_count: np.ndarray    # (M,) layers that sampled it
    below: np.ndarray        # (M,) the layer sampling the nearest return in front (-1: none)
    above: np.ndarray        # (M,) the layer sampling the nearest return behind (L: none)
    eq5: np.ndarray          # (M,) Eq. 5 layer


def sorted_point_layers(layer_map: LayerMap, positions: slice | np.ndarray = slice(None)) -> SortedPointLayers:
    """The fields for the sorted points at `positions` (a slice or an index array; default all). A
    chunk at a time keeps a 10M-point scan from holding eight more int64 arrays of 10M values.
    The fields are int64 whatever the map's compact storage: features compute layer * H * W + pixel."""
    order = layer_map.order[positions]
    num_layers = layer_map.num_layers
    pixel = layer_map.sorted_pixel[positions].astype(np.int64)
    rng = layer_map.projection.ranges[order]
    first = layer_map.first_layer[positions].astype(np.int64)
    count = layer_map.layer_count[positions].astype(np.int64)
    below = first - 1
    above = first + count
    flat = layer_map.ranges.reshape(num_layers, -1)
    below_range = flat[np.clip(below, 0, num_layers - 1), pixel]
    above_range = flat[np.clip(above, 0, num_layers - 1), pixel]
    gap_below = np.where(below >= 0, rng - below_range, np.inf)
    gap_above = np.where(above < num_layers, above_range - rng, np.inf)
    hidden_choice = np.where(gap_below <= gap_above, below, above)
    nearest = np.where(count > 0, first, np.clip(hidden_choice, 0, num_layers - 1))
    position = np.arange(layer_map.order.size)[positions] if isinstance(positions, slice) else np.asarray(positions)
    return SortedPointLayers(position=position, pixel=pixel, range=rng, nearest=nearest, own_first=first, own_count=count,
                             below=below, above=above, eq5=eq5_layers(rng, layer_map.ref_dists))


def scatter_to_input(layer_map: LayerMap, sorted_values: np.ndarray) -> np.ndarray:
    out = np.zeros(layer_map.projection.kept.size, dtype=np.float32)
    out[layer_map.order] = sorted_values
    return out


def unproject_eq5(layer_map: LayerMap, prob: np.ndarray) -> np.ndarray:
    """The paper's Eq. 5: the probability of layer argmin_i | ||p|| - d_i | at the point's pixel.

    Needs only each point's pixel and range, in input order: no sorted bookkeeping (which would
    cost a dozen arrays of N values on a 10M-point scan)."""
    projection = layer_map.projection
    out = np.zeros(projection.kept.size, dtype=np.float32)
    kept = np.flatnonzero(projection.kept)
    layers = eq5_layers(projection.ranges[kept], layer_map.ref_dists)
    pixel = projection.v[kept] * projection.width + projection.u[kept]
    out[kept] = prob.reshape(layer_map.num_layers, -1)[layers, pixel]
    return out


def layer_cumsum(prob: np.ndarray) -> np.ndarray:
    """(L + 1, H * W) running sums of the cell probabilities over the layers, from a row of zeros."""
    flat = prob.reshape(prob.shape[0], -1)
    return np.concatenate([np.zeros((1, flat.shape[1]), flat.dtype), np.cumsum(flat, axis=0)])


def own_layer_mean(layer_map: LayerMap, prob: np.ndarray, layers: SortedPointLayers,
                   cumulative: np.ndarray | None = None) -> np.ndarray:
    """Per sorted point: the mean probability of the layers that sampled it (cumulative sums make
    a run of layers one subtraction), or the nearest sampled layer's for a hidden point.
    `cumulative` is `layer_cumsum(prob)` where a caller scoring a map in chunks keeps it."""
    num_layers = layer_map.num_layers
    flat = prob.reshape(num_layers, -1)
    if cumulative is None:
        cumulative = layer_cumsum(prob)
    end = layers.own_first + layers.own_count
    run_sum = (cumulative[np.clip(end, 0, num_layers), layers.pixel]
               - cumulative[np.clip(layers.own_first, 0, num_layers), layers.pixel])
    own = run_sum / np.maximum(layers.own_count, 1)
    return np.where(layers.own_count > 0, own, flat[layers.nearest, layers.pixel])


def unproject_nearest_sampled(layer_map: LayerMap, prob: np.ndarray) -> np.ndarray:
    """The layer whose sampled range is nearest ||p|| (see the module docstring)."""
    layers = sorted_point_layers(layer_map)
    return scatter_to_input(layer_map, own_layer_mean(layer_map, prob, layers))


def cell_labels_from_points(layer_map: LayerMap, point_labels: np.ndarray) -> np.ndarray:
    """Ground truth of a map: each valid cell takes the label of the point it sampled (L, H, W)."""
    labels = np.zeros(layer_map.index.shape, dtype=np.float32)
    labels[layer_map.valid] = point_labels[layer_map.index[layer_map.valid]]
    return labels
