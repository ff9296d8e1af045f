"""PTS (Leica's text export): a line with the point count, then one `x y z [intensity [r g b]]` line
per point. Several such blocks may follow each other (one per scan exported). PTS has no poses, so
the whole file is one station whose origin comes from --origin.

The writer copies the kept lines verbatim and rewrites each block's count; --mark appends a
0/1 column (1 = virtual) to every point line.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.scan_io.numeric import integral_column, parse_rows, read_lines
from model.scan_io.scan import Scan
from model.scan_io.table import Table
from model.scan_io.line_runs import BatchedWriter
from model.scan_io.text_lines import FileLines, source_lines

COLUMN_NAMES = ("intensity", "red", "green", "blue")


def is_count_line(line: str) -> bool:
    stripped = line.strip()
    return stripped.isdigit()


def blocks(lines: list[str], name: str) -> list[tuple[int, int]]:
    """(line of the count, count) per block; refuses counts the lines do not bear out."""
    found = []
    i = 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        if not is_count_line(lines[i]):
            if found:
                line, count = found[-1]
                raise ScanInputError(f"{name}: line {line + 1} promises {count} points but more point "
                                     f"lines follow (line {i + 1})")
            raise ScanInputError(f"{name}: a PTS file starts with its point count (line {i + 1})")
        count = int(lines[i].strip())
        held = min(count, len(lines) - i - 1)
        if held < count:
            raise ScanInputError(f"{name}: the header promises {count} points but the file holds only "
                                 f"{held} (truncated?)")
        found.append((i, count))
        i += count + 1
    return found


def read_pts(path: Path) -> Scan:
    origin = FileLines.of(path, "PTS")   # the writer reads the lines again (text_lines.FileLines)
    lines = read_lines(path, "PTS")
    found = blocks(lines, path.name)
    if sum(count for _, count in found) == 0:
        raise ScanInputError(f"{path.name}: the file holds no points")
    tables = [parse_rows(lines[line + 1:line + 1 + count], path.name, line + 1) for line, count in found if count]
    del lines
    width = min(t.shape[1] for t in tables)
    table = tables[0] if len(tables) == 1 else np.concatenate([t[:, :width] for t in tables])
    del tables
    return Scan(points=np.ascontiguousarray(table[:, :3]), format="pts",
                source={"lines": origin, "blocks": found, "table": table})


def probe_pts(path: Path) -> dict:
    found = blocks(read_lines(path, "PTS"), path.name)
    return {"points": sum(count for _, count in found), "stations": 1}


def columns_pts(scan: Scan) -> dict[str, np.ndarray]:
    table = scan.source["table"]
    names = list(COLUMN_NAMES) + [f"column_{k}" for k in range(7, table.shape[1] + 1)]
    return {names[k - 3]: integral_column(table[:, k]) for k in range(3, table.shape[1])}


def write_pts(scan: Scan, keep: np.ndarray, path: Path, mark: np.ndarray | None = None) -> None:
    lines, found = source_lines(scan.source["lines"]), scan.source["blocks"]
    with open(path, "wb") as handle, BatchedWriter(handle) as out:
        first = 0
        for line, count in found:
            block_keep = np.asarray(keep[first:first + count], dtype=bool)
            out.text(f"{int(block_keep.sum())}\n")
            if mark is None:   # runs of kept lines copied a run at a time
                out.kept_runs(lines, block_keep, line + 1)
            else:
                for k in np.flatnonzero(block_keep):
                    out.text(f"{lines[line + 1 + k]} {int(mark[first + k])}\n")
            first += count


def write_pts_table(table: Table, path: Path) -> None:
    """Any scan as PTS: x y z, then intensity and r g b where the source had them (intensity 0
    when it has colour but no intensity: PTS readers expect intensity before colour)."""
    columns = table.columns
    out = [table.points]
    colour = all(c in columns for c in ("red", "green", "blue"))
    if "intensity" in columns or colour:
        out.append(np.asarray(columns.get("intensity", np.zeros(len(table))), dtype=np.float64)[:, None])
    if colour:
        out += [np.asarray(columns[c], dtype=np.float64)[:, None] for c in ("red", "green", "blue")]
    if table.mark is not None:
        out.append(np.asarray(table.mark, dtype=np.float64)[:, None])
    table.dropped += [name for name in columns if name not in ("intensity", "red", "green", "blue")]
    data = np.hstack(out)
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(f"{len(table)}\n")
        np.savetxt(handle, data, fmt=["%.6f"] * 3 + ["%.10g"] * (data.shape[1] - 3))
