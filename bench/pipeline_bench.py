"""Seconds per stage of the method on these CPUs, from 1M to 10M points.

    .venv/bin/python -m bench.pipeline_bench [--model PATH] [--sizes 1,10] [--skip-process] [--installed-only]
    .venv/bin/python -m bench.pipeline_bench --process-only --process-runs 5 --sizes 1 --checkout ../before

Stages timed in-process (best of two runs): projection (the Layer-Wise Nearest Point Map), normals, paths and
features, one inference, unprojection. Then `vpr clean` as a whole process (start-up, reading and
writing included), with its peak RSS. The scans are ray-traced street scans (0.15 degree step,
about 1.3M points); larger sizes repeat the scan with millimetre jitter, as a denser scanner would.
Prints a markdown table; docs/PERFORMANCE.md keeps the latest one.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from model.checkpoint import ModelBundle, load_bundle
from model.clean import clean_points, set_cpu_threads
from model.config import PipelineConfig
from model.network import NetworkConfig, VirtualPointNet
from model.synth import ScannerParams, generate_scan


def street_points(millions: float, seed: int = 4242) -> np.ndarray:
    base = generate_scan("street", seed, ScannerParams(step_deg=0.15), randomize_scanner=False).points
    base = base.astype(np.float64)
    reps = max(1, int(np.ceil(millions * 1e6 / len(base))))
    rng = np.random.default_rng(seed)
    tiles = [base] + [base + rng.normal(scale=0.003, size=base.shape) for _ in range(reps - 1)]
    return np.concatenate(tiles)[: int(millions * 1e6)]


def untrained_bundle(height: int, width: int) -> ModelBundle:
    """Timing only: inference cost does not depend on the weights' values."""
    network = VirtualPointNet(NetworkConfig.preset("cpu")).eval()
    return ModelBundle("timing-only", PipelineConfig(height=height, width=width), network)


def stage_row(label: str, points: np.ndarray, bundle: ModelBundle, repeats: int = 2) -> str:
    best: dict[str, float] = {}
    for _ in range(repeats):
        result = clean_points(points, bundle)
        for stage, seconds in result.seconds.items():
            best[stage] = min(best.get(stage, np.inf), seconds)
    total = sum(best.values())
    cells = " | ".join(f"{best[s]:.2f}" for s in ("projection", "normals", "paths_and_features",
                                                  "inference", "unprojection"))
    return f"| {label} | {len(points) / 1e6:.1f}M | {cells} | {total:.2f} |"


def process_row(points: np.ndarray, model: Path | None, checkout: Path | None = None) -> str:
    """`vpr clean` of `points` as a whole process; `checkout`: run that directory's code (a
    `git worktree` of another commit, to compare start-ups in one sitting), else this one's."""
    with tempfile.TemporaryDirectory() as tmp:
        scan = Path(tmp) / "scan.npy"
        np.save(scan, points.astype(np.float32))
        report = Path(tmp) / "report.json"
        command = [sys.executable, "-m", "cli.main", "clean", str(scan), "-o", str(Path(tmp) / "out.npy"), "-q",
                   "--report", str(report)]
        if model:
            command += ["--model", str(Path(model).resolve())]
        start = time.perf_counter()
        subprocess.run(command, check=True, cwd=checkout)   # `-m cli.main` imports from the working directory
        seconds = time.perf_counter() - start
        # The process's own high-water mark: a fork of this (large) process would count ours too.
        peak_mb = json.loads(report.read_text())["peak_memory_mb"]
    where = f" ({checkout})" if checkout else ""
    return f"| `vpr clean` whole process{where} | {len(points) / 1e6:.1f}M | {seconds:.2f} s | {peak_mb:.0f} MB |"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--model", type=Path, help="model for the whole-process runs (default: installed)")
    parser.add_argument("--sizes", default="1,10", help="millions of points")
    parser.add_argument("--skip-process", action="store_true")
    parser.add_argument("--installed-only", action="store_true",
                        help="only the installed model: no untrained 256 x 512 and 512 x 1024 rows")
    parser.add_argument("--process-only", action="store_true", help="only the whole-process runs")
    parser.add_argument("--process-runs", type=int, default=1, help="rounds of whole-process runs")
    parser.add_argument("--checkout", type=Path, action="append",
                        help="also run the whole process from this checkout's code (repeatable; each "
                             "round runs this one, then each checkout, alternately)")
    args = parser.parse_args()
    set_cpu_threads()
    sizes = [float(s) for s in args.sizes.split(",")]
    clouds = {size: street_points(size) for size in sizes}
    if args.process_only:
        return print_process_rows(clouds, args.model, args.process_runs, args.checkout or [])
    print(f"torch threads: {torch.get_num_threads()}, cores: {os.cpu_count()}\n")
    print("| pipeline | points | projection | normals | paths + features | inference | unprojection | total |")
    print("|---|---|---|---|---|---|---|---|")
    installed = load_bundle(args.model)
    bundles = [] if args.installed_only else [("cpu preset, 256 x 512", untrained_bundle(256, 512)),
                                              ("cpu preset, 512 x 1024", untrained_bundle(512, 1024))]
    bundles.insert(0, (f"{installed.name}, {installed.pipeline.height} x {installed.pipeline.width}, "
                       f"{installed.pipeline.unprojection}", installed))
    for label, bundle in bundles:
        for size, points in clouds.items():
            print(stage_row(label, points, bundle), flush=True)
    del bundles
    if not args.skip_process:
        print_process_rows(clouds, args.model, args.process_runs, args.checkout or [])


def print_process_rows(clouds: dict, model: Path | None, runs: int, checkouts: list[Path]) -> None:
    print("\n| run | points | wall time | peak RSS |\n|---|---|---|---|")
    for points in clouds.values():
        for _ in range(runs):
            for checkout in [None, *checkouts]:
                print(process_row(points, model, checkout), flush=True)


if __name__ == "__main__":
    main()
