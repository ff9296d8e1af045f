"""The in-memory scan every reader returns."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Scan:
    points: np.ndarray               # (N, 3) float64 x, y, z in the file's frame
    format: str                      # the format it was read from ("npy", "text", "ply")
    source: Any = None               # what the writer needs to reproduce the file (format-specific)
    labels: np.ndarray | None = None  # (N,) uint8 ground truth, where the file carries one
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.points.shape[0])
