"""How well the version-3 mirror columns tell first-return ghosts from real first returns
(docs/RESULTS.md, "Mirrors set in a surface: the version-3 columns").

    .venv/bin/python -m bench.wall_mirror_evidence data/val/office_000500.npy data/rr_val/random_reflectors_000501.npy

A mirror gives no return of its own, so its ghosts are first returns. For ghosts and for real
points that are their pixel's first return: the share in a hole of a surface (wall_planes: a
surface they lie behind on both sides of two axes or more), and, of those, the share whose image
in that surface's plane has a return within 0.3 m of its range.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from model.checkpoint import DEFAULT_MODEL, load_bundle
from model.prepare import prepare
from model.refinement import MIRROR_COLUMNS, MIRROR_MIN_DEPTH, MirrorGeometry, mirror_columns
from model.training import load_labelled
from model.unprojection import sorted_point_layers

NEAR_M = 0.3


def main() -> None:
    bundle = load_bundle(DEFAULT_MODEL)
    print("| scan | group | points | in a hole | image near a return (of those in a hole) |\n|---|---|---|---|---|")
    for name in sys.argv[1:]:
        points, labels = load_labelled(Path(name))
        prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
        layer_map = prepared.layer_map
        layers = sorted_point_layers(layer_map)
        columns = mirror_columns(layer_map, layers, MirrorGeometry.of(prepared, 3))
        enclosure_at = MIRROR_COLUMNS[2]
        has, gap_1m = columns[enclosure_at + 1], columns[enclosure_at + 2]
        sorted_labels = labels[layer_map.order]
        first = layers.range - layer_map.t_min.reshape(-1)[layers.pixel] <= MIRROR_MIN_DEPTH
        for group, chosen in (("ghosts, first returns", first & (sorted_labels == 1)),
                              ("real, first returns", first & (sorted_labels == 0))):
            if not chosen.any():
                continue
            hole = chosen & (has == 1)
            near = (gap_1m[hole] < np.tanh(NEAR_M)).mean() if hole.any() else float("nan")
            print(f"| {Path(name).stem} | {group} | {chosen.sum():,} | {hole.sum() / chosen.sum():.3f} | {near:.3f} |")


if __name__ == "__main__":
    main()
