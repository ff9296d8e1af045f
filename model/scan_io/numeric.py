"""Numeric rows of the text formats (PTS, PTX, ascii PCD) as one float table, with the line to blame."""
from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.scan_io.text_lines import load_table, read_text_lines

_SPLIT = re.compile(r"[,\s;]+")


def parse_rows(rows: Sequence[str], name: str, first_line: int, min_columns: int = 3) -> np.ndarray:
    """(len(rows), k) float64. numpy's C parser takes the regular case (equal rows, one delimiter),
    a chunk of rows at a time (text_lines.load_table); anything else is split line by line, which
    also finds the first bad line (1-based in messages)."""
    return parse_row_table(rows, name, first_line, min_columns)[0]


def parse_row_table(rows: Sequence[str], name: str, first_line: int, min_columns: int = 3) -> tuple[np.ndarray, bool]:
    """parse_rows' table, and whether every row has the table's width (none was cut to the
    shortest row's): then every row splits (split_row) into that many fields."""
    if not len(rows):
        return np.zeros((0, min_columns)), True
    delimiter = "," if "," in rows[0] else None
    table = load_table(rows, delimiter, min_columns)
    if table is not None:
        return table, True
    fields = [_SPLIT.split(row.strip()) for row in rows]
    widths = {len(f) for f in fields}
    for offset, row_fields in enumerate(fields):
        if len(row_fields) < min_columns:
            raise ScanInputError(f"{name}: line {first_line + offset + 1} has fewer than {min_columns} columns")
        try:
            [float(value) for value in row_fields]
        except ValueError:
            raise ScanInputError(f"{name}: line {first_line + offset + 1} holds something that is not a "
                                 f"number") from None
    if len(widths) > 1:
        # Rows of different widths (some with colour, some without): the shortest width is common.
        width = min(widths)
        return np.array([f[:width] for f in fields], dtype=np.float64), False
    return np.array(fields, dtype=np.float64), True


def split_row(row: str) -> list[str]:
    return _SPLIT.split(row.strip())


def read_lines(path, kind: str) -> Sequence[str]:
    """The file's lines (model/scan_io/text_lines.py: without a string per line), or one clear
    error for bytes that are not UTF-8 text."""
    return read_text_lines(path, kind)


def integral_column(values: np.ndarray) -> np.ndarray:
    """A text column as int64 where every value is a whole number (intensity, colour), else float64."""
    if values.size and np.all(np.isfinite(values)) and np.all(values == np.round(values)) \
            and np.abs(values).max() < 2 ** 53:
        return values.astype(np.int64)
    return values


def check_record_count(path: Path, start: int, count: int, record_size: int | None) -> None:
    """A header's point count against what the body can hold: fixed-size binary records by the
    file's size, text rows (record_size None) by counting non-empty lines. Refuses a short file."""
    if record_size is not None:
        held = max(0, path.stat().st_size - start) // max(record_size, 1)
    else:
        with open(path, "rb") as handle:
            handle.seek(start)
            held = sum(1 for line in handle if line.strip())
    if held < count:
        raise ScanInputError(f"{path.name}: the header promises {count} points but the file holds only "
                             f"{held} (truncated?)")
