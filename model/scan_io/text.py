"""Text scans (XYZ, TXT): one point per line, x y z first, separated by spaces, tabs or commas.

The writer copies the kept lines verbatim, so every extra column (intensity, colour, label) and the
number formatting survive; comment lines (#, //) and a non-numeric header line are kept in place.
"""
from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.indices import compact_indices
from model.scan_io.scan import Scan, label_column
from model.scan_io.line_runs import BatchedWriter
from model.scan_io.text_lines import FileLines, TextLines, load_table, read_text_lines, rows_at, source_lines

_SPLIT = re.compile(r"[,\s;]+")


def _is_comment(line: str) -> bool:
    stripped = line.strip()
    return not stripped or stripped.startswith(("#", "//", "%"))


def read_text(path: Path) -> Scan:
    origin = FileLines.of(path, "text point")   # the writer reads the lines again (text_lines.FileLines)
    lines = read_text_lines(path, "text point")
    data_rows = _data_rows(lines)
    # A first line with letters is a column header ("x y z intensity"): kept, not parsed.
    header_row = None
    if len(data_rows) and re.search(r"[A-DF-Za-df-z]", lines[int(data_rows[0])]):
        header_row, data_rows = int(data_rows[0]), data_rows[1:]
    if not len(data_rows):
        raise ScanInputError(f"{path.name}: the file holds no points")
    table, (labels, note) = _parse_columns(rows_at(lines, data_rows), path.name, data_rows)
    header_names = _SPLIT.split(lines[header_row].strip()) if header_row is not None else []
    if header_row is not None:  # a column named label/virtual (a --mark output) is the ground truth
        names = [n.lower() for n in header_names]
        column = next((k for k, n in enumerate(names) if n in ("label", "virtual")), None)
        if column is not None and column >= 3:
            values = table[:, column] if column < table.shape[1] else \
                np.array([float(_SPLIT.split(lines[int(i)].strip())[column]) for i in data_rows])
            labels, note = (values > 0).astype(np.uint8), None
    points = table[:, :3]
    points.flags.writeable = False   # a view of the table the conversions read
    return Scan(points=points, format="text", labels=labels, info={"labels_note": note} if note else {},
                source={"lines": origin, "data_rows": compact_indices(data_rows, len(lines)),
                        "header_row": header_row, "header_names": header_names, "table": table})


def _data_rows(lines: Sequence[str]) -> np.ndarray:
    """The lines that are not comments or blank (_is_comment). For TextLines only the lines whose
    first byte could begin one (whitespace, #, /, %) are decoded."""
    if not isinstance(lines, TextLines):
        return np.array([i for i, line in enumerate(lines) if not _is_comment(line)], dtype=np.int64)
    first = lines.first_bytes()
    unsure = np.isin(first, np.frombuffer(b" \t\x0b\x0c#/%", dtype=np.uint8))
    data = (first >= 0) & ~unsure
    for k in np.flatnonzero(unsure):
        data[k] = not _is_comment(lines[int(k)])
    return np.flatnonzero(data)


def _parse_columns(rows: Sequence[str], name: str, line_numbers):
    """Every column as a table (x, y, z first) and a 3DRN label column where there is one. numpy's
    C parser handles the common case of one delimiter and equal rows, a chunk at a time; anything
    irregular falls back to splitting each line, which also finds the line to blame."""
    first = rows[0]
    delimiter = "," if "," in first else ("\t" if "\t" in first else (";" if ";" in first else None))
    table = load_table(rows, delimiter, 3)
    if table is not None:
        return table, label_column(table[:, 3]) if table.shape[1] == 4 else (None, None)
    fields = [_SPLIT.split(row.strip()) for row in rows]
    short = next((int(n) for n, f in zip(line_numbers, fields) if len(f) < 3), None)
    if short is not None:
        raise ScanInputError(f"{name}: line {short + 1} has fewer than 3 columns (x y z expected)")
    try:
        np.array([f[:3] for f in fields], dtype=np.float64)
    except ValueError as error:
        raise ScanInputError(f"{name}: a coordinate is not a number ({error})") from error
    return _parse_all(rows, line_numbers), _label_column(fields)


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
    """The kept lines verbatim (runs of them copied at once); --mark appends a column (1 = virtual),
    named `virtual` in the header line where the file has one."""
    lines, data_rows = source_lines(scan.source["lines"]), scan.source["data_rows"]
    header_row = scan.source.get("header_row")
    written = np.ones(len(lines), dtype=bool)   # comments, blank lines and the header stay
    written[data_rows[~np.asarray(keep, dtype=bool)]] = False
    with open(path, "wb") as handle, BatchedWriter(handle) as out:
        if mark is None:
            out.kept_runs(lines, written)
            return
        delimiter = _delimiter(lines[int(data_rows[0])])
        suffix = {row: f"{delimiter}{int(m)}" for row, m in zip(data_rows.tolist(), mark)}
        if header_row is not None:
            suffix[header_row] = f"{delimiter}virtual"
        for i in np.flatnonzero(written).tolist():
            out.text(lines[i] + suffix.get(i, "") + "\n")


def columns_text(scan: Scan) -> dict[str, np.ndarray]:
    """Columns after x y z, named by the header line where there is one (column_4... otherwise)."""
    from model.scan_io.numeric import integral_column

    table, names = scan.source["table"], scan.source["header_names"]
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
