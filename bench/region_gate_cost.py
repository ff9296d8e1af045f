"""Seconds of the region gate (model/ghost_regions.py) beside the rest of `vpr clean`'s method.

    .venv/bin/python -m bench.region_gate_cost [--sizes 1,10]

The street of bench.pipeline_bench (0.15-degree step, tiled with millimetre jitter to the size),
cleaned in-process by the installed model without its gate and with it (best of two each); the
gate's own stage as `vpr clean` runs it (the step from the map's returns per pixel, the flagged
points linked into regions, the verdict). Prints a markdown table (docs/PERFORMANCE.md).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from bench.pipeline_bench import street_points
from model.checkpoint import load_bundle
from model.clean import clean_points, set_cpu_threads


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1,10", help="millions of points, comma-separated")
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle()
    if bundle.pipeline.region_gate is None:
        raise SystemExit(f"{bundle.name} has no region gate")
    threshold = bundle.pipeline.threshold
    print(f"{bundle.name}, gate: {bundle.pipeline.region_gate.describe()}, threshold {threshold}")
    print("| points | flagged | method without the gate | with it | the gate's stage | kept by it |")
    print("|---|---|---|---|---|---|")
    clean_points(street_points(0.2), bundle)     # warm-up: torch's first call
    for millions in (float(s) for s in args.sizes.split(",")):
        points = street_points(millions)
        wall = {False: float("inf"), True: float("inf")}
        stage, result = float("inf"), None
        for _ in range(2):
            for gate in (False, True):
                started = time.perf_counter()
                result = clean_points(points, bundle, region_gate=gate)
                wall[gate] = min(wall[gate], time.perf_counter() - started)
                if gate:
                    stage = min(stage, result.seconds["region_gate"])
        flagged = int((result.labels == 1).sum()) + result.region_gate_kept
        print(f"| {len(points) / 1e6:.1f}M | {flagged:,} | {wall[False]:.2f} s | {wall[True]:.2f} s | "
              f"{stage:.2f} s | {result.region_gate_kept:,} |", flush=True)


if __name__ == "__main__":
    main()
