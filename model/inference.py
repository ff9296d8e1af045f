"""Running a trained bundle on a prepared map: cell probabilities, then one score per input point."""
from __future__ import annotations

import numpy as np
import torch

from model.checkpoint import ModelBundle
from model.prepare import PreparedMap, batch_csr
from model.refinement import point_features
from model.unprojection import (
    scatter_to_input, sorted_point_layers, unproject_eq5, unproject_nearest_sampled)


# Points per refinement chunk: measured on 1M points, 64k-point chunks (14 MB of features, in
# cache) ran 0.64 s, 1M-point ones 1.3-1.9 s.
REFINE_CHUNK = 1 << 16


@torch.inference_mode()
def predict_cells(bundle: ModelBundle, prepared: PreparedMap) -> tuple[np.ndarray, np.ndarray]:
    """(prob (L, H, W), last tokens (T, H, W, C)) for one scan."""
    features = torch.from_numpy(prepared.features)[None]
    paths = [batch_csr([keys]) for keys in prepared.keys]
    logits, cell_feats = bundle.network(features, paths, return_features=True)
    prob = torch.sigmoid(logits[0]).numpy()
    prob = np.where(prepared.layer_map.valid, prob, 0.0).astype(np.float32)
    return prob, cell_feats[0].numpy()


@torch.inference_mode()
def score_points(bundle: ModelBundle, prepared: PreparedMap, prob: np.ndarray,
                 cell_feats: np.ndarray, rule: str | None = None) -> np.ndarray:
    """The probability of being virtual for every input point, in input order (rule: the bundle's
    unprojection unless given; "refined" needs a bundle with a refinement head)."""
    rule = rule or bundle.pipeline.unprojection
    layer_map = prepared.layer_map
    if rule == "eq5":
        return unproject_eq5(layer_map, prob)
    if rule == "nearest_sampled":
        return unproject_nearest_sampled(layer_map, prob)
    if rule == "refined":
        if bundle.refinement is None:
            raise ValueError(f"model {bundle.name!r} has no refinement head; use eq5 or nearest_sampled")
        count = layer_map.order.size
        sorted_scores = np.empty(count, dtype=np.float32)
        # In chunks: the point features are ~50 floats a point, 2 GB for a 10M-point scan at once,
        # and the per-point layer bookkeeping another 0.7 GB.
        for start in range(0, count, REFINE_CHUNK):
            part = sorted_point_layers(layer_map, start, start + REFINE_CHUNK)
            feats = point_features(layer_map, part, prob, cell_feats)
            sorted_scores[start:start + REFINE_CHUNK] = torch.sigmoid(
                bundle.refinement(torch.from_numpy(feats))).numpy()
        return scatter_to_input(layer_map, sorted_scores)
    raise ValueError(f"unknown unprojection rule {rule!r}")
