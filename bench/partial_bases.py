"""Base scenes that look like a real scan and come from no real file: a reflector-free synthetic
scan, cut to an azimuth sector (as a survey set-up that scans one side), saved as a point-cloud
PLY for `vpr synth --base`. Ghost scans of such bases measure a model on splatted scan geometry
and a partial field of view without spending the one real scan we have (the plant room).

    .venv/bin/python -m bench.partial_bases -o data/partial_bases --seeds 600-605
    for f in data/partial_bases/*.ply; do .venv/bin/vpr synth -o data/base_val --base $f --count 2 --seed 5000; done
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import open3d as o3d

from bench.error_breakdown import seed_range
from model.synth import generate_scan

NEAR_GROUND_M = 3.0   # the ground around the scanner is kept whole: every set-up sees its own feet


def sector_cloud(seed: int) -> np.ndarray:
    scan = generate_scan("no_reflector", seed)
    rng = np.random.default_rng(seed)
    width = np.radians(rng.uniform(80.0, 160.0))
    start = rng.uniform(0.0, 2.0 * np.pi)
    azimuth = np.mod(np.arctan2(scan.points[:, 1], scan.points[:, 0]) - start, 2.0 * np.pi)
    near = np.hypot(scan.points[:, 0], scan.points[:, 1]) < NEAR_GROUND_M
    return scan.points[(azimuth < width) | near].astype(np.float64)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", type=Path, required=True)
    parser.add_argument("--seeds", type=seed_range, default=seed_range("600-605"),
                        help="no_reflector seeds, FIRST-LAST")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:
        points = sector_cloud(seed)
        path = args.out / f"partial_{seed:06d}.ply"
        o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)))
        print(f"{path}: {len(points):,} points")


if __name__ == "__main__":
    main()
