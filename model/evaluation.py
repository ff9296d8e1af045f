"""Point-level evaluation: precision, recall, F1 (virtual = positive), the share of real points
removed, and precision-recall curves over thresholds (the paper's Fig. 5)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def point_metrics(labels: np.ndarray, predicted: np.ndarray) -> dict:
    """Counts and rates of one prediction; a scan with no virtual point has recall 1 by convention
    and precision 1 when nothing was removed."""
    labels, predicted = labels.astype(bool), predicted.astype(bool)
    tp = int((labels & predicted).sum())
    fp = int((~labels & predicted).sum())
    fn = int((labels & ~predicted).sum())
    return metrics_from_counts(tp, fp, fn, int(labels.size))


def metrics_from_counts(tp: int, fp: int, fn: int, points: int) -> dict:
    """`point_metrics` from its counts (e.g. summed over several scans)."""
    precision = tp / (tp + fp) if tp + fp else (1.0 if fn == 0 else 0.0)
    recall = tp / (tp + fn) if tp + fn else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    real = points - tp - fn
    return {"points": points, "virtual": tp + fn, "removed": tp + fp,
            "precision": precision, "recall": recall, "f1": f1, "tp": tp, "fp": fp, "fn": fn,
            "real_removed_share": fp / real if real else 0.0}


def pr_curve(labels: np.ndarray, scores: np.ndarray, thresholds: np.ndarray | None = None) -> list[dict]:
    """Precision and recall at each threshold (score >= t is virtual), from one sort of the scores."""
    thresholds = np.linspace(0.05, 0.95, 19) if thresholds is None else np.asarray(thresholds)
    labels = labels.astype(bool)
    order = np.argsort(-scores, kind="stable")
    sorted_scores, sorted_labels = scores[order], labels[order]
    tp_cum = np.concatenate([[0], np.cumsum(sorted_labels)])
    positives = int(labels.sum())
    curve = []
    for t in thresholds:
        removed = int(np.searchsorted(-sorted_scores, -t, side="right"))
        tp = int(tp_cum[removed])
        precision = tp / removed if removed else 1.0
        recall = tp / positives if positives else 1.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        curve.append({"threshold": float(t), "precision": precision, "recall": recall, "f1": f1})
    return curve


def bootstrap_f1_difference(counts_a: np.ndarray, counts_b: np.ndarray, draws: int = 2000,
                            seed: int = 0, level: float = 0.95) -> tuple[float, float, float]:
    """Pooled F1 of A minus that of B, and a paired bootstrap interval over scans.

    `counts_*` are (scans, 3) arrays of tp, fp, fn per test scan, in the same scan order. Scans are
    resampled with replacement, the same draw for both, so the interval says how much of a gap
    the choice of test scans alone could make (not how much another training seed would).
    """
    counts_a, counts_b = np.asarray(counts_a, dtype=np.float64), np.asarray(counts_b, dtype=np.float64)
    if counts_a.shape != counts_b.shape or counts_a.ndim != 2 or counts_a.shape[1] != 3:
        raise ValueError("counts must be two (scans, 3) arrays of tp, fp, fn of the same scans")

    def pooled_f1(sums: np.ndarray) -> np.ndarray:
        tp, fp, fn = sums[..., 0], sums[..., 1], sums[..., 2]
        denominator = 2 * tp + fp + fn
        return np.divide(2 * tp, denominator, out=np.ones_like(tp), where=denominator > 0)

    difference = float(pooled_f1(counts_a.sum(0)) - pooled_f1(counts_b.sum(0)))
    draw = np.random.default_rng(seed).integers(0, len(counts_a), size=(draws, len(counts_a)))
    gaps = pooled_f1(counts_a[draw].sum(1)) - pooled_f1(counts_b[draw].sum(1))
    tail = (1.0 - level) / 2 * 100
    low, high = np.percentile(gaps, [tail, 100 - tail])
    return difference, float(low), float(high)


def plot_pr_curves(curves: dict[str, list[dict]], path: Path, title: str = "Virtual point removal") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4.5), dpi=120)
    for name, curve in curves.items():
        ax.plot([p["recall"] for p in curve], [p["precision"] for p in curve], marker=".", label=name)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
