"""Training the neighbourhood vote (model/vote.py) of a bundle whose network and head are trained.

The vote learns how the head's scores around a point relate to its label, so it must see the
head's scores as they are on scans the head never saw: on the head's own training scans they are
better than anywhere else, and a vote trained there learns to trust them too much. Its scans are
therefore a set of their own (docs/MODEL_CARD.md: data/stack, rr_stack, base_stack).
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import torch

from model.checkpoint import ModelBundle
from model.inference import predict_cells, refined_sorted_scores
from model.intensity import sorted_rank
from model.progress import Progress
from model.training import (Sample, SampleLoader, balanced_draw, best_threshold_point, fit_head,
                            load_labelled_intensity, rows_of_scans)
from model.vote import IntensityTables, VoteHead, VoxelTables, gated, vote_features

VOTE_POINTS_PER_SCAN = 40000
VOTE_STEPS = 4000
VOTE_HIDDEN = 32
VOTE_LR = 3e-3


def vote_data(bundle: ModelBundle, paths: list[Path], points_per_scan: int, rng: np.random.Generator,
              loader: SampleLoader | None = None, progress: Progress | None = None,
              intensity: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """Vote features and (label, weight) rows of up to `points_per_scan` gated points a scan (drawn
    as the head's are, model.training.balanced_draw), from the bundle's refined scores. With
    `intensity` the intensity vote's columns too, and a scan without usable intensity gives no rows."""
    def draw(sample: Sample, path: Path) -> tuple[np.ndarray, np.ndarray]:
        prepared = sample.prepared
        rank = sorted_rank(prepared, load_labelled_intensity(path)) if intensity else None
        if intensity and rank is None:
            return np.zeros((0, 0), np.float32), np.zeros((0, 2))     # rows_of_scans skips it
        brightness = None if rank is None else IntensityTables.of(prepared, rank)
        prob, cell_feats = predict_cells(bundle, prepared)
        # The scores the vote will re-judge: the intensity head's where the bundle has one.
        scores = refined_sorted_scores(bundle, prepared, prob, cell_feats, brightness)
        point_labels = sample.labels[prepared.layer_map.order]
        chosen, weight = balanced_draw(point_labels, gated(scores), points_per_scan, rng)
        tables = VoxelTables(prepared.points, scores, rank=rank)
        feats = vote_features(tables, chosen, scores, brightness)
        return feats, np.stack([point_labels[chosen], weight], axis=1)

    return rows_of_scans(paths, draw, loader or SampleLoader(bundle.pipeline, bundle.network.config.path_levels, None),
                         progress, "vote maps")


def train_vote(bundle: ModelBundle, paths: list[Path], steps: int = VOTE_STEPS, hidden: int = VOTE_HIDDEN,
               seed: int = 0, points_per_scan: int = VOTE_POINTS_PER_SCAN, loader: SampleLoader | None = None,
               log: Callable[[str], None] = print, progress: Progress | None = None,
               intensity: bool = False) -> VoteHead:
    """A vote head for `bundle` (which needs its refinement head) trained on the labelled `paths`;
    with `intensity` an intensity vote, trained on those of the scans that carry intensity."""
    if bundle.refinement is None:
        raise ValueError(f"model {bundle.name!r} has no refinement head: the vote re-judges the head's scores")
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    feats, target = vote_data(bundle.eval(), paths, points_per_scan, rng, loader, progress, intensity)
    if len(feats) == 0:
        raise ValueError("none of the vote's scans has usable intensity (a field of its own, or "
                         "NAME.intensity.npy beside an .npy)")
    return fit_head(feats, target, hidden, steps, rng, lr=VOTE_LR, log=log, progress=progress,
                    head=VoteHead(feats.shape[1], hidden), stage="vote")


def calibrate_intensity_vote(bundle: ModelBundle, val: list[tuple[Sample, np.ndarray | None]]) -> dict:
    """Shifts the intensity vote's output so that the model's one threshold is where it scores
    best on the validation scans that have intensity ((sample, intensity) pairs): a model has one
    threshold for every scan, with or without intensity, and the two votes' best thresholds need
    not agree. Returns what was found (also in metadata["vote_intensity"]["calibration"])."""
    from model.inference import score_points

    labels, scores = [], []
    for sample, intensity in val:
        rank = sorted_rank(sample.prepared, intensity)
        if rank is None:
            continue
        prob, cell_feats = predict_cells(bundle, sample.prepared)
        labels.append(sample.labels)
        scores.append(score_points(bundle, sample.prepared, prob, cell_feats, "voted", rank))
    if not labels:
        raise ValueError("no validation scan has usable intensity")
    best = best_threshold_point(labels, scores)
    target = bundle.pipeline.threshold
    shift = float(np.log(target / (1 - target)) - np.log(best["threshold"] / (1 - best["threshold"])))
    with torch.no_grad():
        bundle.vote_intensity.mlp[-1].bias += shift
    calibration = {"best_threshold": best["threshold"], "best": best, "logit_shift": shift,
                   "threshold": target, "scans": len(labels)}
    bundle.metadata.setdefault("vote_intensity", {})["calibration"] = calibration
    return calibration
