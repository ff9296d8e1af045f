"""How far decisions per region could carry a model's scores: each region judged by its truth.

    .venv/bin/python -m bench.region_oracle model/weights/default.pt \\
        --val data/val data/rr_val data/val_wide data/rr_val_wide data/rooms_val --thresholds 0.05 0.1 0.2 0.3 0.35 \\
        [--cell-steps 2] [--range-share 0.05]

The points at each threshold are linked into regions as the region gate links them
(model/ghost_regions.py: cells of --cell-steps of the scanner's step and --range-share of range,
the gate's own by default), and each region is removed whole where most of its points are
virtual: the best any rule deciding per region could do with these regions (pooled P / R / F1
over the sets). Scores from bench.ensemble's cache, ungated.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import model.ghost_regions as ghost_regions
from bench.region_gate import mean_scores
from cli.evaluate_command import scan_files
from model.evaluation import metrics_from_counts


def oracle_removed(points: np.ndarray, scores: np.ndarray, labels: np.ndarray, threshold: float,
                   step_deg: float, cell_steps: float = ghost_regions.REGION_CELL_STEPS,
                   range_share: float = ghost_regions.REGION_RANGE_SHARE) -> np.ndarray:
    """The points at `threshold` whose region (cells as ghost_regions.region_labels) is mostly virtual."""
    where = np.flatnonzero(scores >= threshold)
    out = np.zeros(len(scores), dtype=bool)
    if len(where) == 0:
        return out
    xyz = np.asarray(points[where, :3], dtype=np.float64)
    _, region = np.unique(ghost_regions.region_labels(xyz, step_deg, cell_steps, range_share), return_inverse=True)
    virtual_share = np.bincount(region, weights=labels[where]) / np.bincount(region)
    out[where[virtual_share[region] > 0.5]] = True
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, nargs="+", help="a model file; several: their scores' mean")
    parser.add_argument("--val", type=Path, nargs="+", required=True)
    parser.add_argument("--thresholds", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.3, 0.35])
    parser.add_argument("--cell-steps", type=float, default=ghost_regions.REGION_CELL_STEPS)
    parser.add_argument("--range-share", type=float, default=ghost_regions.REGION_RANGE_SHARE)
    parser.add_argument("--cache", type=Path, default=Path("runs/ensemble"))
    args = parser.parse_args()
    counts = {t: [0, 0, 0, 0] for t in args.thresholds}
    for directory in args.val:
        labels, scores = mean_scores(args.model, directory, args.cache)
        for path, lab, sc in zip(scan_files([directory]), labels, scores):
            points = np.load(path, mmap_mode="r")
            step = ghost_regions.angular_step_deg(points)
            for t in args.thresholds:
                removed = oracle_removed(points, sc, lab, t, step, args.cell_steps, args.range_share)
                c = counts[t]
                c[0] += int((removed & lab).sum())
                c[1] += int((removed & ~lab).sum())
                c[2] += int((~removed & lab).sum())
                c[3] += len(lab)
    print(f"cells of {args.cell_steps:g} steps and {args.range_share:g} of range")
    for t, (tp, fp, fn, n) in counts.items():
        m = metrics_from_counts(tp, fp, fn, n)
        print(f"regions at {t:.2f}, each by its majority: F1 {m['f1']:.4f} (P {m['precision']:.4f}, R {m['recall']:.4f})")


if __name__ == "__main__":
    main()
