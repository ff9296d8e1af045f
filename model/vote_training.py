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
from model.progress import Progress
from model.training import Sample, SampleLoader, balanced_draw, fit_head, rows_of_scans
from model.vote import VoteHead, VoxelTables, gated

VOTE_POINTS_PER_SCAN = 40000
VOTE_STEPS = 4000
VOTE_HIDDEN = 32
VOTE_LR = 3e-3


def vote_data(bundle: ModelBundle, paths: list[Path], points_per_scan: int, rng: np.random.Generator,
              loader: SampleLoader | None = None,
              progress: Progress | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Vote features and (label, weight) rows of up to `points_per_scan` gated points a scan (drawn
    as the head's are, model.training.balanced_draw), from the bundle's refined scores."""
    def draw(sample: Sample) -> tuple[np.ndarray, np.ndarray]:
        prob, cell_feats = predict_cells(bundle, sample.prepared)
        scores = refined_sorted_scores(bundle, sample.prepared, prob, cell_feats)
        point_labels = sample.labels[sample.prepared.layer_map.order]
        chosen, weight = balanced_draw(point_labels, gated(scores), points_per_scan, rng)
        feats = VoxelTables(sample.prepared.points, scores).features(chosen, scores)
        return feats, np.stack([point_labels[chosen], weight], axis=1)

    return rows_of_scans(paths, draw, loader or SampleLoader(bundle.pipeline, bundle.network.config.path_levels, None),
                         progress, "vote maps")


def train_vote(bundle: ModelBundle, paths: list[Path], steps: int = VOTE_STEPS, hidden: int = VOTE_HIDDEN,
               seed: int = 0, points_per_scan: int = VOTE_POINTS_PER_SCAN, loader: SampleLoader | None = None,
               log: Callable[[str], None] = print, progress: Progress | None = None) -> VoteHead:
    """A vote head for `bundle` (which needs its refinement head) trained on the labelled `paths`."""
    if bundle.refinement is None:
        raise ValueError(f"model {bundle.name!r} has no refinement head: the vote re-judges the head's scores")
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    feats, target = vote_data(bundle.eval(), paths, points_per_scan, rng, loader, progress)
    return fit_head(feats, target, hidden, steps, rng, lr=VOTE_LR, log=log, progress=progress,
                    head=VoteHead(feats.shape[1], hidden), stage="vote")
