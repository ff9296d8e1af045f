"""PLY scans, ascii or binary, with any extra vertex properties (plyfile).

The writer keeps the file's encoding, byte order, comments, every vertex property and other
elements; faces that used a removed vertex are dropped and the rest re-indexed.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyElement, PlyParseError

from model.errors import ScanInputError
from model.scan_io.numeric import check_record_count
from model.scan_io.scan import Scan, coordinates
from model.scan_io.table import with_virtual_field


def _parse(path: Path) -> PlyData:
    try:
        return PlyData.read(str(path))
    except PlyParseError as error:
        if "after 'ply'" not in str(error):
            raise
    # Some writers (PDAL's tests among them) put a space after the "ply" magic, which plyfile
    # refuses; the rest of such a file is standard, so parse it with the first line normalised.
    data = path.read_bytes()
    return PlyData.read(io.BytesIO(b"ply\n" + data.split(b"\n", 1)[1]))


def read_ply(path: Path) -> Scan:
    try:
        ply = _parse(path)
    except (PlyParseError, ValueError, EOFError, IndexError, KeyError) as error:
        raise ScanInputError(f"{path.name}: not a readable PLY file ({error})") from error
    if "vertex" not in ply:
        raise ScanInputError(f"{path.name}: the PLY file has no vertex element")
    vertex = ply["vertex"].data
    names = vertex.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise ScanInputError(f"{path.name}: the PLY vertices have no x, y, z properties (found {list(names)})")
    if vertex.size == 0:
        raise ScanInputError(f"{path.name}: the file holds no points")
    xyz = coordinates(vertex["x"], vertex["y"], vertex["z"])
    labels = None
    for name in ("label", "virtual", "class"):
        if name in names:
            labels = (np.asarray(vertex[name]) > 0).astype(np.uint8)
            break
    return Scan(points=xyz, format="ply", source=ply, labels=labels)


def write_ply(scan: Scan, keep: np.ndarray, path: Path, mark: np.ndarray | None = None) -> None:
    ply: PlyData = scan.source
    new_index = np.cumsum(keep) - 1
    elements = []
    for element in ply.elements:
        if element.name == "vertex":
            vertex = element.data[keep]
            if mark is not None:
                vertex = with_virtual_field(vertex, np.asarray(mark, dtype=np.uint8)[keep])
            elements.append(PlyElement.describe(vertex, "vertex", comments=element.comments))
        elif element.name == "face" and element.data.dtype.names:
            index_name = element.data.dtype.names[0]
            faces = element.data
            usable = np.array([keep[np.asarray(f)].all() for f in faces[index_name]], dtype=bool)
            kept_faces = faces[usable].copy()
            kept_faces[index_name] = [new_index[np.asarray(f)].astype(np.asarray(f).dtype)
                                      for f in kept_faces[index_name]]
            elements.append(PlyElement.describe(kept_faces, "face", comments=element.comments))
        else:
            elements.append(element)
    PlyData(elements, text=ply.text, byte_order=ply.byte_order,
            comments=ply.comments, obj_info=ply.obj_info).write(str(path))


def probe_ply(path: Path) -> dict:
    """The vertex count of the header; the body must be long enough (binary) or hold that many
    lines (ascii), else the header promises more points than the file holds."""
    with open(path, "rb") as handle:
        head = handle.read(65536)
    end = head.find(b"end_header")
    if end < 0:
        raise ScanInputError(f"{path.name}: the PLY header has no end_header line (truncated?)")
    header = head[:end].decode("ascii", errors="replace").splitlines()
    body = end + head[end:].find(b"\n") + 1
    encoding, count, record, vertex_seen, fixed = "", None, 0, False, True
    sizes = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
             "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}
    for line in header:
        parts = line.split()
        if parts[:1] == ["format"] and len(parts) > 1:
            encoding = parts[1]
        elif parts[:1] == ["element"] and len(parts) == 3:
            if vertex_seen:
                break  # the vertices' size is all that matters; they come first in scan files
            vertex_seen = parts[1] == "vertex"
            if vertex_seen:
                try:
                    count = int(parts[2])
                except ValueError:
                    raise ScanInputError(f"{path.name}: the PLY vertex count is not a number") from None
        elif parts[:1] == ["property"] and vertex_seen:
            if parts[1] == "list":
                fixed = False
            else:
                record += sizes.get(parts[1], 0)
    if count is None:
        raise ScanInputError(f"{path.name}: the PLY file has no vertex element")
    if count == 0:
        raise ScanInputError(f"{path.name}: the file holds no points")
    if encoding.startswith("binary") and fixed:
        check_record_count(path, body, count, record)
    if encoding == "ascii":
        check_record_count(path, body, count, None)
    return {"points": count, "stations": 1}


def columns_ply(scan: Scan) -> dict[str, np.ndarray]:
    vertex = scan.source["vertex"].data
    return {n: np.asarray(vertex[n]) for n in vertex.dtype.names if n not in ("x", "y", "z")
            and vertex.dtype.fields[n][0].kind in "iufb"}


def write_ply_table(table, path: Path) -> None:
    """Any scan as binary little-endian PLY: x y z as double (georeferenced coordinates need
    them), every numeric attribute as a property in its own type, `virtual` with --mark."""
    from model.scan_io.table import number_columns

    columns = number_columns(table.columns)
    kinds = {"i1", "u1", "i2", "u2", "i4", "u4", "f4", "f8"}
    parts = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    for name, values in columns.items():
        code = values.dtype.str.lstrip("<>|=")
        parts.append((name, "<" + code if code in kinds else ("u1" if values.dtype == bool else "<f8")))
    if table.mark is not None:
        parts = [p for p in parts if p[0] != "virtual"] + [("virtual", "u1")]
    vertex = np.empty(len(table), dtype=parts)
    vertex["x"], vertex["y"], vertex["z"] = table.points.T
    for name, values in columns.items():
        if name in vertex.dtype.names:
            vertex[name] = values
    if table.mark is not None:
        vertex["virtual"] = table.mark
    PlyData([PlyElement.describe(vertex, "vertex")], text=False, byte_order="<",
            comments=["written by vpr clean"]).write(str(path))
