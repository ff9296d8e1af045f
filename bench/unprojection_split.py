"""Where a model's unprojection time goes: the refinement head's point features (with and
without the mirror columns and the network's cell columns), the head itself, and the vote.

    PYTHONPATH=. .venv/bin/python -m bench.unprojection_split model/weights/v14.pt model/weights/default.pt

bench.pipeline_bench's 1M-point street (ghost-heavy: about half its points pass the head's gate),
everything on one thread so that the parts add up (`vpr clean` runs the head's chunks on two),
best of three after a warm-up. Prints one row per model.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from bench.head_cost import best_seconds
from bench.pipeline_bench import street_points
from model.checkpoint import load_bundle
from model.clean import set_cpu_threads
from model.inference import gated_points, predict_cells
from model.prepare import prepare
from model.refinement import MapTables, MirrorGeometry, point_features
from model.unprojection import sorted_point_layers
from model.vote import vote_scores


def split_row(path: Path, points: np.ndarray) -> dict:
    bundle = load_bundle(path)
    head = bundle.refinement
    if head is None or bundle.vote is None:
        raise SystemExit(f"{path}: the model has no refinement head and vote to time")
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels, {})
    row = {"model": bundle.name, "inference": best_seconds(lambda: predict_cells(bundle, prepared), 2)}
    prob, cells = predict_cells(bundle, prepared)
    layer_map, tables = prepared.layer_map, MapTables.of(prob)
    scores, gated = gated_points(layer_map, tables, prob.shape[1:])   # the points the head judges
    layers = sorted_point_layers(layer_map, gated)
    mirror = MirrorGeometry.of(prepared, head.mirror) if head.mirror else None
    row.update(gated_points=int(gated.size), cell_columns=int(cells.shape[-1]), mirror_version=head.mirror)
    row["features"] = best_seconds(lambda: point_features(layer_map, layers, prob, cells, tables, mirror), 3)
    row["features without mirror columns"] = best_seconds(
        lambda: point_features(layer_map, layers, prob, cells, tables, None), 3)
    row["features without mirror or cell columns"] = best_seconds(
        lambda: point_features(layer_map, layers, prob, None, tables, None), 3)
    features = torch.from_numpy(point_features(layer_map, layers, prob, cells, tables, mirror))
    with torch.inference_mode():
        row["head"] = best_seconds(lambda: head(features), 3)
        scores[gated] = torch.sigmoid(head(features)).numpy()
    row["vote"] = best_seconds(lambda: vote_scores(bundle.vote, prepared.points, scores.copy()), 3)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", type=Path, nargs="+")
    args = parser.parse_args()
    set_cpu_threads()
    torch.set_num_threads(1)
    points = street_points(1).astype(np.float64)
    for path in args.models:
        row = split_row(path, points)
        print(" | ".join(f"{key} {value:.2f} s" if isinstance(value, float) else f"{key} {value}"
                         for key, value in row.items()), flush=True)


if __name__ == "__main__":
    main()
