"""What reading the intensity costs: `clean_points` on one ray-traced street scan with its
intensity (the intensity vote) and without (the geometry vote), the installed model.

    .venv/bin/python -m bench.intensity_cost [--seed 4242] [--repeats 3]

Prints the median seconds of each stage over the repeats, after one warm-up run of each.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from model.checkpoint import load_bundle
from model.clean import clean_points, set_cpu_threads
from model.synth import ScannerParams, generate_scan


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seed", type=int, default=4242)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle()
    scan = generate_scan("street", args.seed, ScannerParams(step_deg=0.15), randomize_scanner=False)
    points = scan.points.astype(np.float64)
    runs = {"with intensity": scan.intensity, "geometry alone": None}
    figures = {}
    for name, intensity in runs.items():
        clean_points(points, bundle, intensity=intensity)          # warm-up
        seconds = []
        for _ in range(args.repeats):
            started = time.perf_counter()
            result = clean_points(points, bundle, intensity=intensity)
            seconds.append({**result.seconds, "total": time.perf_counter() - started})
        figures[name] = {stage: float(np.median([s[stage] for s in seconds])) for stage in seconds[0]}
        figures[name]["intensity_used"] = result.intensity_used
    print(json.dumps({"model": bundle.name, "points": len(points), "repeats": args.repeats, "median_seconds": figures},
                     indent=1))


if __name__ == "__main__":
    main()
