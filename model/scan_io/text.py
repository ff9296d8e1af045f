"""Text scans (XYZ, TXT): one point per line, x y z first, separated by spaces, tabs or commas.

The writer copies the kept lines verbatim, so every extra column (intensity, colour, label) and the
number formatting survive; comment lines (#, //) and a non-numeric header line are kept in place.
"""
from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.scan_io.scan import Scan

_SPLIT = re.compile(r"[,\s;]+")


def _is_comment(line: str) -> bool:
    stripped = line.strip()
    return not stripped or stripped.startswith(("#", "//", "%"))


def read_text(path: Path) -> Scan:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ScanInputError(f"{path.name}: not a text point file (bytes that are not UTF-8 text)") from error
    lines = text.splitlines()
    data_rows = [i for i, line in enumerate(lines) if not _is_comment(line)]
    # A first line with letters is a column header ("x y z intensity"): kept, not parsed.
    if data_rows and re.search(r"[A-DF-Za-df-z]", lines[data_rows[0]]):
        data_rows = data_rows[1:]
    if not data_rows:
        raise ScanInputError(f"{path.name}: the file holds no points")
    xyz, labels = _parse_columns([lines[i] for i in data_rows], path.name, data_rows)
    return Scan(points=xyz, format="text", source={"lines": lines, "data_rows": np.asarray(data_rows)},
                labels=labels)


def _parse_columns(rows: list[str], name: str, line_numbers: list[int]):
    """x, y, z (and a 3DRN label column where there is one). numpy's C parser handles the common
    case of one delimiter and equal rows in a fraction of a second per million points; anything
    irregular falls back to splitting each line, which also finds the line to blame."""
    first = rows[0]
    delimiter = "," if "," in first else ("\t" if "\t" in first else (";" if ";" in first else None))
    try:
        table = np.loadtxt(io.StringIO("\n".join(rows)), delimiter=delimiter, dtype=np.float64, ndmin=2)
        if table.shape[1] >= 3:
            labels = table[:, 3] if table.shape[1] == 4 else None
            if labels is not None and not np.all((labels == 0) | (labels == 1)):
                labels = None
            return table[:, :3].copy(), None if labels is None else labels.astype(np.uint8)
    except ValueError:
        pass
    fields = [_SPLIT.split(row.strip()) for row in rows]
    short = next((n for n, f in zip(line_numbers, fields) if len(f) < 3), None)
    if short is not None:
        raise ScanInputError(f"{name}: line {short + 1} has fewer than 3 columns (x y z expected)")
    try:
        xyz = np.array([f[:3] for f in fields], dtype=np.float64)
    except ValueError as error:
        raise ScanInputError(f"{name}: a coordinate is not a number ({error})") from error
    return xyz, _label_column(fields)


def _label_column(fields: list[list[str]]) -> np.ndarray | None:
    """The 3DRN text layout's 4th column, x y z label, where every row has exactly 0 or 1 there."""
    if any(len(f) != 4 for f in fields):
        return None
    try:
        column = np.array([f[3] for f in fields], dtype=np.float64)
    except ValueError:
        return None
    return column.astype(np.uint8) if np.all((column == 0) | (column == 1)) else None


def write_text(scan: Scan, keep: np.ndarray, path: Path) -> None:
    lines, data_rows = scan.source["lines"], scan.source["data_rows"]
    dropped = set(data_rows[~keep].tolist())
    with open(path, "w", encoding="utf-8") as handle:
        for i, line in enumerate(lines):
            if i not in dropped:
                handle.write(line + "\n")
