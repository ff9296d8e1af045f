"""The in-memory scan every reader returns."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from model.indices import compact_indices


@dataclass
class Station:
    """One scan position of a file: which of the file's points it recorded and where its sensor
    stood. A point p of this station is at `(p - translation) @ rotation` in the sensor's frame."""
    index: np.ndarray                 # (M,) indices into Scan.points, ascending: int32 below 2**31 points
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))   # sensor -> file frame
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))  # sensor origin, file frame
    name: str = ""
    pose_known: bool = False          # True where the file gave the pose (E57, PTX)
    # Where the reader holds the sensor-frame coordinates anyway (an E57 scan's double x, y, z
    # fields, which the writer keeps): (K, 3) for the file's records from `sensor_first` on, valid
    # or not, read-only. model.clean.station_points reads the station's rows of it instead of
    # transforming Scan.points back: no copy at 10M points, and the file's own numbers.
    sensor_frame: np.ndarray | None = field(default=None, repr=False)
    sensor_first: int = 0

    def __post_init__(self):
        # int32 where the file allows: a 10M-point station's int64 index is 80 MB.
        index = np.asarray(self.index)
        self.index = compact_indices(index, int(index.max()) + 1 if index.size else 0)


@dataclass
class Scan:
    # (N, 3) x, y, z in the file's frame: float64, or float32 where the file holds float32 (NPY),
    # read-only where it is a view of the file.
    points: np.ndarray
    format: str                      # the format it was read from ("npy", "text", "ply", ...)
    source: Any = None               # what the writer needs to reproduce the file (format-specific)
    labels: np.ndarray | None = None  # (N,) uint8 ground truth, where the file carries one
    info: dict = field(default_factory=dict)
    stations: list[Station] = field(default_factory=list)  # empty = one station, all points
    # Per-point intensity from a file beside the scan (NAME.intensity.npy beside NAME.npy, as
    # `vpr synth` writes them); formats with an intensity field keep it in `source`.
    sidecar_intensity: np.ndarray | None = None
    _whole: Station | None = field(default=None, repr=False, compare=False)   # station_list()'s, once made

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def station_list(self) -> list[Station]:
        """The scan positions; a file without any is one station at the file's origin, made once:
        its index is 80 MB at 10M points, and `vpr clean` asks for the stations at every level."""
        if self.stations:
            return self.stations
        if self._whole is None or len(self._whole.index) != len(self):
            self._whole = Station(index=np.arange(len(self)))
        return [self._whole]

    def covers_all(self, station: Station) -> bool:
        """Whether `station` holds every point of the scan, in file order: then its points (and a
        per-point field) are the scan's own, not a gather (a station's index is ascending and
        unique, as every reader makes it, so holding N of N points means holding them in order)."""
        return len(station.index) == len(self)


def coordinates(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """A file's x, y, z as Scan.points: float32 where all three are float32 (half the memory of a
    float64 copy; the method computes in float64 from either, to the same scores), else float64."""
    dtype = np.float32 if x.dtype == y.dtype == z.dtype == np.float32 else np.float64
    out = np.empty((len(x), 3), dtype)
    out[:, 0], out[:, 1], out[:, 2] = x, y, z
    return out


def label_column(values: np.ndarray) -> tuple[np.ndarray | None, str | None]:
    """A 3DRN 4th column as labels (uint8, 1 = virtual) where every value is 0 or 1, else None and
    why not: a column of other values (intensity, class ids) is never guessed into labels."""
    values = np.asarray(values, dtype=np.float64)
    binary = (values == 0) | (values == 1)
    if binary.all():
        return values.astype(np.uint8), None
    others = np.unique(values[~binary])
    shown = ", ".join(f"{v:g}" for v in others[:3]) + (", ..." if others.size > 3 else "")
    return None, (f"its 4th column is not a 0/1 label: {int((~binary).sum()):,} of {values.size:,} values are "
                  f"neither 0 nor 1 ({shown})")


def missing_labels_message(name: str, scan: Scan, purpose: str) -> str:
    """What to say when a scan has no labels to `purpose` (\"train on\", \"evaluate against\")."""
    note = scan.info.get("labels_note")
    return f"{name}: no label column or property (1 = virtual) to {purpose}" + (f"; {note}" if note else "")
