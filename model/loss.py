"""Eq. 6: binary cross-entropy over the valid (layer, pixel) cells only."""
from __future__ import annotations

import torch
import torch.nn.functional as F


def masked_bce(logits: torch.Tensor, labels: torch.Tensor, valid: torch.Tensor,
               pos_weight: float | None = None) -> torch.Tensor:
    """Mean BCE over the cells where `valid` is true.

    `pos_weight` multiplies the loss of virtual (positive) cells: ghosts are a few per cent of the
    cells of a scan, and a weight near (real cells / virtual cells) keeps the network from settling
    on "everything is real". None keeps the paper's unweighted Eq. 6.
    """
    mask = valid.bool()
    if not mask.any():
        return logits.sum() * 0.0
    weight = None if pos_weight is None else torch.tensor(pos_weight, dtype=logits.dtype)
    return F.binary_cross_entropy_with_logits(logits[mask], labels[mask].to(logits.dtype), pos_weight=weight)
