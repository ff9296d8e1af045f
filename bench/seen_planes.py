"""Which points behind their pixel's first surface lie in the plane of a first surface around it?

    .venv/bin/python -m bench.seen_planes model/weights/default.pt data/fresh_free/symmetric_001613.npy

For each labelled scan, the points more than MIRROR_MIN_DEPTH behind their pixel's first surface
(the points the mirror columns reflect), split by label and by the model's decision as `vpr
evaluate --method model` makes it (the file's intensity read): the share of each group within
0.4 m of the plane of a first surface around its pixel (model.refinement.seen_planes), over the
eight neighbours and over three pixels out; and, as what versions 1-3 of the mirror columns
already say, the share whose pixel's own first surface plane lies within 0.3 m (a surface seen at
a grazing angle, several metres of it to a pixel) and the share whose mirror image in that plane
has a return within 0.2 m. Real points removed that lie in a neighbour's plane, where the ghosts
the model removes do not, are what version 4 of the mirror columns was made to tell apart
(docs/RESULTS.md, "Real streets seen past poles").
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

NEAR_PLANE_M = 0.4


def group_shares(labels: np.ndarray, removed: np.ndarray, columns: dict[str, np.ndarray]) -> list[dict]:
    """Per group of (label, removed) the number of points and the share of each boolean column."""
    groups = {"real removed": ~labels & removed, "real kept": ~labels & ~removed,
              "ghost removed": labels & removed, "ghost kept": labels & ~removed}
    return [{"group": name, "points": int(mask.sum()),
             **{column: float(values[mask].mean()) if mask.any() else float("nan") for column, values in columns.items()}}
            for name, mask in groups.items()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path)
    parser.add_argument("files", type=Path, nargs="+", help="labelled scans")
    args = parser.parse_args()
    from cli.evaluate_command import model_scores_of_scan
    from model.checkpoint import load_bundle
    from model.clean import set_cpu_threads
    from model.prepare import prepare
    from model.refinement import MIRROR_MIN_DEPTH, MirrorGeometry, mirror_columns, seen_planes
    from model.scan_io import read_scan
    from model.scan_io.origin import sidecar_origin
    from model.unprojection import sorted_point_layers

    set_cpu_threads()
    bundle = load_bundle(args.model)
    print("| scan | group | points behind | in a neighbour's plane | within 3 pixels | in its own pixel's plane | image has a return |")
    print("|---|---|---|---|---|---|---|")
    for path in args.files:
        scan = read_scan(path)
        labels, scores = model_scores_of_scan(path, scan, bundle)
        points = scan.points.astype(np.float64) - np.asarray(sidecar_origin(path) or (0.0, 0.0, 0.0))
        prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
        layer_map = prepared.layer_map
        layers = sorted_point_layers(layer_map)
        mirror = MirrorGeometry.of(prepared, 2)
        has_image, gap_1m, *_ = mirror_columns(layer_map, layers, mirror)
        behind = np.flatnonzero(layers.range - layer_map.t_min.reshape(-1)[layers.pixel] > MIRROR_MIN_DEPTH)
        near, wide = seen_planes(layer_map, layers, mirror, behind)
        sorted_points = mirror.points[layers.position[behind]].astype(np.float64)
        pixel = layers.pixel[behind]
        own_plane = np.abs(np.einsum("ij,ij->i", sorted_points - mirror.surface[pixel], mirror.normals[pixel]))
        order = layer_map.order[layers.position[behind]]
        rows = group_shares(labels[order].astype(bool), scores[order] >= bundle.pipeline.threshold,
                            {"near": near < NEAR_PLANE_M, "wide": wide < NEAR_PLANE_M, "own": own_plane < 0.3,
                             "image": (has_image[behind] > 0) & (gap_1m[behind] < np.tanh(0.2))})
        for row in rows:
            if row["points"]:
                print(f"| {path.name} | {row['group']} | {row['points']:,} | {row['near']:.2f} | {row['wide']:.2f} | "
                      f"{row['own']:.2f} | {row['image']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
