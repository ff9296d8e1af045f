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
from model.scan_io.scan import Scan, label_column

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
    header_row = None
    if data_rows and re.search(r"[A-DF-Za-df-z]", lines[data_rows[0]]):
        header_row, data_rows = data_rows[0], data_rows[1:]
    if not data_rows:
        raise ScanInputError(f"{path.name}: the file holds no points")
    xyz, (labels, note) = _parse_columns([lines[i] for i in data_rows], path.name, data_rows)
    if header_row is not None:  # a column named label/virtual (a --mark output) is the ground truth
        names = [n.lower() for n in _SPLIT.split(lines[header_row].strip())]
        column = next((k for k, n in enumerate(names) if n in ("label", "virtual")), None)
        if column is not None and column >= 3:
            values = np.array([float(_SPLIT.split(lines[i].strip())[column]) for i in data_rows])
            labels, note = (values > 0).astype(np.uint8), None
    return Scan(points=xyz, format="text", labels=labels, info={"labels_note": note} if note else {},
                source={"lines": lines, "data_rows": np.asarray(data_rows), "header_row": header_row})


def _parse_columns(rows: list[str], name: str, line_numbers: list[int]):
    """x, y, z (and a 3DRN label column where there is one). numpy's C parser handles the common
    case of one delimiter and equal rows in a fraction of a second per million points; anything
    irregular falls back to splitting each line, which also finds the line to blame."""
    first = rows[0]
    delimiter = "," if "," in first else ("\t" if "\t" in first else (";" if ";" in first else None))
    try:
        table = np.loadtxt(io.StringIO("\n".join(rows)), delimiter=delimiter, dtype=np.float64, ndmin=2)
        if table.shape[1] >= 3:
            return table[:, :3].copy(), label_column(table[:, 3]) if table.shape[1] == 4 else (None, None)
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


def _label_column(fields: list[list[str]]) -> tuple[np.ndarray | None, str | None]:
    """The 3DRN text layout's 4th column, x y z label, where every row has exactly 0 or 1 there
    (model.scan_io.scan.label_column), and why not where it has other values."""
    if any(len(f) != 4 for f in fields):
        return None, None
    try:
        column = np.array([f[3] for f in fields], dtype=np.float64)
    except ValueError:
        return None, None
    return label_column(column)


def _delimiter(line: str) -> str:
    return "," if "," in line else ("\t" if "\t" in line else (";" if ";" in line else " "))


def write_text(scan: Scan, keep: np.ndarray, path: Path, mark: np.ndarray | None = None) -> None:
    """The kept lines verbatim; --mark appends a column (1 = virtual), named `virtual` in the
    header line where the file has one."""
    lines, data_rows = scan.source["lines"], scan.source["data_rows"]
    header_row = scan.source.get("header_row")
    dropped = set(data_rows[~keep].tolist())
    suffix = {}
    if mark is not None:
        delimiter = _delimiter(lines[data_rows[0]])
        suffix = {row: f"{delimiter}{int(m)}" for row, m in zip(data_rows.tolist(), mark)}
        if header_row is not None:
            suffix[header_row] = f"{delimiter}virtual"
    with open(path, "w", encoding="utf-8") as handle:
        for i, line in enumerate(lines):
            if i not in dropped:
                handle.write(line + suffix.get(i, "") + "\n")


def columns_text(scan: Scan) -> dict[str, np.ndarray]:
    """Columns after x y z, named by the header line where there is one (column_4... otherwise)."""
    from model.scan_io.numeric import integral_column

    lines, rows = scan.source["lines"], scan.source["data_rows"]
    header_row = scan.source.get("header_row")
    table = _parse_all([lines[i] for i in rows], rows)
    names = _SPLIT.split(lines[header_row].strip()) if header_row is not None else []
    out = {}
    for k in range(3, table.shape[1]):
        name = names[k] if k < len(names) else f"column_{k + 1}"
        out[name] = integral_column(table[:, k])
    return out


def _parse_all(rows: list[str], line_numbers) -> np.ndarray:
    from model.scan_io.numeric import parse_rows

    return parse_rows(rows, "text", int(line_numbers[0]) if len(line_numbers) else 0)


def write_text_table(table, path: Path) -> None:
    """Any scan as XYZ text: a header line naming the columns, then one space-separated line per
    point (coordinates to the micrometre, attributes as they are, `virtual` with --mark)."""
    from model.scan_io.table import number_columns

    columns = number_columns(table.columns)
    names = ["x", "y", "z"] + list(columns) + (["virtual"] if table.mark is not None else [])
    parts = [table.points] + [np.asarray(v, dtype=np.float64)[:, None] for v in columns.values()]
    if table.mark is not None:
        parts.append(np.asarray(table.mark, dtype=np.float64)[:, None])
    data = np.hstack(parts)
    fmt = ["%.6f"] * 3 + ["%.10g"] * (data.shape[1] - 3)
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(" ".join(names) + "\n")
        np.savetxt(handle, data, fmt=fmt)
