"""A scan's per-point intensity, whatever format it came in, for the intensity vote."""
from __future__ import annotations

import numpy as np

from model.scan_io.scan import Scan


def scan_intensity(scan: Scan) -> np.ndarray | None:
    """(N,) intensity in the file's point order, or None where the file has none: the format's
    intensity field (E57 intensity, LAS/PLY/PCD/PTX/PTS intensity), else the NPY sidecar."""
    if scan.sidecar_intensity is not None:
        return scan.sidecar_intensity
    from model.scan_io.formats import FORMATS
    from model.scan_io.table import common_name

    for name, values in FORMATS[scan.format].columns(scan).items():
        if common_name(name) == "intensity" and np.shape(values) == (len(scan),):
            return np.asarray(values)
    return None
