"""`vpr synth`: write labelled synthetic scans (ray-traced procedural scenes) in the 3DRN layout.

    vpr synth -o data/synth --kinds street,office --count 100 --seed 0
    vpr synth -o data/synth --base my_scene.ply --count 20 --step 0.3
    vpr synth -o data/synth --base my_scan.e57 --count 20

Each scan is DIR/KIND_SEED.npy (N x 4 float32: x, y, z, label), .intensity.npy and .json.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from model.errors import ScanInputError
from model.synth import (BASE_KIND, SCENE_KINDS, ScannerRanges, generate_scan, generate_scan_from_base,
                         load_base, write_3drn)
from model.synth.writer import scan_stem


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "synth", help="generate labelled synthetic scans for training",
        description="Ray-trace procedural scenes (or a base scene with random reflectors) into "
                    "labelled terrestrial scans: DIR/KIND_SEED.npy (N x 4 float32 x, y, z, label; "
                    "1 = virtual), .intensity.npy and .json. The same kind and seed give identical files.")
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="DIR",
                        help="folder to write the scans into (created if missing)")
    parser.add_argument("--kinds", default=None, metavar="K1,K2",
                        help=f"comma-separated scene kinds out of {','.join(SCENE_KINDS)} "
                             "(default: all of them, or none when --base is given)")
    parser.add_argument("--count", type=int, default=1, metavar="N", help="scans per kind (default 1)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="first seed; scan i of a kind has seed S + i (default 0)")
    parser.add_argument("--step", type=float, default=None, metavar="DEG",
                        help="fixed angular step in degrees (default: random per scan, 0.15..0.5)")
    view = parser.add_mutually_exclusive_group()
    view.add_argument("--elevation", type=float, nargs=2, default=None, metavar=("LOW", "HIGH"),
                      help="the scanner's vertical field of view in degrees (default -40 60)")
    view.add_argument("--wide-elevation", action="store_true",
                      help="draw the field of view per scan: lowest -72..-40, highest +60..+90 degrees, "
                           "as phase-based scanners have it")
    parser.add_argument("--base", type=Path, default=None, metavar="SCENE",
                        help="also make --count scans of this scene with random glass and mirror "
                             "rectangles inserted (the paper's procedure): a triangle-mesh or point-cloud "
                             "PLY, or a scan file (E57, LAS/LAZ, PTX, PCD, PTS, XYZ, NPY) as a point cloud")
    parser.set_defaults(func=run)


def parse_kinds(text: str | None, has_base: bool) -> list[str]:
    if text is None:
        return [] if has_base else list(SCENE_KINDS)
    kinds = [kind.strip() for kind in text.split(",") if kind.strip()]
    unknown = [kind for kind in kinds if kind not in SCENE_KINDS]
    if unknown:
        raise ScanInputError(f"unknown scene kind(s) {', '.join(unknown)}; choose from "
                             f"{', '.join(SCENE_KINDS)} (or use --base for your own scene)")
    if not kinds:
        raise ScanInputError("--kinds is empty; name at least one of " + ", ".join(SCENE_KINDS))
    return kinds


def run(args: argparse.Namespace) -> int:
    kinds = parse_kinds(args.kinds, args.base is not None)
    if args.count < 1:
        raise ScanInputError(f"--count must be at least 1, got {args.count}")
    if args.seed < 0:
        raise ScanInputError(f"--seed must be non-negative, got {args.seed}")
    if args.step is not None and not 0.0 < args.step <= 10.0:
        raise ScanInputError(f"--step must be in (0, 10] degrees, got {args.step}")
    ranges = ScannerRanges().with_fixed_step(args.step) if args.step is not None else ScannerRanges()
    if args.elevation is not None:
        low, high = args.elevation
        if not -90.0 <= low < high <= 90.0:
            raise ScanInputError(f"--elevation needs -90 <= LOW < HIGH <= 90 degrees, got {low:g} {high:g}")
        ranges = ranges.with_fixed_field_of_view(low, high)
    if args.wide_elevation:
        ranges = ranges.with_wide_field_of_view()
    base = load_base(args.base) if args.base is not None else None
    jobs = [(kind, seed) for kind in kinds for seed in range(args.seed, args.seed + args.count)]
    if base is not None:
        jobs += [(BASE_KIND, seed) for seed in range(args.seed, args.seed + args.count)]
    args.output.mkdir(parents=True, exist_ok=True)

    started = time.perf_counter()
    points = virtual = 0
    for number, (kind, seed) in enumerate(jobs, start=1):
        if kind == BASE_KIND:
            scan = generate_scan_from_base(base, seed, ranges=ranges)
        else:
            scan = generate_scan(kind, seed, ranges=ranges)
        write_3drn(scan, args.output / scan_stem(kind, seed))
        points += len(scan)
        virtual += scan.virtual_count
        print(f"[{number}/{len(jobs)}] {kind} seed {seed}: {len(scan):,} points, "
              f"{100.0 * scan.virtual_share:.1f}% virtual, step {scan.scanner.step_deg:.3f} deg, "
              f"elevation {scan.scanner.elevation_min_deg:+.0f}..{scan.scanner.elevation_max_deg:+.0f} deg, "
              f"{scan.seconds:.2f} s", file=sys.stderr, flush=True)
    print(f"wrote {len(jobs)} scans ({points:,} points, {100.0 * virtual / max(points, 1):.1f}% virtual) "
          f"to {args.output} in {time.perf_counter() - started:.1f} s", file=sys.stderr)
    return 0
