"""What reading the intensity costs: `clean_points` on one ray-traced street scan with its
intensity (the intensity vote) and without (the geometry vote), the installed model or those given.

    .venv/bin/python -m bench.intensity_cost [--seed 4242] [--repeats 3] [--model FILE ...]

Prints the median seconds of each stage over the repeats, after one warm-up run of each; with
several models, each model's runs in turn, round after round (the machine's speed drifts).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from model.checkpoint import load_bundle
from model.clean import clean_points, set_cpu_threads
from model.synth import ScannerParams, generate_scan


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seed", type=int, default=4242)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--model", type=Path, nargs="+", help="model files (default: the installed one)")
    args = parser.parse_args()
    set_cpu_threads()
    bundles = [load_bundle(path) for path in args.model] if args.model else [load_bundle()]
    scan = generate_scan("street", args.seed, ScannerParams(step_deg=0.15), randomize_scanner=False)
    points = scan.points.astype(np.float64)
    runs = {"with intensity": scan.intensity, "geometry alone": None}
    for bundle in bundles:
        for intensity in runs.values():
            clean_points(points, bundle, intensity=intensity)          # warm-up
    seconds = {(b, name): [] for b in range(len(bundles)) for name in runs}
    intensity_used = {}
    for _ in range(args.repeats):
        for b, bundle in enumerate(bundles):
            for name, intensity in runs.items():
                started = time.perf_counter()
                result = clean_points(points, bundle, intensity=intensity)
                seconds[b, name].append({**result.seconds, "total": time.perf_counter() - started})
                intensity_used[b, name] = result.intensity_used
    for b, bundle in enumerate(bundles):
        figures = {name: {**median_stages(seconds[b, name]), "intensity_used": intensity_used[b, name]}
                   for name in runs}
        print(json.dumps({"model": bundle.name, "points": len(points), "repeats": args.repeats,
                          "median_seconds": figures}, indent=1))


def median_stages(runs: list[dict]) -> dict:
    """Each stage's median seconds over runs of `clean_points` (their seconds and total)."""
    return {stage: float(np.median([run[stage] for run in runs])) for stage in runs[0]}


if __name__ == "__main__":
    main()
