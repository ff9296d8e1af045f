"""Two models split by scan size: a scan with fewer than N points judged by one (the coarser
map's), the others by the second (the finer map's), each at its own threshold; every set's figures
for each N (docs/RESULTS.md, "High halls in training: vpr-cpu-v19").

    .venv/bin/python -m bench.size_routing runs/cpu_v14.pt runs/cpu_v19.pt --set test=data/test \
        --set base_pump=data/base_pump ... --min-points 0,100000,200000 --json docs/results/routing.json

A 256 x 512 map has 131,072 cells: a scan of 30,000 points leaves most of them empty, where the
same scan fills a 128 x 256 map. The scores come from bench.ensemble's cache (scored as `vpr
evaluate` does, once per model and scan). N = 0 is the second model alone.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from bench.ensemble import cached_scores, figures_cell, own_threshold, set_figures
from cli.inputs import validation_group


def routed_decisions(labels: list[np.ndarray], small_scores: list[np.ndarray], large_scores: list[np.ndarray],
                     small_threshold: float, large_threshold: float, min_points: int) -> list[np.ndarray]:
    """Per scan, 1.0 where the point is removed: by the first model's scores and threshold when
    the scan has fewer than `min_points` points, else by the second's."""
    decided = []
    for scan, small, large in zip(labels, small_scores, large_scores):
        scores, threshold = (large, large_threshold) if len(scan) >= min_points else (small, small_threshold)
        decided.append((scores >= threshold).astype(np.float32))
    return decided


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("small", type=Path, help="the model for scans under --min-points points")
    parser.add_argument("large", type=Path, help="the model for the others")
    parser.add_argument("--set", action="append", required=True, help="NAME=DIR or NAME=DIR/*")
    parser.add_argument("--min-points", default="0,100000,200000,300000",
                        help="comma-separated sizes N: scans of N points or more go to LARGE")
    parser.add_argument("--cache", type=Path, default=Path("runs/ensemble"))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    from model.clean import set_cpu_threads

    set_cpu_threads()
    try:
        sizes = [int(size) for size in args.min_points.split(",") if size.strip()]
        sets = dict(map(validation_group, args.set))
    except ValueError as error:
        raise SystemExit(f"error: {error}")
    thresholds = own_threshold(args.small), own_threshold(args.large)
    scored = {name: (cached_scores(args.small, name, paths, args.cache),
                     cached_scores(args.large, name, paths, args.cache)[1]) for name, paths in sets.items()}
    results = []
    for size in sizes:
        row = {"small": args.small.stem, "large": args.large.stem, "thresholds": thresholds, "min_points": size,
               "sets": {name: set_figures(labels, routed_decisions(labels, small, large, *thresholds, size), 0.5)
                        for name, ((labels, small), large) in scored.items()}}
        results.append(row)
        print(f"scans of {size:,} points or more to {args.large.stem}: "
              + ", ".join(figures_cell(n, f) for n, f in row["sets"].items()), flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
