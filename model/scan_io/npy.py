"""NPY scans: N x 3 (x, y, z) or N x 4, the 3DRN layout whose 4th column is the label."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.scan_io.scan import Scan, label_column


def read_npy(path: Path) -> Scan:
    try:
        array = np.load(path, allow_pickle=False, mmap_mode="r")
    except (ValueError, OSError, EOFError) as error:
        raise ScanInputError(f"{path.name}: not a readable NPY array ({error})") from error
    if array.ndim != 2 or array.shape[1] not in (3, 4):
        raise ScanInputError(f"{path.name}: expected an N x 3 or N x 4 array, got shape {array.shape}")
    if not np.issubdtype(array.dtype, np.number):
        raise ScanInputError(f"{path.name}: expected numbers, got dtype {array.dtype}")
    array = np.asarray(array)
    labels, note = label_column(array[:, 3]) if array.shape[1] == 4 else (None, None)
    # float32 and float64 coordinates are read where they lie (a view of the file, no copy: a float64
    # copy of a 10M-point float32 scan is 240 MB); the method computes in float64 from either.
    xyz = array[:, :3] if array.dtype in (np.float32, np.float64) else array[:, :3].astype(np.float64)
    return Scan(points=xyz, format="npy", source=array, labels=labels,
                info={"labels_note": note} if note else {},
                sidecar_intensity=read_intensity_sidecar(path, array.shape[0]))


def intensity_sidecar_path(path: Path) -> Path:
    """NAME.intensity.npy beside NAME.npy: where `vpr synth` writes a scan's intensity."""
    stem = path.name[:-len(path.suffix)] if path.suffix else path.name
    return path.with_name(stem + ".intensity.npy")


def read_intensity_sidecar(path: Path, points: int) -> np.ndarray | None:
    """The intensity file beside an NPY scan, or None when there is none. One that cannot be the
    scan's (unreadable, not one number a point) is refused by name: a scan cleaned without its
    intensity would be judged by other evidence than its owner expects."""
    sidecar = intensity_sidecar_path(path)
    if sidecar == path or not sidecar.is_file():
        return None
    try:
        values = np.load(sidecar, allow_pickle=False)
    except (ValueError, OSError, EOFError) as error:
        raise ScanInputError(f"{sidecar.name}: not a readable NPY array ({error})") from error
    if values.shape != (points,) or not np.issubdtype(values.dtype, np.number):
        raise ScanInputError(f"{sidecar.name}: expected {points:,} intensity values (one number per point of "
                             f"{path.name}), got shape {values.shape} and dtype {values.dtype}")
    return values


def write_npy(scan: Scan, keep: np.ndarray, path: Path, mark: np.ndarray | None = None) -> None:
    array = scan.source
    if mark is not None:
        if array.shape[1] == 4 and scan.labels is None:
            raise ScanInputError("--mark cannot be written to this NPY: its 4th column is not a label "
                                 "column; use --labels-out, or --output-format ply/las")
        array = np.column_stack([array[:, :3], np.asarray(mark).astype(array.dtype)])
    np.save(path, array[keep])


def write_npy_table(table, path: Path) -> None:
    """Any scan as NPY: N x 3 float64, N x 4 (3DRN: x, y, z, label) with --mark; other attributes
    have no place in this layout."""
    table.dropped += list(table.columns)
    array = table.points if table.mark is None else np.column_stack([table.points, table.mark])
    np.save(path, array.astype(np.float64))


def probe_npy(path: Path) -> dict:
    """The header's shape; mapping the file checks that it holds that many values."""
    try:
        array = np.load(path, allow_pickle=False, mmap_mode="r")
    except (ValueError, OSError, EOFError) as error:
        raise ScanInputError(f"{path.name}: not a readable NPY array ({error})") from error
    if array.ndim != 2 or array.shape[1] not in (3, 4):
        raise ScanInputError(f"{path.name}: expected an N x 3 or N x 4 array, got shape {array.shape}")
    return {"points": int(array.shape[0]), "stations": 1}


def columns_npy(scan: Scan) -> dict[str, np.ndarray]:
    return {}
