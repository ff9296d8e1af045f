"""Measure the generator: points, virtual share and seconds per scan for every scene kind.

    python -m model.synth.survey --seeds 8              # the default scanner (0.3 degrees)
    python -m model.synth.survey --seeds 8 --random     # randomized scanners, as for training

Prints one Markdown table row per kind (the table in docs/SYNTHETIC_DATA.md).
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from model.synth.generate import SCENE_KINDS, generate_scan
from model.synth.scanner import ScannerParams


HEADER = ("| kind | pulses | points (mean, min-max) | virtual share (median, min-max) | s/scan (mean, max) |\n"
          "|---|---|---|---|---|")


def survey(kinds, seeds: int, step: float, randomized: bool):
    """Yield one table row per kind."""
    for kind in kinds:
        scans = [generate_scan(kind, seed, None if randomized else ScannerParams(step_deg=step),
                               randomize_scanner=randomized) for seed in range(seeds)]
        points = np.array([len(s) for s in scans]) / 1e3
        share = np.array([100.0 * s.virtual_share for s in scans])
        seconds = np.array([s.seconds for s in scans])
        pulses = np.mean([s.scanner.pulse_count for s in scans]) / 1e3
        yield (f"| {kind} | {pulses:.0f}k | {points.mean():.0f}k ({points.min():.0f}k-{points.max():.0f}k) "
               f"| {np.median(share):.1f}% ({share.min():.1f}-{share.max():.1f}%) "
               f"| {seconds.mean():.2f} ({seconds.max():.2f}) |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8, help="seeds 0..N-1 per kind")
    parser.add_argument("--step", type=float, default=0.3, help="fixed angular step (degrees)")
    parser.add_argument("--random", action="store_true", help="randomize the scanner per scan instead")
    parser.add_argument("--kinds", default=",".join(SCENE_KINDS))
    args = parser.parse_args()
    print(f"# {os.cpu_count()} CPUs; {'randomized scanner' if args.random else f'step {args.step} deg'}; "
          f"seeds 0..{args.seeds - 1}", flush=True)
    print(HEADER, flush=True)
    for row in survey(args.kinds.split(","), args.seeds, args.step, args.random):
        print(row, flush=True)


if __name__ == "__main__":
    main()
