"""Seconds and peak memory to read and write large LAS, LAZ and E57 files.

    .venv/bin/python -m bench.formats_bench [--millions 10] [--dir DIR]

Generates one scan-like cloud (a scanner's azimuth x elevation grid over a room, intensity and
colour) as LAS 1.4 format 7, LAZ of the same, and E57 (double-precision cartesian, intensity and
colour: what vpr writes). Then each case runs in its own process, so its peak RSS (VmHWM) is its
own: `read` is read_scan; `write` is read_scan, then write_scan keeping 90% of the points (the
peak is the whole process, reading included; the seconds are the write alone). Prints a markdown
table; docs/PERFORMANCE.md keeps the latest one.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.proc_status import status_kb


# The scanner's position in the generated files' (projected, site) frame.
SITE_OFFSET = np.array([500000.0, 4000000.0, 100.0])


def scan_like(millions: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A terrestrial scan's layout: rows of elevation, columns of azimuth, ranges to a box room."""
    count = int(millions * 1e6)
    columns = int(np.sqrt(count * 2.5))
    rows = int(np.ceil(count / columns))
    azimuth = np.repeat(np.linspace(-np.pi, np.pi, columns, endpoint=False), rows)[:count]
    elevation = np.tile(np.linspace(-1.2, 1.4, rows), columns)[:count]
    direction = np.column_stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                                 np.sin(elevation)])
    room = np.array([12.0, 8.0, 3.5])  # half-extents: range to the first wall hit along each ray
    ranges = np.min(room / np.maximum(np.abs(direction), 1e-9), axis=1)
    rng = np.random.default_rng(0)
    ranges += rng.normal(scale=0.002, size=count)  # a scanner's range noise
    points = direction * ranges[:, None] + SITE_OFFSET
    # Surfaces vary: noisy intensity and colour keep the LAZ from compressing unrealistically well.
    intensity = np.clip(60000 / (1 + ranges) + rng.normal(scale=800, size=count), 0, 65535).astype(np.uint16)
    colour = np.clip((azimuth + np.pi) / (2 * np.pi) * 255 + rng.normal(scale=12, size=count), 0, 255)
    colour = colour.astype(np.uint16)
    return points, {"intensity": intensity, "red": colour, "green": 255 - colour, "blue": colour // 2}


def generate(folder: Path, millions: float) -> dict[str, Path]:
    from model.scan_io.las import write_las_table
    from model.scan_io.e57 import write_e57_table
    from model.scan_io.scan import Station
    from model.scan_io.table import Table

    points, columns = scan_like(millions)
    files = {"las": folder / "big.las", "laz": folder / "big.laz", "e57": folder / "big.e57"}
    table = Table(points=points, columns=columns)
    write_las_table(table, files["las"], compress=False)
    write_las_table(table, files["laz"], compress=True)
    origin = Station(index=np.arange(len(points)), translation=SITE_OFFSET.copy(),
                     name="bench", pose_known=True)
    write_e57_table(Table(points=points, columns=columns, stations=[origin]), files["e57"])
    return files


def peak_mb() -> float:
    return status_kb("VmHWM") / 1024


def run_case(case: str, path: Path) -> None:
    """One case, in this (fresh) process; prints its seconds and peak RSS as JSON."""
    from model.scan_io import read_scan, write_scan

    start = time.perf_counter()
    scan = read_scan(path)
    seconds = time.perf_counter() - start
    if case == "write":
        keep = np.arange(len(scan)) % 10 != 0
        out = path.with_name("out" + path.suffix)
        start = time.perf_counter()
        write_scan(scan, keep, out)
        seconds = time.perf_counter() - start
        out.unlink()
    import resource

    # The LAZ reader's child process (model/scan_io/laz_isolated.py) has a peak of its own.
    child_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(json.dumps({"seconds": seconds, "peak_mb": peak_mb(), "child_peak_mb": child_mb, "points": len(scan)}))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--millions", type=float, default=10.0)
    parser.add_argument("--dir", type=Path, help="where to put the generated files (default: a temp dir)")
    parser.add_argument("--case", choices=("read", "write"), help=argparse.SUPPRESS)
    parser.add_argument("--file", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        run_case(args.case, args.file)
        return
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        started = time.perf_counter()
        files = generate(Path(tmp), args.millions)
        print(f"generated {args.millions:g}M points in {time.perf_counter() - started:.0f} s: "
              + ", ".join(f"{k.upper()} {p.stat().st_size / 1e6:.0f} MB" for k, p in files.items()), flush=True)
        print("\n| format | points | file size | read (s) | read peak RSS | write 90% (s) | write peak RSS |")
        print("|---|---|---|---|---|---|---|")
        for kind, path in files.items():
            cells = []
            for case in ("read", "write"):
                output = subprocess.run([sys.executable, "-m", "bench.formats_bench", "--case", case,
                                         "--file", str(path)], check=True, capture_output=True, text=True).stdout
                figures = json.loads(output.strip().splitlines()[-1])
                child = f" (+{figures['child_peak_mb']:.0f} MB child)" if figures["child_peak_mb"] > 1 else ""
                cells += [f"{figures['seconds']:.1f}", f"{figures['peak_mb']:.0f} MB{child}"]
            print(f"| {kind.upper()} | {figures['points'] / 1e6:.1f}M | {path.stat().st_size / 1e6:.0f} MB | "
                  + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
