"""PTX (Leica's gridded text export): one or more scans, each a header and columns x rows point
lines `x y z intensity [r g b]` in the scanner's own frame.

Header: columns, rows, the scanner's registered position and its x, y, z axes (3 numbers each), then
a 4 x 4 matrix whose last row is the translation: a point's registered position is
`[x y z 1] @ matrix` (PDAL and Cyclone read it so). Each PTX scan is a Station with that pose.
A `0 0 0` line is the scanner's "no return": kept in the file, never seen by the method.

Writing keeps the grid (columns x rows lines per scan, as PTX readers require): a removed point
becomes a `0 0 0` no-return line with the same number of columns; everything else is copied.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.scan_io.numeric import integral_column, parse_row_table, read_lines, split_row
from model.scan_io.scan import Scan, Station
from model.scan_io.table import Table
from model.scan_io.line_runs import BatchedWriter, true_runs
from model.scan_io.text_lines import FileLines, source_lines

COLUMN_NAMES = ("intensity", "red", "green", "blue")
HEADER_LINES = 10


def _numbers(line: str, count: int, name: str, number: int) -> list[float]:
    fields = split_row(line)
    try:
        values = [float(f) for f in fields]
    except ValueError:
        values = []
    if len(values) != count:
        raise ScanInputError(f"{name}: line {number + 1} of a PTX header should hold {count} numbers")
    return values


def scan_headers(lines: list[str], name: str) -> list[dict]:
    """Each scan's grid size, matrix and first point line; refuses a grid the lines do not fill."""
    found = []
    i = 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        if i + HEADER_LINES > len(lines):
            raise ScanInputError(f"{name}: the PTX header of scan {len(found)} is cut off (truncated?)")
        cols, rows = (_numbers(lines[i + k], 1, name, i + k)[0] for k in (0, 1))
        if cols != int(cols) or rows != int(rows) or cols < 0 or rows < 0:
            raise ScanInputError(f"{name}: line {i + 1}: PTX columns and rows must be whole numbers")
        for k in range(2, 6):
            _numbers(lines[i + k], 3, name, i + k)
        matrix = np.array([_numbers(lines[i + k], 4, name, i + k) for k in range(6, 10)])
        count = int(cols) * int(rows)
        held = min(count, len(lines) - i - HEADER_LINES)
        if held < count:
            raise ScanInputError(f"{name}: scan {len(found)} promises {int(cols)} x {int(rows)} = {count} "
                                 f"points but the file holds only {held} (truncated?)")
        found.append({"line": i, "columns": int(cols), "rows": int(rows), "matrix": matrix,
                      "first": i + HEADER_LINES, "count": count})
        i += HEADER_LINES + count
    return found


def _read_only(view: np.ndarray) -> np.ndarray:
    view = view.view()
    view.flags.writeable = False
    return view


def _pose(matrix: np.ndarray, number: int, warnings: list[str]) -> tuple[np.ndarray, np.ndarray, bool]:
    """Rotation (sensor -> file, column vectors), sensor origin, and whether the matrix is a rigid
    motion. A matrix that also scales or shears (PDAL's test file scales z by 2) keeps its nearest
    rotation for the sensor frame."""
    linear = matrix[:3, :3].T
    u, s, vt = np.linalg.svd(linear)
    rotation = u @ vt
    if np.linalg.det(rotation) < 0:
        u[:, -1] *= -1
        rotation = u @ vt
    rigid = bool(np.allclose(s, 1.0, atol=1e-6))
    if not rigid:
        warnings.append(f"PTX scan {number}: its transform is not a rigid motion (singular values "
                        f"{np.round(s, 6).tolist()}); the sensor frame uses its nearest rotation")
    return rotation, matrix[3, :3].copy(), rigid


def read_ptx(path: Path) -> Scan:
    origin = FileLines.of(path, "PTX")   # the writer reads the lines again (text_lines.FileLines)
    lines = read_lines(path, "PTX")
    headers = scan_headers(lines, path.name)
    if not headers or sum(h["count"] for h in headers) == 0:
        raise ScanInputError(f"{path.name}: the file holds no points")
    tables = []
    for header in headers:
        table, uniform = parse_row_table(lines[header["first"]:header["first"] + header["count"]], path.name,
                                         header["first"])
        # Where every line of the scan has the same fields, its writer's no-return lines are all
        # alike and a run of them is written at once.
        header["width"] = table.shape[1] if uniform else None
        tables.append(table)
    del lines
    width = min(t.shape[1] for t in tables)
    table = tables[0] if len(tables) == 1 else np.concatenate([t[:, :width] for t in tables])
    del tables
    points = np.empty((len(table), 3))
    stations, warnings = [], []
    offset = 0
    for number, header in enumerate(headers):
        local = table[offset:offset + header["count"], :3]   # the scanner's own frame
        matrix = header["matrix"]
        np.matmul(local, matrix[:3, :3], out=points[offset:offset + len(local)])
        points[offset:offset + len(local)] += matrix[3, :3]
        rotation, translation, rigid = _pose(matrix, number, warnings)
        valid = np.flatnonzero(np.any(local != 0.0, axis=1))
        # The method reads the point lines' own coordinates where the matrix is a rigid motion.
        stations.append(Station(index=offset + valid, rotation=rotation, translation=translation,
                                name=f"scan {number}", pose_known=True,
                                sensor_frame=_read_only(local) if rigid else None, sensor_first=offset))
        offset += header["count"]
    scan = Scan(points=points, format="ptx", stations=stations,
                source={"lines": origin, "headers": headers, "table": table})
    if warnings:
        scan.info["warnings"] = warnings
    return scan


def probe_ptx(path: Path) -> dict:
    headers = scan_headers(read_lines(path, "PTX"), path.name)
    return {"points": sum(h["count"] for h in headers), "stations": len(headers)}


def columns_ptx(scan: Scan) -> dict[str, np.ndarray]:
    table = scan.source["table"]
    names = list(COLUMN_NAMES) + [f"column_{k}" for k in range(7, table.shape[1] + 1)]
    return {names[k - 3]: integral_column(table[:, k]) for k in range(3, table.shape[1])}


def _no_return(line: str) -> str:
    return _no_return_of_width(len(split_row(line)))


def _no_return_of_width(width: int) -> str:
    return " ".join(["0", "0", "0"] + (["0.5"] if width > 3 else []) + ["0"] * max(0, width - 4))


def _write_no_returns(out: BatchedWriter, lines, start: int, stop: int) -> None:
    """Lines start .. stop - 1 as no-returns of each line's own width (a scan whose lines are not
    all as wide: a Python call per line)."""
    for k in range(start, stop):
        out.text(_no_return(lines[k]) + "\n")


def write_ptx(scan: Scan, keep: np.ndarray, path: Path, mark: np.ndarray | None = None) -> None:
    if mark is not None:
        raise ScanInputError("--mark cannot be written in PTX (its columns are fixed: x y z intensity "
                             "[r g b]); use --output-format las or ply, or --labels-out")
    lines = source_lines(scan.source["lines"])
    with open(path, "wb") as handle, BatchedWriter(handle) as out:
        offset = 0
        for header in scan.source["headers"]:
            out.lines(lines, header["line"], header["first"])
            first, count = header["first"], header["count"]
            station_keep = np.asarray(keep[offset:offset + count], dtype=bool)
            offset += count
            # Runs of kept lines are copied a run at a time; each removed line becomes a no-return:
            # one repeated string where the scan's lines are all as wide (a 10M-point scan's virtual
            # points are nearly all no-returns: a Python call per line took 25 s).
            if header["width"] is not None:
                out.kept_runs(lines, station_keep, first, (_no_return_of_width(header["width"]) + "\n").encode())
                continue
            done = 0
            for start, stop in true_runs(station_keep):
                _write_no_returns(out, lines, first + done, first + start)
                out.lines(lines, first + start, first + stop)
                done = stop
            _write_no_returns(out, lines, first + done, first + count)
