"""What crosses formats (`--output-format`): the kept points in the file's frame, their attributes
under common names, and the stations they came from. Each format's module can turn its Scan into
per-point columns and write a Table; the faithful same-format writers never go through here."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from model.scan_io.scan import Station

# Names the formats use for the same attribute -> the one name a Table uses.
ALIASES = {
    "intensity": "intensity", "scalar_intensity": "intensity",
    "red": "red", "green": "green", "blue": "blue",
    "r": "red", "g": "green", "b": "blue",
    "colorred": "red", "colorgreen": "green", "colorblue": "blue",
    "diffuse_red": "red", "diffuse_green": "green", "diffuse_blue": "blue",
    "classification": "classification", "class": "classification",
    "returnnumber": "return_number", "return_number": "return_number", "returnindex": "return_index",
    "numberofreturns": "number_of_returns", "number_of_returns": "number_of_returns",
    "returncount": "number_of_returns",
    "gpstime": "gps_time", "gps_time": "gps_time", "timestamp": "gps_time",
    "rowindex": "row", "columnindex": "column",
    "nx": "normal_x", "ny": "normal_y", "nz": "normal_z",
    "nor:normalx": "normal_x", "nor:normaly": "normal_y", "nor:normalz": "normal_z",
    "normal_x": "normal_x", "normal_y": "normal_y", "normal_z": "normal_z",
}
COORDINATES = {"x", "y", "z"}


def common_name(name: str) -> str:
    return ALIASES.get(name.lower(), name)


@dataclass
class Table:
    points: np.ndarray                      # (M, 3) float64, the file's frame
    columns: dict[str, np.ndarray]          # per-point attributes, common names where known
    stations: list[Station] = field(default_factory=list)   # indices into `points`
    mark: np.ndarray | None = None          # (M,) uint8, 1 = virtual, for --mark
    dropped: list[str] = field(default_factory=list)         # attributes a target could not hold

    def __len__(self) -> int:
        return int(self.points.shape[0])


def number_columns(columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """One-dimensional numeric columns only (a 3-element LAS extra dimension becomes three)."""
    out: dict[str, np.ndarray] = {}
    for name, values in columns.items():
        values = np.asarray(values)
        if not (np.issubdtype(values.dtype, np.number) or values.dtype == bool):
            continue
        if values.ndim == 1:
            out[name] = values
        elif values.ndim == 2:
            for k in range(values.shape[1]):
                out[f"{name}_{k}"] = values[:, k]
    return out


def with_virtual_field(records: np.ndarray, mark: np.ndarray) -> np.ndarray:
    """Structured records with a `virtual` uchar field holding `mark` (replacing one already there):
    how PLY and PCD files carry `--mark`."""
    names = [n for n in records.dtype.names if n != "virtual"]
    out = np.empty(len(records), dtype=[(n, records.dtype.fields[n][0]) for n in names] + [("virtual", "u1")])
    for n in names:
        out[n] = records[n]
    out["virtual"] = mark
    return out
