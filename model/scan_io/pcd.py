"""PCD (the Point Cloud Library's format): a text header (VERSION, FIELDS, SIZE, TYPE, COUNT, WIDTH,
HEIGHT, VIEWPOINT, POINTS, DATA) and the points as ascii lines, packed binary records, or
`binary_compressed` (LZF over the fields stored one after another: model/scan_io/lzf.py).

Points whose x, y or z is NaN are PCL's "no measurement" (organised clouds hold them on purpose):
kept in the file, never seen by the method. A VIEWPOINT other than the identity is the sensor's
pose (PCL's sensor_origin_ and sensor_orientation_), so the station's pose is known.

Writing keeps the header's other lines, every field and the data encoding. An unorganised cloud
(HEIGHT 1) loses the removed points; an organised one (HEIGHT > 1) keeps its grid and the removed
points become NaN, as PCL marks a missing point. --mark adds a `virtual` U1 field.
"""
from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.scan_io import lzf
from model.scan_io.numeric import check_record_count, parse_rows
from model.scan_io.pose import quaternion_matrix
from model.scan_io.scan import Scan, Station, coordinates
from model.scan_io.table import Table, number_columns, with_virtual_field
from model.scan_io.line_runs import BatchedWriter
from model.scan_io.text_lines import nonblank_rows, rows_at, text_lines_of

_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4",
          ("U", 8): "<u8", ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8"}
_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
IDENTITY_VIEWPOINT = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]


def _header(data: bytes, name: str) -> tuple[list[str], dict, int]:
    """The header lines (kept for the writer), their values by key, and where the data starts."""
    lines, values, pos = [], {}, 0
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise ScanInputError(f"{name}: the PCD header has no DATA line (truncated?)")
        try:
            line = data[pos:end].decode("ascii").rstrip("\r")
        except UnicodeDecodeError:
            raise ScanInputError(f"{name}: the PCD header holds bytes that are not text") from None
        pos = end + 1
        lines.append(line)
        parts = line.split()
        if parts and not line.startswith("#"):
            if parts[0].upper() not in _KEYS:
                raise ScanInputError(f"{name}: unknown PCD header line {line!r}")
            values[parts[0].upper()] = parts[1:]
            if parts[0].upper() == "DATA":
                return lines, values, pos


def _layout(values: dict, name: str) -> tuple[np.dtype, int, int, int]:
    """The record dtype, point count, width and height the header describes."""
    fields = values.get("FIELDS")
    if not fields:
        raise ScanInputError(f"{name}: the PCD header has no FIELDS line")
    sizes = values.get("SIZE", ["4"] * len(fields))
    types = values.get("TYPE", ["F"] * len(fields))
    counts = values.get("COUNT", ["1"] * len(fields))
    if not len(fields) == len(sizes) == len(types) == len(counts):
        raise ScanInputError(f"{name}: the PCD header's FIELDS, SIZE, TYPE and COUNT differ in length")
    try:
        width = int(values.get("WIDTH", ["0"])[0])
        height = int(values.get("HEIGHT", ["1"])[0])
        points = int(values.get("POINTS", [str(width * height)])[0])
        parts = []
        for field_name, size, kind, count in zip(fields, sizes, types, counts):
            dtype = _TYPES[(kind.upper(), int(size))]
            parts.append((field_name, dtype) if int(count) == 1 else (field_name, dtype, (int(count),)))
        dtype = np.dtype(parts)
    except (KeyError, ValueError, TypeError) as error:
        raise ScanInputError(f"{name}: the PCD header's SIZE/TYPE/COUNT/WIDTH/POINTS are not valid ({error})") \
            from None
    if points < 0 or width * height != points:
        raise ScanInputError(f"{name}: the PCD header's WIDTH x HEIGHT ({width} x {height}) is not POINTS ({points})")
    return dtype, points, width, height


def _xyz_names(dtype: np.dtype, name: str) -> list[str]:
    lowered = {n.lower(): n for n in dtype.names}
    if not {"x", "y", "z"} <= set(lowered):
        raise ScanInputError(f"{name}: the PCD fields have no x, y, z (found {list(dtype.names)})")
    return [lowered[c] for c in "xyz"]


def _decode(data: bytes, start: int, kind: str, dtype: np.dtype, count: int, name: str):
    """Structured records, or (for ascii) the rows' text too."""
    if kind == "binary":
        if len(data) - start < count * dtype.itemsize:
            raise ScanInputError(f"{name}: the header promises {count} points but the file holds only "
                                 f"{(len(data) - start) // dtype.itemsize} (truncated?)")
        return np.frombuffer(data, dtype=dtype, count=count, offset=start).copy(), None
    if kind == "binary_compressed":
        if len(data) - start < 8:
            raise ScanInputError(f"{name}: the compressed PCD data is cut off (truncated?)")
        packed, unpacked = struct.unpack_from("<II", data, start)
        if unpacked != count * dtype.itemsize or len(data) - start - 8 < packed:
            raise ScanInputError(f"{name}: the compressed PCD data does not hold the {count} points the "
                                 f"header promises (truncated?)")
        try:
            raw = lzf.decompress(data[start + 8:start + 8 + packed], unpacked)
        except lzf.LZFError as error:
            raise ScanInputError(f"{name}: the compressed PCD data is corrupt ({error})") from None
        records = np.empty(count, dtype=dtype)
        pos = 0
        for field_name in dtype.names:  # one field after another, each for every point
            field = dtype.fields[field_name][0]
            nbytes = field.itemsize * count
            records[field_name] = np.frombuffer(raw, dtype=field, count=count, offset=pos)
            pos += nbytes
        return records, None
    if kind == "ascii":
        lines = text_lines_of(data[start:])   # kept for the writer without a string per line
        filled = nonblank_rows(lines)
        if len(filled) < count:
            raise ScanInputError(f"{name}: the header promises {count} points but the file holds only "
                                 f"{len(filled)} (truncated?)")
        rows = rows_at(lines, filled[:count]) if count else []
        width = sum(int(np.prod(dtype.fields[n][0].shape or (1,))) for n in dtype.names)
        table = parse_rows(rows, name, 0, min_columns=width)
        records = np.empty(count, dtype=dtype)
        col = 0
        for field_name in dtype.names:
            field = dtype.fields[field_name][0]
            k = int(np.prod(field.shape or (1,)))
            values = table[:, col:col + k]
            records[field_name] = values[:, 0] if not field.shape else values
            col += k
        return records, rows
    raise ScanInputError(f"{name}: PCD DATA {kind!r} is not ascii, binary or binary_compressed")


def read_pcd(path: Path) -> Scan:
    data = path.read_bytes()
    lines, values, start = _header(data, path.name)
    dtype, count, width, height = _layout(values, path.name)
    kind = values["DATA"][0].lower() if values["DATA"] else ""
    try:
        records, rows = _decode(data, start, kind, dtype, count, path.name)
    except UnicodeDecodeError:
        raise ScanInputError(f"{path.name}: the ascii PCD data holds bytes that are not text") from None
    if count == 0:
        raise ScanInputError(f"{path.name}: the file holds no points")
    xyz = coordinates(*(records[n] for n in _xyz_names(dtype, path.name)))
    if np.isinf(xyz).any():
        raise ScanInputError(f"{path.name}: some points have infinite coordinates")
    valid = np.flatnonzero(~np.isnan(xyz).any(axis=1))
    station = _station(values.get("VIEWPOINT"), valid, path.name)
    labels = None
    for label_name in ("label", "virtual"):
        if label_name in dtype.names:
            labels = (np.asarray(records[label_name]) > 0).astype(np.uint8)
    return Scan(points=np.nan_to_num(xyz, nan=0.0, copy=False), format="pcd", labels=labels, stations=[station],
                source={"header": lines, "values": values, "kind": kind, "records": records,
                        "rows": rows, "height": height})


def _station(viewpoint, valid: np.ndarray, name: str) -> Station:
    try:
        pose = [float(v) for v in (viewpoint or IDENTITY_VIEWPOINT)]
    except ValueError:
        pose = []
    if len(pose) != 7:
        raise ScanInputError(f"{name}: the PCD VIEWPOINT must be 7 numbers: tx ty tz qw qx qy qz")
    if np.allclose(pose, IDENTITY_VIEWPOINT):
        return Station(index=valid)
    return Station(index=valid, rotation=quaternion_matrix(pose[3:]), translation=np.array(pose[:3]),
                   name="viewpoint", pose_known=True)


def probe_pcd(path: Path) -> dict:
    with open(path, "rb") as handle:
        head = handle.read(65536)
    lines, values, start = _header(head, path.name)
    dtype, count, _, _ = _layout(values, path.name)
    kind = values["DATA"][0].lower() if values["DATA"] else ""
    if kind in ("binary", "ascii"):
        check_record_count(path, start, count, dtype.itemsize if kind == "binary" else None)
    if kind == "binary_compressed":
        # The stream's own sizes, not a decompression (read_scan decompresses, once): a cut file
        # is refused here, corrupt LZF data when the worker reads it.
        with open(path, "rb") as handle:
            handle.seek(start)
            sizes = handle.read(8)
        if len(sizes) < 8:
            raise ScanInputError(f"{path.name}: the compressed PCD data is cut off (truncated?)")
        packed, unpacked = struct.unpack("<II", sizes)
        if unpacked != count * dtype.itemsize or path.stat().st_size - start - 8 < packed:
            raise ScanInputError(f"{path.name}: the compressed PCD data does not hold the {count} points the "
                                 f"header promises (truncated?)")
    if count == 0:
        raise ScanInputError(f"{path.name}: the file holds no points")
    return {"points": count, "stations": 1}


def columns_pcd(scan: Scan) -> dict[str, np.ndarray]:
    records = scan.source["records"]
    xyz = {n.lower() for n in records.dtype.names} & {"x", "y", "z"}
    return number_columns({n: records[n] for n in records.dtype.names if n.lower() not in xyz})


def _write(path: Path, header: list[str], values: dict, kind: str, records: np.ndarray,
           rows: Sequence[str] | None, row_keep: np.ndarray | None = None) -> None:
    """The header's own lines with the counts (and fields) of `records`, then the data: for ascii
    the source's `rows` where `row_keep` holds (all of them without it), else rows made anew."""
    dtype = records.dtype
    height = int(values.get("HEIGHT", ["1"])[0]) if len(records) and "HEIGHT" in values else 1
    width = len(records) // max(height, 1)
    fields = {
        "FIELDS": " ".join(dtype.names),
        "SIZE": " ".join(str(dtype.fields[n][0].base.itemsize) for n in dtype.names),
        "TYPE": " ".join({"f": "F", "u": "U", "i": "I"}[dtype.fields[n][0].base.kind] for n in dtype.names),
        "COUNT": " ".join(str(int(np.prod(dtype.fields[n][0].shape or (1,)))) for n in dtype.names),
        "WIDTH": str(width), "HEIGHT": str(height), "POINTS": str(len(records)),
    }
    out = []
    for line in header:
        key = line.split()[0].upper() if line.split() and not line.startswith("#") else None
        out.append(f"{key} {fields[key]}" if key in fields else line)
    for key in ("WIDTH", "HEIGHT", "POINTS"):  # optional in a header, required for the counts
        if key not in values:
            out.insert(len(out) - 1, f"{key} {fields[key]}")
    with open(path, "wb") as handle:
        handle.write(("\n".join(out) + "\n").encode("ascii"))
        if kind == "binary":
            handle.write(records.tobytes())
        elif kind == "binary_compressed":
            raw = b"".join(np.ascontiguousarray(records[n]).tobytes() for n in dtype.names)
            packed = lzf.compress_literal(raw)
            handle.write(struct.pack("<II", len(packed), len(raw)) + packed)
        else:
            if rows is None:
                rows, row_keep = _ascii_rows(records), None
            with BatchedWriter(handle) as out:
                out.kept_runs(rows, np.ones(len(rows), bool) if row_keep is None else row_keep)


def _ascii_rows(records: np.ndarray) -> list[str]:
    columns = []
    for n in records.dtype.names:
        values = np.asarray(records[n])
        values = values.reshape(len(records), -1)
        for k in range(values.shape[1]):
            column = values[:, k]
            # %.9g and %.17g are the shortest formats that give float32 and float64 back exactly
            fmt = "%.9g" if column.dtype.itemsize == 4 else "%.17g"
            columns.append(column.astype(str) if column.dtype.kind in "iu" else np.char.mod(fmt, column))
    return [" ".join(parts) for parts in zip(*columns)] if columns else []


def write_pcd(scan: Scan, keep: np.ndarray, path: Path, mark: np.ndarray | None = None) -> None:
    src = scan.source
    records, rows = src["records"], src["rows"]
    if src["height"] > 1:  # organised: keep the grid, a removed point becomes NaN
        records = records.copy()
        for n in _xyz_names(records.dtype, path.name):
            if records.dtype.fields[n][0].kind == "f":
                records[n][~keep] = np.nan
        rows, row_keep = (None if rows is None or (~keep).any() else rows), None
    else:
        records = records[keep]
        row_keep = np.asarray(keep, dtype=bool)
    if mark is not None:
        kept_mark = mark if src["height"] > 1 else mark[keep]
        records, rows = with_virtual_field(records, np.asarray(kept_mark, dtype=np.uint8)), None
    _write(path, src["header"], src["values"], src["kind"], records, rows, row_keep)


def write_pcd_table(table: Table, path: Path) -> None:
    """Any scan as a binary PCD: x y z as F8 (georeferenced coordinates need doubles), every numeric
    attribute as its own field, `virtual` with --mark."""
    columns = number_columns(table.columns)
    parts = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    for name, values in columns.items():
        kind = values.dtype
        if kind == bool:
            kind = np.dtype("u1")
        parts.append((name, kind.newbyteorder("<") if kind.itemsize > 1 else kind))
    records = np.empty(len(table), dtype=parts)
    records["x"], records["y"], records["z"] = table.points.T
    for name, values in columns.items():
        records[name] = values
    if table.mark is not None:
        records = with_virtual_field(records, np.asarray(table.mark, dtype=np.uint8))
    values = {"VERSION": ["0.7"]}
    header = ["# .PCD v0.7 - Point Cloud Data file format", "VERSION 0.7", "FIELDS", "SIZE", "TYPE", "COUNT",
              "WIDTH", "HEIGHT", "VIEWPOINT 0 0 0 1 0 0 0", "POINTS", "DATA binary"]
    _write(path, header, {**values, "WIDTH": [], "HEIGHT": ["1"], "POINTS": []}, "binary", records, None)
