"""The mean of several snapshots' weights: one network from the late steps of a training run.

Snapshots of one run 100 steps apart swing between clean and 1-10 % removed on reflector-free
scans, and by 0.02-0.14 in validation F1 (docs/RESULTS.md, "A wider network"). Averaging the
weights of neighbouring snapshots (stochastic weight averaging) smooths that noise out. The
network has LayerNorm only, no running statistics, so the mean needs no recalibration pass.
"""
from __future__ import annotations

from collections.abc import Sequence

import torch


def mean_weights(state_dicts: Sequence[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """The element-wise mean of state dicts with the same keys and shapes (float tensors; a
    network with integer buffers has no meaningful mean and is refused)."""
    if not state_dicts:
        raise ValueError("mean_weights needs at least one state dict")
    keys = list(state_dicts[0])
    for other in state_dicts[1:]:
        if list(other) != keys:
            raise ValueError("the snapshots are not of one network: their keys differ")
    averaged = {}
    for key in keys:
        tensors = [sd[key] for sd in state_dicts]
        if not tensors[0].is_floating_point():
            raise ValueError(f"{key} is not a float tensor ({tensors[0].dtype}): it cannot be averaged")
        if any(t.shape != tensors[0].shape for t in tensors):
            raise ValueError(f"{key} differs in shape between the snapshots")
        # Summed in float64 so the mean of identical weights is exactly those weights.
        total = torch.stack([t.double() for t in tensors]).sum(dim=0)
        averaged[key] = (total / len(tensors)).to(tensors[0].dtype)
    return averaged
