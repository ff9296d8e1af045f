"""What the installed model removes from an empty box room around the scanner: no reflector, so
every removed point is a false positive.

    .venv/bin/python -m bench.empty_room [--millions 0.2 1 3]

The cloud is bench.formats_bench's `scan_like` (a 24 x 16 x 7 m box of bare walls, floor and
ceiling, the scanner at its centre, an azimuth x elevation grid of -69 to +80 degrees, 2 mm
range noise, intensity falling with range), moved back to the scanner's frame. Prints the share
removed with the intensity and by geometry alone, per size.
"""
from __future__ import annotations

import argparse

import numpy as np

from bench.formats_bench import SITE_OFFSET, scan_like
from model.checkpoint import load_bundle
from model.clean import clean_points, set_cpu_threads


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--millions", type=float, nargs="+", default=[0.2, 1.0, 3.0])
    parser.add_argument("--model")
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model)
    print(f"| points | removed, intensity read | removed, geometry alone |\n|---|---|---|")
    for millions in args.millions:
        points, columns = scan_like(millions)
        points = points - SITE_OFFSET
        shares = [clean_points(points, bundle, intensity=intensity).removed / len(points)
                  for intensity in (columns["intensity"], None)]
        print(f"| {len(points):,} | {100 * shares[0]:.2f} % | {100 * shares[1]:.2f} % |", flush=True)


if __name__ == "__main__":
    main()
