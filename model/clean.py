"""The whole method on one scan: 3D -> Layer-Wise Nearest Point Map -> network -> labels -> 3D."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

from model.checkpoint import ModelBundle
from model.inference import predict_cells, score_points
from model.prepare import prepare
from model.projection import check_points


@dataclass
class CleanResult:
    scores: np.ndarray          # (N,) float32 probability of being virtual, input order
    labels: np.ndarray          # (N,) uint8, 1 = virtual
    threshold: float
    dropped_zero_range: int     # points at the sensor origin: no direction, kept as real
    seconds: dict = field(default_factory=dict)

    @property
    def removed(self) -> int:
        return int(self.labels.sum())


def clean_points(points: np.ndarray, bundle: ModelBundle, origin=(0.0, 0.0, 0.0),
                 threshold: float | None = None, progress: Callable[[str], None] | None = None) -> CleanResult:
    """Scores and labels every point of a scan whose sensor stood at `origin`."""
    points = check_points(points)
    origin = np.asarray(origin, dtype=np.float64)
    # Subtracting a zero origin would copy the whole cloud (240 MB at 10M points) for nothing.
    local = points.astype(np.float64, copy=False)
    if origin.any():
        local = local - origin
    threshold = bundle.pipeline.threshold if threshold is None else float(threshold)
    timings: dict[str, float] = {}
    say = progress or (lambda message: None)

    say("projecting to the Layer-Wise Nearest Point Map")
    prepared = prepare(local, bundle.pipeline, bundle.network.config.path_levels, timings)
    say("running the network")
    t0 = time.perf_counter()
    prob, cell_feats = predict_cells(bundle, prepared)
    t1 = time.perf_counter()
    say("unprojecting labels to the points")
    scores = score_points(bundle, prepared, prob, cell_feats)
    t2 = time.perf_counter()
    timings.update(inference=t1 - t0, unprojection=t2 - t1)
    labels = (scores >= threshold).astype(np.uint8)
    return CleanResult(scores=scores, labels=labels, threshold=threshold,
                       dropped_zero_range=prepared.layer_map.projection.dropped, seconds=timings)


def set_cpu_threads(threads: int | None = None) -> None:
    """Torch uses the cores this process owns (sched_getaffinity), not every core of the host."""
    import os

    torch.set_num_threads(threads or len(os.sched_getaffinity(0)))
