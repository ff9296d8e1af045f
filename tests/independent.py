"""Readers that share no code with model/scan_io: what the format tests check the written files with.

LAS goes through laspy and PLY through plyfile directly in the tests; E57's XML section, PCD and
the text formats are parsed here from the bytes, by the specifications.
"""
from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

E57_NS = "{http://www.astm.org/COMMIT/E57/2010-e57-v1.0}"


def e57_xml(path: Path) -> ET.Element:
    """The XML section of an E57 file. The physical file is pages of `pageSize` bytes whose last
    4 are a CRC; the header (48 bytes) gives the XML's physical offset and logical length."""
    raw = Path(path).read_bytes()
    signature, _, _, _, offset, length, page = struct.unpack_from("<8sIIQQQQ", raw, 0)
    assert signature == b"ASTM-E57"
    out = bytearray()
    position = offset
    while len(out) < length:
        in_page = position % page
        take = min(page - 4 - in_page, length - len(out))
        out += raw[position:position + take]
        position = (position // page + 1) * page
    return ET.fromstring(bytes(out))


def e57_scans(root: ET.Element) -> list[ET.Element]:
    return list(root.find(f"{E57_NS}data3D"))


def e57_text(node: ET.Element | None, path: str, default=None):
    """The text of a child at a slash path (namespaced in E57's default namespace)."""
    for part in path.split("/"):
        if node is None:
            return default
        node = node.find(E57_NS + part)
    if node is None:
        return default
    return node.text if node.text is not None else "0"


def e57_record_count(scan: ET.Element) -> int:
    return int(scan.find(f"{E57_NS}points").get("recordCount"))


def e57_prototype(scan: ET.Element) -> list[str]:
    """Field names, the extension prefix spelled out as '{uri}name' by ElementTree."""
    return [child.tag for child in scan.find(f"{E57_NS}points/{E57_NS}prototype")]


def pcd_read(path: Path) -> tuple[dict[str, list[str]], np.ndarray]:
    """Header values by key and the records, for DATA ascii and binary (by the PCD 0.7 spec)."""
    raw = Path(path).read_bytes()
    header, position = {}, 0
    while True:
        end = raw.index(b"\n", position)
        line = raw[position:end].decode("ascii").strip()
        position = end + 1
        if line and not line.startswith("#"):
            key, *values = line.split()
            header[key] = values
            if key == "DATA":
                break
    types = {"F": "f", "U": "u", "I": "i"}
    dtype = np.dtype([(name, f"<{types[t]}{s}", (int(c),)) if int(c) > 1 else (name, f"<{types[t]}{s}")
                      for name, s, t, c in zip(header["FIELDS"], header["SIZE"], header["TYPE"], header["COUNT"])])
    count = int(header["POINTS"][0])
    if header["DATA"][0] == "binary":
        return header, np.frombuffer(raw, dtype=dtype, count=count, offset=position)
    assert header["DATA"][0] == "ascii", header["DATA"]
    rows = [line.split() for line in raw[position:].decode().splitlines() if line.strip()]
    assert len(rows) == count
    records = np.zeros(count, dtype=dtype)
    for k, name in enumerate(dtype.names):  # COUNT 1 fields only in the fixtures
        records[name] = [float(r[k]) for r in rows]
    return header, records


def ptx_scans(path: Path) -> list[dict]:
    """Each PTX scan: its 10 header lines and its point lines, as text."""
    lines = Path(path).read_text().splitlines()
    scans, i = [], 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        count = int(lines[i]) * int(lines[i + 1])
        scans.append({"header": lines[i:i + 10], "points": lines[i + 10:i + 10 + count]})
        i += 10 + count
    return scans
