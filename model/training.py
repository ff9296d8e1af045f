"""Training: the network on cell labels (Eq. 6), then the per-point refinement head on point labels.

Scans are prepared once (map, features, path keys): into the on-disk map cache (model/map_cache.py),
from which a training step loads the one scan it draws, or without a cache into memory. A horizontal
flip of a map is the map of the cloud mirrored in y (u -> W - 1 - u), so a flipped sample flips its
features and remaps its path keys on every level instead of being prepared again: geometry stays
consistent. Progress for people goes to a `Progress` (model/progress.py); every history entry also
goes to `record` (the CLI's JSON-lines file), or as a JSON line to `log` when there is no `record`.
"""
from __future__ import annotations

import json
import math
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Literal

import numpy as np
import torch
from pydantic import BaseModel, Field

from model.checkpoint import ModelBundle
from model.evaluation import point_metrics
from model.config import PipelineConfig
from model.elevation_band import scans_extent, union
from model.inference import predict_cells
from model.intensity import sorted_rank
from model.loss import masked_bce
from model.map_cache import MapCache, entry_key
from model.network import NetworkConfig, VirtualPointNet
from model.prepare import PreparedMap, batch_csr, prepare
from model.progress import Progress
from model.ray_paths import PathKeys
from model.refinement import (MIRROR_VERSION, MirrorGeometry, RefinementHead, intensity_columns, network_columns,
                              point_features)
from model.vote import IntensityTables
from model.unprojection import (
    UNPROJECTION_RULES, cell_labels_from_points, sorted_point_layers, unproject_nearest_sampled)


class TrainConfig(BaseModel):
    steps: int = 2000
    lr: float = 1e-4
    # Cosine decay to lr * lr_final_ratio over `steps`: with one scan per step and a constant rate
    # the validation F1 swung by 0.07 from one checkpoint to the next (docs/MODEL_CARD.md).
    lr_schedule: Literal["constant", "cosine"] = "cosine"
    lr_final_ratio: float = Field(0.05, ge=0.0, le=1.0)
    betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 0.2
    pos_weight: float | None = Field(4.0, description="weight of virtual cells in the BCE (None: Eq. 6 as is)")
    flip_probability: float = 0.5
    validate_every: int = 100
    checkpoint_every: int = 100
    # Every this many steps the network's weights are also kept (0: never) in snapshot_dir(checkpoint),
    # to be chosen among afterwards on a validation figure the run itself does not compute
    # (scripts/select_snapshot.py: the mean over validation groups).
    snapshot_every: int = 0
    # End the run after this step (None: after `steps`) while the rate still follows the schedule
    # over `steps`: the first half of a longer run, as one command (docs/RESULTS.md, vpr-cpu-v19).
    stop_after: int | None = Field(None, ge=1)
    seed: int = 0
    refine_steps: int = 1500
    refine_points_per_scan: int = 60000
    # The head's width. 48 through vpr-cpu-v4; wider heads trained longer did better on validation
    # (docs/RESULTS.md, "The refinement head's size") at a cost per candidate point.
    refine_hidden: int = 48
    refine_activation: Literal["gelu", "relu"] = "gelu"
    refine_mirror: int = MIRROR_VERSION   # the version of the mirror columns the head reads
    # The share of the head's training rows whose network columns (model.refinement.network_columns)
    # are swapped for another row's, drawn anew each batch (0: none, every head through vpr-cpu-v22).
    # A network that is right on nearly every head scan teaches the head to follow it, and the head
    # then keeps its false positives on scans unlike its training (docs/RESULTS.md, vpr-cpu-v22);
    # with the evidence sometimes wrong the head must also read the geometry.
    refine_evidence_dropout: float = Field(0.0, ge=0.0, le=1.0)
    # The same for an intensity head's intensity columns (model.refinement.intensity_columns),
    # drawn apart from the network's: where a scan's intensity follows no model the head learned,
    # its geometry columns must still decide (docs/RESULTS.md, vpr-cpu-v29).
    refine_intensity_dropout: float = Field(0.0, ge=0.0, le=1.0)
    # A floor (m) under the range column the head is trained and run with (RefinementHead.min_range_m;
    # 0: none, every shipped head). vpr-cpu-v37 put a 2 m floor under heads trained without one;
    # a head trained with it never sees the range below it (vpr-cpu-v38 was so trained and did
    # worse: docs/RESULTS.md, "A head trained with its floor").
    refine_min_range_m: float = Field(0.0, ge=0.0)
    vote_steps: int = 4000                # the neighbourhood vote's (model/vote.py), when it is trained

    @property
    def last_step(self) -> int:
        """The step the run ends after: `stop_after`, else `steps`."""
        return min(self.steps, self.stop_after or self.steps)


@dataclass
class Sample:
    name: str
    prepared: PreparedMap
    labels: np.ndarray   # (N,) uint8 per point
    cells: np.ndarray    # (L, H, W) float32 cell labels


def load_labelled(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Points in their sensor's frame and per-point labels (1 = virtual) of a labelled scan: the
    3DRN layout (.npy or text, N x 4: x, y, z, label), or any format `vpr evaluate` reads labels
    from. A file with its sensor's pose (E57, PTX, PCD) is brought into the sensor's frame; the
    others are taken from the position in their SCAN.origin file (model/scan_io/origin.py), else
    as in it already. A training map is projected from the sensor, so a file of several scan
    positions, or one whose points lie kilometres from (0, 0, 0) with no position given (a
    georeferenced LAS), is refused with what to do: projected from the wrong place it would teach
    the network nothing."""
    from model.clean import far_from_origin, station_points
    from model.errors import ScanInputError
    from model.scan_io import read_scan
    from model.scan_io.origin import sidecar_origin, sidecar_path
    from model.scan_io.scan import missing_labels_message

    scan = read_scan(path)
    if scan.labels is None:
        raise ScanInputError(missing_labels_message(path.name, scan, "train on"))
    stations = stations_with_points(scan)
    if len(stations) != 1:
        raise ScanInputError(f"{path.name}: {len(stations)} scan positions with points; training takes one "
                             "scan position a file (write each scan of the file to its own file)")
    station = stations[0]
    origin = None if station.pose_known else sidecar_origin(path)
    points, _ = station_points(scan, station, origin)
    far = None if station.pose_known or origin is not None else far_from_origin(points)
    if far:
        raise ScanInputError(f"{path.name}: {far}; training needs the points relative to the scanner: "
                             f"write its position x y z into {sidecar_path(path).name} beside it, or give a "
                             "format that carries the pose (E57, PTX, PCD VIEWPOINT)")
    return points, scan.labels[station.index]


def load_labelled_intensity(path: Path) -> np.ndarray | None:
    """The intensity of load_labelled's points, in its order (model.scan_io.intensity), or None
    where the file has none."""
    from model.scan_io import read_scan
    from model.scan_io.intensity import scan_intensity

    scan = read_scan(path)
    intensity = scan_intensity(scan)
    stations = stations_with_points(scan)
    return None if intensity is None or len(stations) != 1 else intensity[stations[0].index]


def stations_with_points(scan) -> list:
    """The scan positions of a file that hold points (load_labelled takes files of one)."""
    return [station for station in scan.station_list() if len(station.index)]


@dataclass
class NetworkSample:
    """Only what a training step reads: a tenth of a full Sample's memory, so hundreds fit."""

    name: str
    features: np.ndarray  # (L, F, H, W)
    cells: np.ndarray     # (L, H, W) cell labels
    valid: np.ndarray     # (L, H, W)
    keys: list[PathKeys]


def prepare_sample(path: Path, pipeline: PipelineConfig, levels: list[int]) -> Sample:
    points, labels = load_labelled(path)
    prepared = prepare(points, pipeline, levels)
    return Sample(path.stem, prepared, labels, cell_labels_from_points(prepared.layer_map, labels))


def network_sample(sample: Sample) -> NetworkSample:
    p = sample.prepared
    return NetworkSample(sample.name, p.features, sample.cells, p.layer_map.valid, p.keys)


class CachedScans(Sequence):
    """Training scans as `train_network` reads them: `scans[i]` is scan i's NetworkSample, loaded
    from the map cache when drawn (memory holds the last `in_memory` of them), prepared again only
    when the cache has lost it or it did not fit. `prepared` counts the preparations."""

    def __init__(self, paths: list[Path], pipeline: PipelineConfig, levels: list[int], cache: MapCache,
                 in_memory: int = 2):
        self.paths, self.pipeline, self.levels, self.cache = list(paths), pipeline, levels, cache
        self.keys = [entry_key(p, pipeline, levels, "network") for p in self.paths]
        for key in self.keys:
            cache.pin(key)
        self.in_memory = in_memory
        self._memory: OrderedDict[int, NetworkSample] = OrderedDict()
        self.prepared = 0

    def __len__(self) -> int:
        return len(self.paths)

    def ensure(self, i: int) -> bool:
        """Scan i in the cache (prepared and stored if it is not there); True if it was there."""
        if self.cache.touch(self.keys[i]):
            return True
        self._prepare(i)
        return False

    def _prepare(self, i: int) -> NetworkSample:
        sample = network_sample(prepare_sample(self.paths[i], self.pipeline, self.levels))
        self.prepared += 1
        if self.keys[i] not in self.cache.skipped:
            self.cache.put(self.keys[i], sample)
        return sample

    def __getitem__(self, i: int) -> NetworkSample:
        if i in self._memory:
            self._memory.move_to_end(i)
            return self._memory[i]
        sample = None
        if self.keys[i] not in self.cache.skipped:
            sample = self.cache.get(self.keys[i], NetworkSample)
        if sample is None:
            sample = self._prepare(i)
        self._memory[i] = sample
        while len(self._memory) > self.in_memory:
            self._memory.popitem(last=False)
        return sample


class SampleLoader:
    """Full Samples (validation, refinement) through the map cache: `load(path)`. `prepared` counts
    preparations."""

    def __init__(self, pipeline: PipelineConfig, levels: list[int], cache: MapCache | None):
        self.pipeline, self.levels, self.cache = pipeline, levels, cache
        self.prepared = 0

    def key(self, path: Path) -> str:
        return entry_key(path, self.pipeline, self.levels, "sample")

    def pin(self, paths: list[Path]) -> None:
        if self.cache is not None:
            for path in paths:
                self.cache.pin(self.key(path))

    def load(self, path: Path) -> Sample:
        key = self.key(path) if self.cache is not None else None
        if key is not None and key not in self.cache.skipped:
            sample = self.cache.get(key, Sample)
            if sample is not None:
                return sample
        sample = prepare_sample(path, self.pipeline, self.levels)
        self.prepared += 1
        if key is not None and key not in self.cache.skipped:
            self.cache.put(key, sample)
        return sample


def network_inputs(sample: NetworkSample, flip: bool):
    features, cells, valid, keys = sample.features, sample.cells, sample.valid, sample.keys
    if flip:
        features, cells, valid = features[..., ::-1], cells[..., ::-1], valid[..., ::-1]
        keys = [k.flipped() for k in keys]
    return (torch.from_numpy(np.ascontiguousarray(features))[None],
            [batch_csr([k]) for k in keys],
            torch.from_numpy(np.ascontiguousarray(cells))[None],
            torch.from_numpy(np.ascontiguousarray(valid))[None])


def network_point_scores(network: VirtualPointNet, samples: list[Sample],
                         pipeline: PipelineConfig) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(labels, scores) per sample: the network alone, its cells unprojected to the points by the
    nearest sampled range. Leaves the network in training mode, as validation during a run needs."""
    bundle = ModelBundle("validation", pipeline, network)
    network.eval()
    labels, scores = [], []
    for sample in samples:
        prob, _ = predict_cells(bundle, sample.prepared)
        scores.append(unproject_nearest_sampled(sample.prepared.layer_map, prob))
        labels.append(sample.labels)
    network.train()
    return labels, scores


def validate(network: VirtualPointNet, samples: list[Sample], pipeline: PipelineConfig) -> dict:
    """Pooled point-level metrics with the nearest-sampled-range unprojection."""
    labels, scores = network_point_scores(network, samples, pipeline)
    return point_metrics(np.concatenate(labels), np.concatenate(scores) >= pipeline.threshold)


def _record(entry: dict, record: Callable[[dict], None] | None, log: Callable[[str], None],
            progress: Progress | None) -> None:
    """A history entry to `record` (else to `log` as a JSON line), and to the progress display."""
    if record is not None:
        record(entry)
    else:
        log(json.dumps(entry))
    if progress is not None:
        progress.report(entry)


def learning_rate(config: TrainConfig, step: int) -> float:
    """The rate of step `step` (0-based) under the configured schedule."""
    if config.lr_schedule == "constant" or config.steps <= 1:
        return config.lr
    final = config.lr * config.lr_final_ratio
    progress = min(step / (config.steps - 1), 1.0)
    return final + 0.5 * (config.lr - final) * (1.0 + math.cos(math.pi * progress))


def train_network(network: VirtualPointNet, train: Sequence[NetworkSample], val: list[Sample],
                  pipeline: PipelineConfig, config: TrainConfig, checkpoint: Path,
                  log: Callable[[str], None] = print, progress: Progress | None = None,
                  record: Callable[[dict], None] | None = None) -> list[dict]:
    """AdamW on masked BCE, one scan per step; resumes from `checkpoint` if it exists.

    `train` is any sequence (a list in memory, or CachedScans that loads the drawn scan from disk).
    With validation scans, the network that is returned is the one with the best validation F1
    seen at any validation step, not the last: with one scan per step the F1 swings by several
    points from one validation to the next (0.70-0.77 in the shipped model's training).
    Every history entry goes to `record` (else to `log` as a JSON line) and to `progress`.
    """
    optimizer = torch.optim.AdamW(network.parameters(), lr=config.lr, betas=config.betas,
                                  weight_decay=config.weight_decay)
    rng = np.random.default_rng(config.seed)
    history: list[dict] = []
    start_step = 0
    earlier_seconds = 0.0   # training time of the runs this one resumes, so `seconds` counts them all
    best: dict = {"f1": -1.0, "step": 0, "network": None}
    if checkpoint.exists():
        state = torch.load(checkpoint, weights_only=True)
        network.load_state_dict(state["network"])
        optimizer.load_state_dict(state["optimizer"])
        start_step, history = state["step"], state["history"]
        earlier_seconds = checkpoint_seconds(state)
        best = state.get("best", best)
        rng = np.random.default_rng([config.seed, start_step])
        log(f"resumed from step {start_step}")
    last = config.last_step
    if config.stop_after is not None and start_step >= config.stop_after:
        log(f"the checkpoint is at step {start_step}, past --stop-after {config.stop_after}: nothing to train")
    if progress is not None:
        progress.start("network", last, start_step)
        progress.restore_best(best["f1"], best["step"])
    network.train()
    running, started = [], time.perf_counter()
    for step in range(start_step, last):
        for group in optimizer.param_groups:   # set from the step, so a resumed run continues the curve
            group["lr"] = learning_rate(config, step)
        sample = train[int(rng.integers(len(train)))]
        features, paths, cells, valid = network_inputs(sample, rng.random() < config.flip_probability)
        loss = masked_bce(network(features, paths), cells, valid, config.pos_weight)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        running.append(loss.item())
        done = step + 1
        if progress is not None:
            progress.update(done, float(np.mean(running)))
        if done % config.validate_every == 0 or done == last:
            metrics = validate(network, val, pipeline) if val else {}
            entry = {"step": done, "loss": float(np.mean(running)),
                     "seconds": earlier_seconds + time.perf_counter() - started,
                     **{k: metrics[k] for k in ("precision", "recall", "f1") if k in metrics}}
            history.append(entry)
            running = []
            _record(entry, record, log, progress)
            if "f1" in entry and entry["f1"] > best["f1"]:
                best = {"f1": entry["f1"], "step": done,
                        "network": {k: v.detach().clone() for k, v in network.state_dict().items()}}
        if config.snapshot_every and done % config.snapshot_every == 0:
            snapshots = snapshot_dir(checkpoint)
            snapshots.mkdir(parents=True, exist_ok=True)
            tmp = snapshots / f".step_{done:06d}.tmp"
            torch.save(network.state_dict(), tmp)
            tmp.replace(snapshots / f"step_{done:06d}.pt")
        if done % config.checkpoint_every == 0 or done == last:
            tmp = checkpoint.with_suffix(".tmp")
            torch.save({"network": network.state_dict(), "optimizer": optimizer.state_dict(),
                        "step": done, "history": history, "best": best,
                        "seconds": earlier_seconds + time.perf_counter() - started}, tmp)
            tmp.replace(checkpoint)
    if progress is not None:
        progress.finish()
    if best["network"] is not None:
        network.load_state_dict(best["network"])
        log(f"keeping the network of step {best['step']} (validation F1 {best['f1']:.4f})")
    return history


def snapshot_dir(checkpoint: Path) -> Path:
    """Where a run with TrainConfig.snapshot_every keeps its snapshots: step_NNNNNN.pt, network weights."""
    return checkpoint.with_suffix(".snapshots")


def checkpoint_seconds(state: dict | Path) -> float:
    """Seconds of network training a checkpoint holds, over every run that wrote it (0 for none;
    checkpoints written before this was kept give their last validation's time)."""
    if isinstance(state, Path):
        if not state.exists():
            return 0.0
        state = torch.load(state, weights_only=True)
    if "seconds" in state:
        return float(state["seconds"])
    return float(state["history"][-1]["seconds"]) if state.get("history") else 0.0


def balanced_draw(labels: np.ndarray, rows: np.ndarray, points: int,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """At most `points` of `rows`: up to half of them virtual and the rest real, each class drawn
    uniformly, and each drawn row's weight (its class's rows) / (its class's drawn rows), so the
    weighted draw has the true class balance. Both classes are drawn: keeping every virtual point
    first left no room for real ones in scans with more ghosts than `points` (dense streets), and
    the head learned that a dense scan is all ghosts."""
    virtual = rows[labels[rows] == 1]
    real = rows[labels[rows] == 0]
    take_virtual = rng.choice(virtual, size=min(virtual.size, points // 2), replace=False)
    take_real = rng.choice(real, size=min(real.size, points - take_virtual.size), replace=False)
    weight = np.concatenate([np.full(take_virtual.size, virtual.size / max(take_virtual.size, 1)),
                             np.full(take_real.size, real.size / max(take_real.size, 1))])
    return np.concatenate([take_virtual, take_real]), weight


def refinement_data(network: VirtualPointNet, paths: list[Path], pipeline: PipelineConfig,
                    points_per_scan: int, rng: np.random.Generator,
                    loader: SampleLoader | None = None,
                    progress: Progress | None = None,
                    mirror: int = MIRROR_VERSION, intensity: bool = False,
                    min_range_m: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Point features, labels and weights from the frozen network, `points_per_scan` points a scan
    at most: up to half of them virtual and the rest real, each class drawn uniformly and weighted
    by (its points in the scan) / (points drawn), so the weighted sample has the scan's true class
    balance. Scans are prepared (or loaded from the `loader`'s map cache) one at a time. With
    `intensity` the features of a head that reads it, from the scans that carry intensity only;
    `min_range_m` the floor under the range column the head will run with."""
    bundle = ModelBundle("refinement", pipeline, network).eval()

    def draw(sample: Sample, path: Path) -> tuple[np.ndarray, np.ndarray]:
        layer_map = sample.prepared.layer_map
        brightness = None
        if intensity:
            rank = sorted_rank(sample.prepared, load_labelled_intensity(path))
            if rank is None:
                return np.zeros((0, 0), np.float32), np.zeros((0, 2))
            brightness = IntensityTables.of(sample.prepared, rank)
        prob, cell_feats = predict_cells(bundle, sample.prepared)
        point_labels = sample.labels[layer_map.order]
        chosen, weight = balanced_draw(point_labels, np.arange(point_labels.size), points_per_scan, rng)
        # A point's features depend on the map and on it alone: only the drawn points are computed.
        feats = point_features(layer_map, sorted_point_layers(layer_map, chosen), prob, cell_feats,
                               mirror=MirrorGeometry.of(sample.prepared, mirror), brightness=brightness,
                               min_range_m=min_range_m)
        return feats, np.stack([point_labels[chosen], weight], axis=1)

    return rows_of_scans(paths, draw, loader or SampleLoader(pipeline, network.config.path_levels, None),
                         progress, "refine maps")


def rows_of_scans(paths: list[Path], draw: Callable[[Sample, Path], tuple[np.ndarray, np.ndarray]],
                  loader: SampleLoader, progress: Progress | None, stage: str) -> tuple[torch.Tensor, torch.Tensor]:
    """A head's training rows: `draw(sample, path)` gives one scan's (features, (label, weight) rows);
    scans are prepared (or loaded from the loader's map cache) one at a time."""
    feats, labels = [], []
    if progress is not None:
        progress.start(stage, len(paths), every=max(1, len(paths) // 10))
    for done, path in enumerate(paths, 1):
        if progress is not None and done > 1:
            progress.update(done - 1)
        scan_feats, scan_labels = draw(loader.load(path), path)
        if len(scan_feats):          # a scan may give no rows (an intensity head's scan without intensity)
            feats.append(scan_feats)
            labels.append(scan_labels)
    if progress is not None:
        progress.update(len(paths))
        progress.finish()
    if not feats:
        return torch.zeros((0, 0)), torch.zeros((0, 2))
    return torch.from_numpy(np.concatenate(feats)), torch.from_numpy(np.concatenate(labels).astype(np.float32))


REFINE_LR = 2e-3


def train_refinement(network: VirtualPointNet, train: list[Path], pipeline: PipelineConfig,
                     config: TrainConfig, log: Callable[[str], None] = print, loader: SampleLoader | None = None,
                     progress: Progress | None = None, record: Callable[[dict], None] | None = None,
                     intensity: bool = False) -> RefinementHead:
    """A refinement head for the frozen `network`; with `intensity` one that reads the intensity
    too (model.vote.IntensityTables.head_columns), trained on the scans that carry it."""
    rng = np.random.default_rng(config.seed + 1)
    feats, target = refinement_data(network, train, pipeline, config.refine_points_per_scan, rng, loader, progress,
                                    config.refine_mirror, intensity, config.refine_min_range_m)
    if len(feats) == 0:
        raise ValueError("no refinement scan gave rows" + (" (none has usable intensity)" if intensity else ""))
    head = RefinementHead(feats.shape[1], hidden=config.refine_hidden, mirror=config.refine_mirror,
                          activation=config.refine_activation, intensity=intensity,
                          min_range_m=config.refine_min_range_m)
    return fit_head(feats, target, config.refine_hidden, config.refine_steps, rng, log=log, progress=progress,
                    record=record, head=head, evidence_dropout=config.refine_evidence_dropout,
                    evidence_columns=network_columns(feats.shape[1], config.refine_mirror, intensity),
                    intensity_dropout=config.refine_intensity_dropout if intensity else 0.0,
                    intensity_columns=intensity_columns(config.refine_mirror) if intensity else None)


def swap_evidence(batch_feats: torch.Tensor, feats: torch.Tensor, columns: np.ndarray, share: float,
                  rng: np.random.Generator) -> torch.Tensor:
    """`batch_feats` (a copy of rows of `feats`) with `share` of its rows, drawn by `rng`, given the
    `columns` of other rows of `feats` drawn uniformly: the network's evidence of another point,
    real-looking values that say nothing of this one. Swapped rather than zeroed: a zero
    probability is evidence too ("real"), and the cell features have no neutral value."""
    rows = torch.from_numpy(np.flatnonzero(rng.random(batch_feats.shape[0]) < share))
    donors = torch.from_numpy(rng.integers(0, feats.shape[0], rows.numel()))
    cols = torch.from_numpy(columns)
    batch_feats[rows[:, None], cols] = feats[donors[:, None], cols]
    return batch_feats


def fit_head(feats: torch.Tensor, target: torch.Tensor, hidden: int, steps: int, rng: np.random.Generator,
             lr: float = REFINE_LR, log: Callable[[str], None] = print, progress: Progress | None = None,
             record: Callable[[dict], None] | None = None, activation: str = "gelu",
             mirror: int = MIRROR_VERSION, head: torch.nn.Module | None = None,
             stage: str = "refine", evidence_dropout: float = 0.0,
             evidence_columns: np.ndarray | None = None, intensity_dropout: float = 0.0,
             intensity_columns: np.ndarray | None = None) -> torch.nn.Module:
    """A head trained on `refinement_data`'s features and (label, weight) rows, batches drawn by `rng`:
    a new RefinementHead, or the untrained `head` given (the vote's, model/vote_training.py). With
    `evidence_dropout`, that share of each batch's rows gets the `evidence_columns` of other rows
    (TrainConfig.refine_evidence_dropout); with `intensity_dropout` likewise the
    `intensity_columns`, the rows drawn apart (TrainConfig.refine_intensity_dropout)."""
    if evidence_dropout > 0 and evidence_columns is None:
        raise ValueError("evidence_dropout needs the evidence_columns to swap")
    if intensity_dropout > 0 and intensity_columns is None:
        raise ValueError("intensity_dropout needs the intensity_columns to swap")
    if progress is not None:
        progress.start(stage, steps)
    if head is None:
        head = RefinementHead(feats.shape[1], hidden=hidden, mirror=mirror, activation=activation)
    optimizer = torch.optim.AdamW(head.parameters(), lr=lr, weight_decay=1e-4)
    # Cosine decay to a twentieth: long head runs (18,000 steps and more) kept improving with it.
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, max(steps, 1), eta_min=lr * 0.05)
    batch = 8192
    mean_weight = target[:, 1].mean()
    for step in range(steps):
        idx = torch.from_numpy(rng.integers(0, feats.shape[0], batch))
        batch_feats = feats[idx]
        if evidence_dropout > 0:
            batch_feats = swap_evidence(batch_feats, feats, evidence_columns, evidence_dropout, rng)
        if intensity_dropout > 0:
            batch_feats = swap_evidence(batch_feats, feats, intensity_columns, intensity_dropout, rng)
        logits = head(batch_feats)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(
            logits, target[idx, 0], weight=target[idx, 1] / mean_weight)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        schedule.step()
        if progress is not None:
            progress.update(step + 1, loss.item())
        if (step + 1) % 500 == 0:
            _record({f"{stage}_step": step + 1, "loss": loss.item()}, record, log, progress)
    if progress is not None:
        progress.finish()
    return head.eval()


def evaluate_bundle(bundle: ModelBundle, samples: list[Sample], rules=UNPROJECTION_RULES) -> dict:
    """Pooled point metrics per unprojection rule, and the ceiling of perfect cell labels."""
    from model.inference import scores_by_rule
    from model.unprojection import unproject_eq5

    results = {}
    labels = np.concatenate([s.labels for s in samples])
    per_rule = {rule: [] for rule in rules}
    ceiling = {"eq5": [], "nearest_sampled": []}
    runnable = [rule for rule in rules if rule in bundle.available_rules()]
    for sample in samples:
        prob, cell_feats = predict_cells(bundle, sample.prepared)
        for rule, scores in scores_by_rule(bundle, sample.prepared, prob, cell_feats, runnable).items():
            per_rule[rule].append(scores >= bundle.pipeline.threshold)
        ceiling["eq5"].append(unproject_eq5(sample.prepared.layer_map, sample.cells) >= 0.5)
        ceiling["nearest_sampled"].append(unproject_nearest_sampled(sample.prepared.layer_map, sample.cells) >= 0.5)
    for rule, predicted in per_rule.items():
        if predicted:
            results[rule] = point_metrics(labels, np.concatenate(predicted))
    for rule, predicted in ceiling.items():
        results[f"ceiling_{rule}"] = point_metrics(labels, np.concatenate(predicted))
    return results


def best_threshold_point(labels: list[np.ndarray], scores: list[np.ndarray]) -> dict:
    """The point of the pooled PR curve, at thresholds 0.30, 0.35 ... 0.90, with the best F1."""
    from model.evaluation import pr_curve

    curve = pr_curve(np.concatenate(labels), np.concatenate(scores), np.round(np.arange(0.3, 0.91, 0.05), 2))
    return max(curve, key=lambda point: point["f1"])


def calibrate_threshold(bundle: ModelBundle, val: list[Sample]) -> tuple[float, dict]:
    """The threshold in [0.3, 0.9] with the best pooled validation F1 for the bundle's own rule."""
    from model.inference import score_points

    labels, scores = [], []
    for sample in val:
        prob, cell_feats = predict_cells(bundle, sample.prepared)
        labels.append(sample.labels)
        scores.append(score_points(bundle, sample.prepared, prob, cell_feats))
    best = best_threshold_point(labels, scores)
    return best["threshold"], best


def calibrate_and_validate(bundle: ModelBundle, val: list[Sample]) -> tuple[float, dict]:
    """Sets the bundle's threshold from the validation scans and records the calibration and the
    validation figures of every rule in its metadata; returns (threshold, best point)."""
    threshold, best = calibrate_threshold(bundle, val)
    bundle.pipeline = bundle.pipeline.model_copy(update={"threshold": threshold})
    bundle.metadata["threshold_calibration"] = best
    bundle.metadata["validation"] = evaluate_bundle(bundle, val)
    return threshold, best


def with_training_band(pipeline: PipelineConfig, train_paths: list[Path]) -> PipelineConfig:
    """`pipeline` judging the elevations its network has seen: those it judged before (a model
    being fine-tuned) and every training scan's (model/elevation_band.py)."""
    extent = scans_extent((load_labelled(path)[0] for path in train_paths), pole_snap_deg=180.0 / pipeline.height)
    return pipeline.model_copy(update={"elevation_band_deg": union(pipeline.elevation_band_deg, extent)})


def fit(train_paths: list[Path], val_paths: list[Path], refine_paths: list[Path], pipeline: PipelineConfig,
        network: VirtualPointNet, config: TrainConfig, checkpoint: Path, name: str,
        log: Callable[[str], None] = print, cache: MapCache | None = None, progress: Progress | None = None,
        record: Callable[[dict], None] | None = None, vote_paths: list[Path] | None = None) -> ModelBundle:
    """The whole recipe: prepare scans, train the network, then the refinement head, then validate.

    With a `cache`, training scans are prepared into it (once: a later run on the same files and
    settings prepares nothing) and loaded one per step, so the training set need not fit in memory;
    validation and refinement scans go through it too. Without one, training scans are kept in
    memory as NetworkSamples."""
    started = time.perf_counter()
    earlier_seconds = checkpoint_seconds(checkpoint)   # a resumed run: the time of the runs before it
    levels = network.config.path_levels
    pipeline.check_grid(levels[-1])
    pipeline = with_training_band(pipeline, train_paths)
    log(f"elevations judged: {pipeline.elevation_band_deg[0]:+.2f}..{pipeline.elevation_band_deg[1]:+.2f} degrees "
        "(the training scans' extent)" if pipeline.elevation_band_deg else "elevations judged: all")
    loader = SampleLoader(pipeline, levels, cache)
    total = len(train_paths) + len(val_paths)
    if progress is not None:
        progress.start("preparing", total, every=max(1, total // 10))
    else:
        log("preparing scans")
    if cache is not None:
        train = CachedScans(train_paths, pipeline, levels, cache)
        loader.pin(list(val_paths) + list(refine_paths))
        cache.trim()
        for i in range(len(train)):
            train.ensure(i)
            if progress is not None:
                progress.update(i + 1)
    else:
        train = []
        for i, path in enumerate(train_paths):
            train.append(network_sample(prepare_sample(path, pipeline, levels)))
            if progress is not None:
                progress.update(i + 1)
    val = []
    for i, path in enumerate(val_paths):
        val.append(loader.load(path))
        if progress is not None:
            progress.update(len(train_paths) + i + 1)
    if progress is not None:
        progress.finish()
    if cache is not None:
        fresh = train.prepared + loader.prepared
        log(f"{len(train)} training and {len(val)} validation scans ready in {time.perf_counter() - started:.0f} s "
            f"({fresh} prepared, {total - fresh} from the map cache {cache.directory})")
    else:
        log(f"{len(train)} training and {len(val)} validation scans prepared in {time.perf_counter() - started:.0f} s")
    history = train_network(network, train, val, pipeline, config, checkpoint, log, progress, record)
    del train
    log("training the refinement head")
    head = train_refinement(network, refine_paths, pipeline, config, log, loader, progress, record)
    bundle = ModelBundle(name, pipeline.model_copy(update={"unprojection": "refined"}), network, head).eval()
    bundle.metadata = {"train_scans": [p.stem for p in train_paths], "val_scans": [p.stem for p in val_paths],
                       "refine_scans": [p.stem for p in refine_paths], "steps": config.last_step,
                       "history": history, "train_config": config.model_dump()}
    if vote_paths:
        from model.vote_training import train_vote   # it builds on this module

        log("training the neighbourhood vote")
        bundle.vote = train_vote(bundle, vote_paths, config.vote_steps, seed=config.seed, loader=loader,
                                 log=log, progress=progress)
        bundle.pipeline = bundle.pipeline.model_copy(update={"unprojection": "voted"})
        bundle.metadata["vote_scans"] = [p.stem for p in vote_paths]
    if val:
        threshold, best = calibrate_and_validate(bundle, val)
        log(f"threshold {threshold:.2f} (validation F1 {best['f1']:.4f})")
        figures = {rule: {k: round(m[k], 4) for k in ("precision", "recall", "f1")}
                   for rule, m in bundle.metadata["validation"].items()}
        if record is not None:
            record({"validation": figures, "threshold": threshold})
            log("validation F1: " + ", ".join(f"{rule} {m['f1']:.3f}" for rule, m in figures.items()))
        else:
            log(json.dumps(figures))
    bundle.metadata["seconds"] = earlier_seconds + time.perf_counter() - started
    return bundle
