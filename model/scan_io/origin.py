"""A scan's sensor position kept beside it: `SCAN.origin`, for files that cannot carry a pose.

LAS, PLY, XYZ and the 3DRN layout hold no scanner position, and a firm's labelled LAS files are in
site or map coordinates, kilometres from (0, 0, 0), each station from its own place. `vpr train`,
`vpr finetune` and `vpr evaluate` read many files at once, so one `--origin` cannot serve them:
each file's position goes into a small text file next to it, `north_wall.las.origin` holding
"x y z" (or "x,y,z") in the scan's own frame, as the registration reported it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from model.errors import ScanInputError

SUFFIX = ".origin"


def sidecar_path(scan_path: Path) -> Path:
    return Path(scan_path).with_name(Path(scan_path).name + SUFFIX)


def sidecar_text(scan_path: Path) -> str | None:
    """The sidecar's text, or None where the scan has none."""
    path = sidecar_path(scan_path)
    return path.read_text(encoding="utf-8", errors="replace") if path.is_file() else None


def sidecar_origin(scan_path: Path) -> tuple[float, float, float] | None:
    """The sensor position in SCAN.origin (as `--origin` gives it), or None where there is no such file."""
    text = sidecar_text(scan_path)
    if text is None:
        return None
    lines = [line.split("#", 1)[0].strip() for line in text.splitlines()]
    fields = " ".join(line for line in lines if line).replace(",", " ").split()
    try:
        values = np.array([float(field) for field in fields])
    except ValueError:
        values = np.zeros(0)
    if values.size != 3 or not np.isfinite(values).all():
        raise ScanInputError(f"{sidecar_path(scan_path).name}: expected the sensor position as three numbers "
                             f"x y z, got {text.strip()[:80]!r}")
    return tuple(float(v) for v in values)  # type: ignore[return-value]
