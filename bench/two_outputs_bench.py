"""Seconds and peak memory to write a text scan's two outputs (the cleaned scan and its virtual
points, as `vpr clean -o C --virtual-out V` and the service write them), with the file read once
for both (`one_read_for_writes`) or once per output.

    .venv/bin/python -m bench.two_outputs_bench [--millions 10] [--run 1000] [--dir DIR]

Generates bench.formats_bench's room as a PTX (one scan, a translated pose, x y z intensity), a PTS
and an XYZ, then runs each case in its own process (its peak RSS, VmHWM, is its own, reading
included): read_scan, then 90 % of the points written as the cleaned scan and the other 10 % (runs
of --run points, 1,000 by default; 1 is every tenth point, the writers' worst case) as the
virtual ones. Prints a markdown table (docs/PERFORMANCE.md keeps the latest).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.formats_bench import SITE_OFFSET, peak_mb, scan_like

CASES = ("once per output", "read once")


def _ptx(path: Path, points: np.ndarray, intensity: np.ndarray) -> None:
    """One PTX scan of N columns x 1 row: the writer copies runs of lines whatever the grid."""
    header = [f"{len(points)}", "1", *(" ".join(f"{v:g}" for v in row) for row in
                                       (SITE_OFFSET, (1, 0, 0), (0, 1, 0), (0, 0, 1)))]
    matrix = np.eye(4)
    matrix[3, :3] = SITE_OFFSET
    header += [" ".join(f"{v:g}" for v in row) for row in matrix]
    body = np.column_stack([points - SITE_OFFSET, intensity])   # the scanner's own frame
    with open(path, "w") as handle:
        handle.write("\n".join(header) + "\n")
        np.savetxt(handle, body, fmt="%.4f %.4f %.4f %.3f")


def generate(folder: Path, millions: float) -> dict[str, Path]:
    points, columns = scan_like(millions)
    intensity = np.asarray(columns["intensity"], dtype=np.float64) / 65535.0
    files = {"ptx": folder / "big.ptx", "pts": folder / "big.pts", "xyz": folder / "big.xyz"}
    _ptx(files["ptx"], points, intensity)
    with open(files["pts"], "w") as handle:
        handle.write(f"{len(points)}\n")
        np.savetxt(handle, np.column_stack([points, intensity * 4095 - 2048]),
                   fmt="%.4f %.4f %.4f %d")
    with open(files["xyz"], "w") as handle:
        handle.write("# x y z intensity\n")
        np.savetxt(handle, np.column_stack([points, intensity]), fmt="%.4f %.4f %.4f %.3f")
    return files


def run_case(case: str, path: Path, run: int) -> None:
    from model.scan_io import one_read_for_writes, read_scan, write_scan

    start = time.perf_counter()
    scan = read_scan(path)
    read_seconds = time.perf_counter() - start
    # 10 % virtual in runs of `run` points: ghost regions come in runs of a scan's order.
    virtual = (np.arange(len(scan)) // run) % 10 == 0
    hold = one_read_for_writes(scan) if case == "read once" else contextlib.nullcontext()
    start = time.perf_counter()
    with hold:
        write_scan(scan, ~virtual, path.with_name("cleaned" + path.suffix))
        write_scan(scan, virtual, path.with_name("virtual" + path.suffix))
    seconds = time.perf_counter() - start
    print(json.dumps({"read": read_seconds, "write": seconds, "peak_mb": peak_mb(), "points": len(scan)}))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--millions", type=float, default=10.0)
    parser.add_argument("--dir", type=Path, help="where to put the generated files (default: a temp dir)")
    parser.add_argument("--formats", nargs="+", choices=("ptx", "pts", "xyz"), default=["ptx", "pts", "xyz"])
    parser.add_argument("--run", type=int, default=1000, help="points to a run of virtual ones")
    parser.add_argument("--case", choices=CASES, help=argparse.SUPPRESS)
    parser.add_argument("--file", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        run_case(args.case, args.file, args.run)
        return
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        files = generate(Path(tmp), args.millions)
        print("| format | points | case | read (s) | both writes (s) | peak RSS |")
        print("|---|---|---|---|---|---|")
        for kind in args.formats:
            path = files[kind]
            for case in CASES:
                output = subprocess.run([sys.executable, "-m", "bench.two_outputs_bench", "--case", case,
                                         "--file", str(path), "--run", str(args.run)], check=True, capture_output=True, text=True).stdout
                figures = json.loads(output.strip().splitlines()[-1])
                print(f"| {kind.upper()} | {figures['points'] / 1e6:.1f}M | {case} | {figures['read']:.1f} | "
                      f"{figures['write']:.1f} | {figures['peak_mb']:.0f} MB |", flush=True)


if __name__ == "__main__":
    main()
