"""The whole method on one scan: 3D -> Layer-Wise Nearest Point Map -> network -> labels -> 3D.

`bundle` is a ModelBundle or a model still loading (model.bundle_loader.BackgroundBundle): until
the map is prepared only its `preparation` settings, `path_levels` and `reads_intensity()` are
read, then `ready()` gives the loaded model."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Callable

import numpy as np

from model.elevation_band import inside_band, outside_band_warning
from model.intensity import sorted_rank
from model.prepare import prepare
from model.projection import check_points

# Nothing here imports torch before the map is prepared: `vpr clean` imports it in another thread
# meanwhile (model/bundle_loader.py). The network's modules are imported where they are used.
if TYPE_CHECKING:
    from model.checkpoint import ModelBundle


@dataclass
class CleanResult:
    scores: np.ndarray          # (N,) float32 probability of being virtual, input order
    labels: np.ndarray          # (N,) uint8, 1 = virtual
    threshold: float
    dropped_zero_range: int     # points at the sensor origin: no direction, kept as real
    seconds: dict = field(default_factory=dict)
    stations: list[dict] = field(default_factory=list)   # per station: name, points, removed, seconds
    warnings: list[str] = field(default_factory=list)
    intensity_used: bool = False   # whether the intensity vote judged the points (model/vote.py)
    # Points outside the elevations the model was trained on: kept, unjudged (model/elevation_band.py).
    outside_band: int = 0
    # Points at or above the threshold that the region gate kept: part of no ghost region
    # (model/ghost_regions.py); their scores were set just below the threshold.
    region_gate_kept: int = 0

    @property
    def removed(self) -> int:
        return int(self.labels.sum())


def clean_points(points: np.ndarray, bundle: ModelBundle, origin=(0.0, 0.0, 0.0),
                 threshold: float | None = None, progress: Callable[[str], None] | None = None,
                 intensity: np.ndarray | None = None, region_gate: bool = True) -> CleanResult:
    """Scores and labels every point of a scan whose sensor stood at `origin`; `intensity` (one
    value a point, any scale) lets a model with an intensity vote read it. Points outside the
    elevations the model was trained on get score 0 and stay (CleanResult.outside_band).
    `region_gate`: apply the model's region gate, where it has one (False: every point at or
    above the threshold goes)."""
    points = check_points(points)
    origin = np.asarray(origin, dtype=np.float64)
    # A float32 scan stays float32: every stage gathers the points it needs and computes in
    # float64 (the same values: float32 -> float64 is exact), and a float64 copy of a 10M-point
    # scan is 240 MB. Subtracting a zero origin would copy the whole cloud for nothing.
    local = points if points.dtype in (np.float32, np.float64) else points.astype(np.float64)
    if origin.any():
        local = local - origin
    band = bundle.preparation.elevation_band_deg
    inside = inside_band(local, band)
    if inside is None:
        result = _clean_judged(local, bundle, threshold, progress, intensity, region_gate)
    else:
        judged = _clean_judged(local[inside], bundle, threshold, progress,
                               None if intensity is None else np.asarray(intensity)[inside], region_gate)
        result = replace(judged, scores=np.zeros(len(local), np.float32), labels=np.zeros(len(local), np.uint8),
                         outside_band=int(len(local) - inside.sum()))
        result.scores[inside], result.labels[inside] = judged.scores, judged.labels
        result.warnings = [outside_band_warning(result.outside_band, len(local), band)] + judged.warnings
    return result


def _clean_judged(local: np.ndarray, bundle: ModelBundle, threshold: float | None,
                  progress: Callable[[str], None] | None, intensity: np.ndarray | None,
                  region_gate: bool = True) -> CleanResult:
    """clean_points on the points the model judges, already in the sensor frame."""
    timings: dict[str, float] = {}
    say = progress or (lambda message: None)

    say("projecting to the Layer-Wise Nearest Point Map")
    prepared = prepare(local, bundle.preparation, bundle.path_levels, timings)
    bundle = bundle.ready()
    # Imported once the map is prepared: it imports torch, which may still be being imported.
    from model.inference import REFINE_GATE, predict_cells, reads_intensity, score_points

    threshold = bundle.pipeline.threshold if threshold is None else float(threshold)
    say("running the network")
    t0 = time.perf_counter()
    prob, cell_feats = predict_cells(bundle, prepared)
    t1 = time.perf_counter()
    say("unprojecting labels to the points")
    rank = sorted_rank(prepared, intensity) if bundle.reads_intensity() else None
    scores = score_points(bundle, prepared, prob, cell_feats, rank=rank)
    t2 = time.perf_counter()
    timings.update(inference=t1 - t0, unprojection=t2 - t1)
    gate = bundle.pipeline.region_gate if region_gate else None
    gate_kept = 0
    if gate is not None:
        from model.ghost_regions import gate_mapped_scores

        say("keeping what forms no ghost region")
        scores, gate_kept = gate_mapped_scores(local, scores, threshold, gate, prepared.layer_map)
        timings["region_gate"] = time.perf_counter() - t2
    labels = (scores >= threshold).astype(np.uint8)
    warnings = []
    if bundle.pipeline.unprojection in ("refined", "voted") and threshold < REFINE_GATE:
        warnings.append(f"threshold {threshold:g} is below the refinement gate {REFINE_GATE:g}: points whose "
                        "neighbourhood has no cell at the gate are judged by cell probabilities, not by the head")
    return CleanResult(scores=scores, labels=labels, threshold=threshold,
                       dropped_zero_range=prepared.layer_map.projection.dropped, seconds=timings, warnings=warnings,
                       intensity_used=reads_intensity(bundle, rank), region_gate_kept=gate_kept)


# A sensor origin this far from the points' centroid means a georeferenced file whose origin was
# not given: projecting it from (0, 0, 0) would put the whole scan in a few pixels.
FAR_FROM_ORIGIN_M = 1000.0


def station_points(scan, station, origin=None) -> tuple[np.ndarray, list[str]]:
    """A station's points in its sensor frame, `(p - t) @ R`; without a known pose, relative to
    `origin` (the user's), else (0, 0, 0) with a warning where the points are far from it."""
    warnings: list[str] = []
    if station.pose_known and station.sensor_frame is not None:
        frame = station.sensor_frame
        return (frame if len(station.index) == len(frame) else frame[station.index - station.sensor_first]), warnings
    points = scan.points if scan.covers_all(station) else scan.points[station.index]
    if station.pose_known:
        if np.allclose(station.rotation, np.eye(3)) and not np.any(station.translation):
            return points, warnings
        return (points - station.translation) @ station.rotation, warnings
    if origin is not None and np.any(origin):
        return points - np.asarray(origin, dtype=np.float64), warnings
    if origin is None:
        far = far_from_origin(points)
        if far:
            label = f"station {station.name!r}" if station.name else "the scan"
            warnings.append(f"{label}: {far}; give the sensor position: --origin x,y,z or a SCAN.origin file "
                            "beside it on the command line, the `origin` field of an upload or job in the service")
    return points, warnings


def far_from_origin(points: np.ndarray) -> str | None:
    """What is wrong when the points lie so far from (0, 0, 0) that it cannot be their sensor's
    position (FAR_FROM_ORIGIN_M), else None."""
    if not len(points):
        return None
    distance = float(np.linalg.norm(points.mean(axis=0, dtype=np.float64)))
    if distance <= FAR_FROM_ORIGIN_M:
        return None
    return (f"the points' centroid is {distance / 1000:.1f} km from (0, 0, 0), the assumed sensor origin "
            "(a georeferenced file?)")


def clean_station(scan, station_index: int, bundle: ModelBundle, origin=None, threshold: float | None = None,
                  progress: Callable[[str], None] | None = None,
                  intensity: np.ndarray | None = None, region_gate: bool = True) -> CleanResult:
    """Scores and labels of one station's points (in Station.index order), in its sensor frame.
    The service runs one of these per station (one task each) and joins them with
    join_station_results. `intensity`: the file's, in its point order (scan_io.intensity), or
    None to judge by geometry alone."""
    station = scan.station_list()[station_index]
    started = time.perf_counter()
    if len(station.index) == 0:
        threshold = bundle.ready().pipeline.threshold if threshold is None else float(threshold)
        result = CleanResult(np.zeros(0, np.float32), np.zeros(0, np.uint8), threshold, 0)
    else:
        local, warnings = station_points(scan, station, origin)
        # A station of the whole scan needs no copy of its intensity (as station_points, its points).
        station_intensity = intensity if intensity is None or scan.covers_all(station) else intensity[station.index]
        result = clean_points(local, bundle, threshold=threshold, progress=progress, intensity=station_intensity,
                              region_gate=region_gate)
        result.warnings = warnings + result.warnings
    result.stations = [{"name": station.name or f"station {station_index}", "points": int(len(station.index)),
                        "removed": result.removed, "pose_known": bool(station.pose_known),
                        "intensity_used": result.intensity_used, "outside_band": result.outside_band,
                        "region_gate_kept": result.region_gate_kept,
                        "seconds": time.perf_counter() - started}]
    return result


def join_station_results(scan, results: list[CleanResult]) -> CleanResult:
    """Per-station results back into the file's point order. Points in no station (invalid
    returns) get score 0 and label 0: they stay in the file, untouched."""
    stations = scan.station_list()
    if len(results) != len(stations):
        raise ValueError(f"{len(results)} results for {len(stations)} stations")
    scores = np.zeros(len(scan), dtype=np.float32)
    labels = np.zeros(len(scan), dtype=np.uint8)
    seconds: dict[str, float] = {}
    per_station, warnings = [], []
    for station, result in zip(stations, results):
        if len(result.labels) != len(station.index):
            raise ValueError(f"station {station.name!r}: {len(result.labels)} labels for {len(station.index)} points")
        scores[station.index] = result.scores
        labels[station.index] = result.labels
        for stage, value in result.seconds.items():
            seconds[stage] = seconds.get(stage, 0.0) + value
        per_station += result.stations
        warnings += [w for w in result.warnings if w not in warnings]
    threshold = results[0].threshold if results else 0.5
    return CleanResult(scores=scores, labels=labels, threshold=threshold,
                       dropped_zero_range=sum(r.dropped_zero_range for r in results), seconds=seconds,
                       stations=per_station, warnings=warnings,
                       intensity_used=any(r.intensity_used for r in results),
                       outside_band=sum(r.outside_band for r in results),
                       region_gate_kept=sum(r.region_gate_kept for r in results))


def clean_scan(scan, bundle: ModelBundle, origin=None, threshold: float | None = None,
               progress: Callable[[str], None] | None = None, use_intensity: bool = True,
               region_gate: bool = True) -> CleanResult:
    """The method on every station of a scan file, each from its own sensor position; scores and
    labels in the file's point order. Warnings (a georeferenced file cleaned from (0, 0, 0)) also
    go to scan.info["warnings"] for the report. `use_intensity`: read the file's intensity where
    the model has an intensity vote (False: geometry alone). `region_gate`: as clean_points."""
    say = progress or (lambda message: None)
    stations = scan.station_list()
    intensity = file_intensity(scan, bundle) if use_intensity else None
    results = []
    for number, station in enumerate(stations):
        if len(stations) > 1:
            say(f"station {number + 1} of {len(stations)}: {station.name or number} "
                f"({len(station.index):,} points)")
        results.append(clean_station(scan, number, bundle, origin, threshold, progress, intensity, region_gate))
    result = join_station_results(scan, results)
    known = scan.info.setdefault("warnings", [])
    known += [w for w in result.warnings if w not in known]
    result.warnings = list(known)
    return result


def file_intensity(scan, bundle: ModelBundle) -> np.ndarray | None:
    """The scan's intensity where the model reads it (it has an intensity vote), else None:
    reading a format's fields costs time and memory for nothing otherwise."""
    if not bundle.reads_intensity():
        return None
    from model.scan_io.intensity import scan_intensity

    return scan_intensity(scan)


def set_cpu_threads(threads: int | None = None) -> None:
    """Torch uses the cores this process owns (sched_getaffinity), not every core of the host;
    glibc keeps at most MALLOC_ARENAS arenas."""
    set_torch_threads(threads)
    limit_malloc_arenas()


def set_torch_threads(threads: int | None = None) -> None:
    """torch's threads: as many as the cores this process owns (sched_getaffinity)."""
    import torch

    torch.set_num_threads(threads or len(os.sched_getaffinity(0)))


MALLOC_ARENAS = int(os.environ.get("VPR_MALLOC_ARENAS", "2"))
_M_ARENA_MAX = -8   # glibc's mallopt parameter


def limit_malloc_arenas(arenas: int = MALLOC_ARENAS) -> None:
    """At most `arenas` glibc malloc arenas. By default glibc gives each thread that allocates its
    own arena (up to 8 per core) and keeps their freed memory: the refinement head's chunks on two
    threads raised a 10M-point clean's peak from about 1.85 GB to 2.05 GB, two arenas keep about
    half of that (docs/PERFORMANCE.md). No effect off glibc, or with 0."""
    if arenas <= 0:
        return
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").mallopt(_M_ARENA_MAX, arenas)
    except (OSError, AttributeError):
        pass
