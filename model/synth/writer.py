"""Writing synthetic scans in the public 3DRN layout.

NAME.npy            (N, 4) float32: x, y, z, label (1 = virtual, 0 = real), scanner at the origin
NAME.intensity.npy  (N,) float32
NAME.json           kind, seed, scanner parameters, counts (no timings: files are byte-identical
                    for the same kind and seed)
"""
from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from model.synth.generate import SynthScan

LAYOUT = "3DRN: N x 4 float32 (x, y, z, label); label 1 = virtual (reflection), 0 = real"


def scan_stem(kind: str, seed: int) -> str:
    """The file name (without extension) `vpr synth` gives scan `seed` of `kind`: KIND_SEED."""
    return f"{kind}_{seed:06d}"


def scan_kind(name: str) -> str:
    """The kind of a scan from its file name (`scan_stem`'s inverse, extension or not)."""
    return Path(name).name.split(".", 1)[0].rsplit("_", 1)[0]


def _stem(path_without_ext: str | Path) -> Path:
    path = Path(path_without_ext)
    return path.with_suffix("") if path.suffix == ".npy" else path


def write_3drn(scan: SynthScan, path_without_ext: str | Path) -> dict[str, Path]:
    """Write NAME.npy, NAME.intensity.npy and NAME.json; returns the three paths."""
    stem = _stem(path_without_ext)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = {"points": stem.parent / f"{stem.name}.npy",
             "intensity": stem.parent / f"{stem.name}.intensity.npy",
             "meta": stem.parent / f"{stem.name}.json"}
    table = np.concatenate([scan.points.astype(np.float32),
                            scan.labels.astype(np.float32)[:, None]], axis=1)
    _write_if_changed(paths["points"], _npy_bytes(np.ascontiguousarray(table, np.float32)))
    _write_if_changed(paths["intensity"], _npy_bytes(np.ascontiguousarray(scan.intensity, np.float32)))
    meta = {
        "layout": LAYOUT,
        "kind": scan.kind,
        "seed": scan.seed,
        "scanner": scan.scanner.to_dict(),
        "grid_shape": list(scan.scanner.grid_shape),
        "counts": {"points": len(scan), "virtual": scan.virtual_count,
                   "real": len(scan) - scan.virtual_count,
                   "pulses_with_returns": int(len(np.unique(scan.pulse)))},
        "triangles": scan.triangle_count,
    }
    if scan.source is not None:
        meta["base"] = scan.source
    _write_if_changed(paths["meta"], (json.dumps(meta, indent=2, sort_keys=True) + "\n").encode())
    return paths


def _npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _write_if_changed(path: Path, content: bytes) -> None:
    """Leaves a file that already holds `content` untouched: regenerating a set with the same seeds
    keeps the files' mtimes, and with them the map cache's prepared maps (keyed on the mtime)."""
    if path.exists() and path.stat().st_size == len(content) and path.read_bytes() == content:
        return
    path.write_bytes(content)


def read_3drn(path_without_ext: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(points (N, 3) float32, labels (N,) uint8, intensity (N,) float32 or None) of a written scan."""
    stem = _stem(path_without_ext)
    table = np.load(stem.parent / f"{stem.name}.npy")
    intensity_path = stem.parent / f"{stem.name}.intensity.npy"
    intensity = np.load(intensity_path) if intensity_path.exists() else None
    return table[:, :3], table[:, 3].astype(np.uint8), intensity
