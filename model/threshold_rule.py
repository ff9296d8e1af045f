"""The validation limit rule for a threshold: the best pooled F1 of the validation scans among the
thresholds at which no reflector-free validation scan loses more than a limit of its points.

Shared by scripts/select_threshold.py (one model) and bench/ensemble.py (models judging
together), so that a combination is held to the rule a single model ships by. A scan's limit is
its own, not its group's pooled share, because a firm sees one scan at a time.
"""
from __future__ import annotations

import numpy as np

from model.evaluation import point_metrics

DEFAULT_THRESHOLDS = (0.30, 0.35, 0.40, 0.45, 0.50, 0.55)
# The reflector-free target of the issue: "reflector-free scans lose <= 0.2 % of their points".
DEFAULT_MAX_REMOVED_PERCENT = 0.2


def threshold_rows(val: list[tuple[np.ndarray, np.ndarray]], free: list[np.ndarray],
                   thresholds) -> list[dict]:
    """Per threshold: the pooled metrics of the `val` (labels, scores) scans and the worst share,
    in per cent, of a reflector-free scan's points (`free`: each scan's scores) at or above it."""
    labels = np.concatenate([l for l, _ in val]).astype(bool)
    scores = np.concatenate([s for _, s in val])
    rows = []
    for t in thresholds:
        worst = max((float(np.mean(s >= t)) * 100 for s in free), default=0.0)
        rows.append({"threshold": float(t), "worst_free_removed_percent": worst,
                     **point_metrics(labels, scores >= t)})
    return rows


def choose(rows: list[dict], max_removed: float) -> dict | None:
    """The row of best F1 among those within the limit, the lower threshold on a tie; None where
    no threshold keeps every reflector-free scan within it."""
    allowed = [r for r in rows if r["worst_free_removed_percent"] <= max_removed]
    if not allowed:
        return None
    return max(allowed, key=lambda r: (r["f1"], -r["threshold"]))
