"""What the installed model removes from bare rooms around the scanner: no reflector, so every
removed point is a false positive.

    .venv/bin/python -m bench.empty_room [--millions 0.2 1 10] [--whole-sphere] [--model FILE]

Three rooms, each an azimuth x elevation grid with 2 mm range noise and an intensity falling with
range, as scan_like's:
- `box`: bench.formats_bench's `scan_like` (24 x 16 x 7 m, the scanner at its very centre,
  elevations -69..+80 degrees), moved back to the scanner's frame;
- `corridor`: 20 x 3 x 3 m, the scanner 1.6 m above the floor, -60..+90 degrees (a phase-based
  scanner's field of view);
- `room`: 16 x 10 x 3 m, the same scanner.
Prints the share removed with the intensity and by geometry alone, and the share of points
outside the elevations the model judges (model/elevation_band.py). `--whole-sphere` judges every
point, as models did before they recorded their band.
"""
from __future__ import annotations

import argparse

import numpy as np

from bench.formats_bench import SITE_OFFSET, scan_like
from model.checkpoint import load_bundle
from model.clean import clean_points, set_cpu_threads


def bare_room(count: int, low_deg: float = -60.0, high_deg: float = 90.0, half=(10.0, 1.5),
              scanner_height: float = 1.6, ceiling: float = 3.0) -> np.ndarray:
    """A bare box (half extents `half` in x and y, floor to `ceiling` metres) scanned from
    `scanner_height` on a regular azimuth x elevation grid of `count` pulses."""
    columns = int(np.sqrt(count * 360 / (high_deg - low_deg)))
    rows = int(np.ceil(count / columns))
    azimuth = np.repeat(np.linspace(-np.pi, np.pi, columns, endpoint=False), rows)[:count]
    elevation = np.tile(np.radians(np.linspace(low_deg, high_deg, rows)), columns)[:count]
    direction = np.column_stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                                 np.sin(elevation)])
    up = direction[:, 2]
    to_walls = np.min(np.array(half) / np.maximum(np.abs(direction[:, :2]), 1e-9), axis=1)
    to_floor_or_ceiling = np.where(up > 0, (ceiling - scanner_height) / np.maximum(up, 1e-9),
                                   scanner_height / np.maximum(-up, 1e-9))
    ranges = np.minimum(to_walls, to_floor_or_ceiling) + np.random.default_rng(0).normal(0, 0.002, count)
    return direction * ranges[:, None]


def rooms(millions: float) -> dict[str, np.ndarray]:
    count = int(millions * 1e6)
    return {"box": scan_like(millions)[0] - SITE_OFFSET,
            "corridor": bare_room(count),
            "room": bare_room(count, half=(8.0, 5.0))}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--millions", type=float, nargs="+", default=[0.2, 1.0, 10.0])
    parser.add_argument("--model")
    parser.add_argument("--whole-sphere", action="store_true", help="judge every elevation (no band)")
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model)
    if args.whole_sphere:
        bundle.pipeline = bundle.pipeline.model_copy(update={"elevation_band_deg": None})
    print("| room | points | removed, intensity read | removed, geometry alone | outside the band, kept |\n"
          "|---|---|---|---|---|")
    for millions in args.millions:
        for name, points in rooms(millions).items():
            # scan_like's intensity: a fall-off with range and a scanner's noise.
            noise = np.random.default_rng(1).normal(scale=800, size=len(points))
            intensity = np.clip(60000 / (1 + np.linalg.norm(points, axis=1)) + noise, 0, 65535)
            results = [clean_points(points, bundle, intensity=value) for value in (intensity, None)]
            shares = [100 * result.removed / len(points) for result in results]
            outside = 100 * results[0].outside_band / len(points)
            print(f"| {name} | {len(points):,} | {shares[0]:.2f} % | {shares[1]:.2f} % | {outside:.1f} % |", flush=True)


if __name__ == "__main__":
    main()
