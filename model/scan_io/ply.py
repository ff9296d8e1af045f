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
from model.scan_io.scan import Scan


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
    xyz = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1).astype(np.float64)
    labels = None
    for name in ("label", "virtual", "class"):
        if name in names:
            labels = (np.asarray(vertex[name]) > 0).astype(np.uint8)
            break
    return Scan(points=xyz, format="ply", source=ply, labels=labels)


def write_ply(scan: Scan, keep: np.ndarray, path: Path) -> None:
    ply: PlyData = scan.source
    new_index = np.cumsum(keep) - 1
    elements = []
    for element in ply.elements:
        if element.name == "vertex":
            elements.append(PlyElement.describe(element.data[keep], "vertex",
                                                comments=element.comments))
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
