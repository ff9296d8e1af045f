"""`vpr clean INPUT -o OUTPUT`: remove virtual points from one scan file, on this machine."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.unprojection import UNPROJECTION_RULES

OUTPUT_FORMATS = ("e57", "las", "laz", "ply", "pcd", "ptx", "pts", "xyz", "txt", "text", "npy")


def parse_origin(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"--origin must be three numbers x,y,z, got {text!r}")
    return values  # type: ignore[return-value]


def parse_threshold(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"--threshold must be a number in [0, 1], got {text!r}")
    return value


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "clean", help="remove reflection-induced virtual points from a scan",
        description="Remove reflection-induced virtual points from a scan. Inputs (recognised from the "
                    "content): E57 (every scan, with its pose), LAS/LAZ 1.2-1.4, PLY, PCD, PTX (every scan, "
                    "with its transform), PTS, XYZ/TXT text, NPY (N x 3 or N x 4). Each scan position of a "
                    "file is cleaned from its own sensor origin.")
    parser.add_argument("input", type=Path)
    parser.add_argument("-o", "--output", type=Path, required=True,
                        help="cleaned scan, in the input's format unless --output-format says otherwise")
    parser.add_argument("--output-format", choices=OUTPUT_FORMATS, default=None,
                        help="write the cleaned scan in this format instead (x, y, z and the attributes it can hold)")
    parser.add_argument("--mark", action="store_true",
                        help="keep every point and mark the virtual ones: LAS classification 7, a `virtual` "
                             "property in PLY/PCD, field vpr:virtual in E57, a label column in text")
    parser.add_argument("--virtual-out", type=Path, help="the virtual points alone, as a second scan file")
    parser.add_argument("--labels-out", type=Path, help="uint8 .npy per input point, input order, 1 = virtual")
    parser.add_argument("--scores-out", type=Path, help="float32 .npy probability of being virtual per point")
    parser.add_argument("--threshold", type=parse_threshold, help="probability at or above which a point is "
                                                                  "virtual (default: the model's own)")
    parser.add_argument("--rule", choices=list(UNPROJECTION_RULES),
                        help="how cell probabilities become point labels (default: the model's own; the "
                             "shipped model's is voted: the refinement head, then the neighbourhood vote). "
                             "eq5 is faster and less accurate (docs/RESULTS.md); "
                             "the threshold follows the rule unless --threshold is given")
    parser.add_argument("--origin", type=parse_origin, default=None,
                        help="sensor position x,y,z in the file's frame, for files without a pose (E57 and "
                             "PTX scans carry their own; default: the position in INPUT.origin beside the file, "
                             "else 0,0,0, with a warning for georeferenced files)")
    parser.add_argument("--no-intensity", action="store_true",
                        help="judge by geometry alone, ignoring the scan's intensity (by default a model "
                             "with an intensity vote reads it where the file has one: its own field, or "
                             "NAME.intensity.npy beside an .npy)")
    parser.add_argument("--no-region-gate", action="store_true",
                        help="remove every point at or above the threshold (by default a point goes only as part "
                             "of a ghost region whose core, the points 0.2 above the threshold with the default "
                             "model, is large enough: a scan whose flagged points form none, as a scan without "
                             "reflectors, keeps them; docs/RESULTS.md, \"The region gate\", \"A core for the "
                             "region gate\")")
    parser.add_argument("--model", type=Path, help="model file (default: the installed model)")
    parser.add_argument("--report", type=Path, help="JSON report: counts, seconds per stage, model, threshold")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    parser.set_defaults(func=run)


class Progress:
    """Stage messages on stderr with the time since start, so a long step is visibly alive."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.start = time.perf_counter()

    def __call__(self, message: str) -> None:
        if not self.quiet:
            print(f"[{time.perf_counter() - self.start:6.1f} s] {message}", file=sys.stderr, flush=True)


def peak_memory_mb() -> float | None:
    """This process's resident-memory high-water mark (VmHWM; Linux only, else None)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    say = Progress(args.quiet)
    for name, path in (("-o", args.output), ("--virtual-out", args.virtual_out)):
        if path is not None and path.resolve() == args.input.resolve():
            raise ScanInputError(f"the {name} file would overwrite the input scan; choose another path")

    # Imported here so that `vpr --help` and argument errors answer without loading anything.
    from model.bundle_loader import BackgroundBundle
    from model.clean import clean_scan, limit_malloc_arenas
    from model.scan_io import one_read_for_writes, read_scan, resolve_output_format, write_scan
    from model.scan_io.origin import sidecar_origin

    limit_malloc_arenas()
    # torch is imported and the model loaded in a thread while the scan is read and projected.
    bundle = BackgroundBundle(args.model, args.rule, args.threshold)
    say(f"reading {args.input.name}")
    t0 = time.perf_counter()
    scan = read_scan(args.input)
    resolve_output_format(args.output_format, scan)  # an unknown choice fails before the long part
    read_seconds = time.perf_counter() - t0
    stations = scan.station_list()
    say(f"{len(scan):,} points" + (f" in {len(stations)} stations" if len(stations) > 1 else ""))
    origin = args.origin if args.origin is not None else sidecar_origin(args.input)
    result = clean_scan(scan, bundle, origin, args.threshold, progress=say, use_intensity=not args.no_intensity,
                        region_gate=not args.no_region_gate)
    bundle = bundle.ready()
    if result.intensity_used:
        say("the scan's intensity was read (--no-intensity: geometry alone)")
    if result.region_gate_kept:
        say(f"kept {result.region_gate_kept:,} points scored at or above the threshold: they form no ghost region "
            "(--no-region-gate: remove them)")
    for warning in result.warnings:
        say(f"warning: {warning}")
    say(f"writing {args.output.name}")
    t1 = time.perf_counter()
    keep = np.ones(len(scan), dtype=bool) if args.mark else result.labels == 0
    with one_read_for_writes(scan):   # a text scan's file read once for both outputs
        write_scan(scan, keep, args.output, output_format=args.output_format,
                   mark=result.labels if args.mark else None)
        if args.virtual_out:
            write_scan(scan, result.labels == 1, args.virtual_out, output_format=args.output_format)
    if args.labels_out:
        np.save(args.labels_out, result.labels)
    if args.scores_out:
        np.save(args.scores_out, result.scores.astype(np.float32))
    write_seconds = time.perf_counter() - t1
    say(f"removed {result.removed:,} of {len(scan):,} points" if not args.mark
        else f"marked {result.removed:,} of {len(scan):,} points as virtual")
    if args.report:
        report = {
            "input": str(args.input), "output": str(args.output), "format": scan.format,
            "output_format": resolve_output_format(args.output_format, scan), "marked": bool(args.mark),
            "virtual_out": None if args.virtual_out is None else str(args.virtual_out),
            "points_in": len(scan), "points_removed": result.removed,
            "points_out": len(scan) if args.mark else len(scan) - result.removed,
            "points_at_origin_kept": result.dropped_zero_range,
            "points_outside_band_kept": result.outside_band,
            "points_kept_by_region_gate": result.region_gate_kept,
            "region_gate": None if args.no_region_gate or bundle.pipeline.region_gate is None
            else bundle.pipeline.region_gate.describe(),
            "threshold": result.threshold, "rule": bundle.pipeline.unprojection, "origin": None if origin is None else list(origin),
            "intensity_used": result.intensity_used,
            "stations": result.stations,
            "warnings": list(scan.info.get("warnings", [])),
            "model": {"name": bundle.name, "sha256": bundle.sha256},
            "seconds": {"read": read_seconds, **result.seconds, "write": write_seconds,
                        "total": time.perf_counter() - started},
            "peak_memory_mb": peak_memory_mb(),
        }
        args.report.write_text(json.dumps(report, indent=2))
    return 0
