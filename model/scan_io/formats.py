"""Which reader and writer a file gets: recognised from its content, the extension only as a hint."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.projection import check_points
from model.scan_io.npy import read_npy, write_npy
from model.scan_io.ply import read_ply, write_ply
from model.scan_io.scan import Scan
from model.scan_io.text import read_text, write_text

FORMATS = {
    "npy": (read_npy, write_npy),
    "ply": (read_ply, write_ply),
    "text": (read_text, write_text),
}


def detect_format(path: Path) -> str:
    """The format of a file from its first bytes (an XYZ named .ply is still read as text)."""
    with open(path, "rb") as handle:
        head = handle.read(4096)
    if not head:
        raise ScanInputError(f"{path.name}: the file is empty")
    if head.startswith(b"\x93NUMPY"):
        return "npy"
    if head.split(b"\n", 1)[0].strip() == b"ply":  # some writers put a space or \r after "ply"
        return "ply"
    try:
        if b"\0" in head:  # text never holds NUL bytes; binary formats nearly always do
            raise UnicodeDecodeError("utf-8", head, 0, 1, "NUL byte")
        head[:-4].decode("utf-8")  # the last bytes may cut a multi-byte character
    except UnicodeDecodeError:
        raise ScanInputError(
            f"{path.name}: unrecognised scan format; supported: NPY, PLY, XYZ/TXT text") from None
    return "text"


def read_scan(path: Path | str) -> Scan:
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory, not a scan file")
    if not path.exists():
        raise FileNotFoundError(f"scan file not found: {path}")
    scan = FORMATS[detect_format(path)][0](path)
    if len(scan) == 0:
        raise ScanInputError(f"{path.name}: the file holds no points")
    try:
        check_points(scan.points)
    except ScanInputError as error:
        raise ScanInputError(f"{path.name}: {error}") from None
    return scan


def write_scan(scan: Scan, keep: np.ndarray, path: Path | str) -> None:
    """Writes the kept points in the scan's own format, atomically (no partial output on failure)."""
    path = Path(path)
    keep = np.asarray(keep, dtype=bool)
    if keep.shape != (len(scan),):
        raise ValueError(f"keep mask has shape {keep.shape}, expected ({len(scan)},)")
    tmp = path.with_name(f".{path.name}.partial")
    try:
        FORMATS[scan.format][1](scan, keep, tmp)
        # np.save appends .npy to names without it
        written = tmp if tmp.exists() else tmp.with_name(tmp.name + ".npy")
        written.replace(path)
    finally:
        for leftover in (tmp, tmp.with_name(tmp.name + ".npy")):
            if leftover.exists():
                leftover.unlink()
