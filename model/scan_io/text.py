"""Text scans (XYZ, TXT): one point per line, x y z first, separated by spaces, tabs or commas.

The writer copies the kept lines verbatim, so every extra column (intensity, colour, label) and the
number formatting survive; comment lines (#, //) and a non-numeric header line are kept in place.
"""
from __future__ import annotations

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
    fields = [_SPLIT.split(lines[i].strip()) for i in data_rows]
    widths = {len(f) for f in fields}
    if min(widths) < 3:
        bad = next(n for n, f in zip(data_rows, fields) if len(f) < 3)
        raise ScanInputError(f"{path.name}: line {bad + 1} has fewer than 3 columns (x y z expected)")
    try:
        xyz = np.array([f[:3] for f in fields], dtype=np.float64)
    except ValueError as error:
        raise ScanInputError(f"{path.name}: a coordinate is not a number ({error})") from error
    return Scan(points=xyz, format="text", source={"lines": lines, "data_rows": np.asarray(data_rows)})


def write_text(scan: Scan, keep: np.ndarray, path: Path) -> None:
    lines, data_rows = scan.source["lines"], scan.source["data_rows"]
    dropped = set(data_rows[~keep].tolist())
    with open(path, "w", encoding="utf-8") as handle:
        for i, line in enumerate(lines):
            if i not in dropped:
                handle.write(line + "\n")
