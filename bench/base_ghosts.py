"""How many ghosts `vpr synth --base` puts into scans of a user's scene: points and virtual share per seed.

    python -m bench.base_ghosts ../shared/fixtures/real/pumpAVisualReferenceImage.e57 --seeds 6 --step 0.3
"""
from __future__ import annotations

import argparse
import time

from model.synth import ScannerParams, generate_scan_from_base, load_base


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", help="mesh or point-cloud PLY, or a scan file")
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--step", type=float, default=0.3, help="scanner angular step, degrees")
    args = parser.parse_args()
    base = load_base(args.base)
    print("seed  points  virtual  share  seconds")
    for seed in range(args.seeds):
        start = time.perf_counter()
        scan = generate_scan_from_base(base, seed, ScannerParams(step_deg=args.step), randomize_scanner=False)
        share = scan.virtual_count / max(len(scan), 1)
        print(f"{seed:4d} {len(scan):7d} {scan.virtual_count:8d} {share:6.1%} {time.perf_counter() - start:8.1f}")


if __name__ == "__main__":
    main()
