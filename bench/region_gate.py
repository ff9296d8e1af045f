"""The region gate (model/ghost_regions.py) measured: chosen on validation, scored on held-out sets.

    .venv/bin/python -m bench.region_gate model/weights/default.pt \\
        --val data/val data/rr_val data/val_wide data/rr_val_wide data/rooms_val \\
        --limit data/bare_val data/bare_val_narrow data/high_val data/high_val_narrow data/high_val2 data/high_val2_narrow \\
        --set data/test data/fresh_free ... --cache runs/ensemble --json docs/results/region_gate_v37.json

The sets are 3DRN .npy scans (`vpr synth`), their points read as saved, the sensor at the origin.
Every scan is scored once by the model (cached as bench.ensemble caches it, the gate not applied:
the file's raw scores); then for each
threshold its flagged points are linked into regions once, and each gate is applied to them. Per
gate the threshold is chosen by the validation limit rule (model/threshold_rule.py: best pooled
validation F1 with every --limit scan within 0.2 %). Among the gates whose validation F1 there is
within F1_TIE of the best, the one whose worst --limit scan loses least is chosen (then the higher
F1, then a gate in square degrees, whose meaning does not change with the scanner's step, then the
first in GATES): F1 differences of a few 1e-4 are noise, and the gate is there for the
reflector-free scans. The held-out sets are scored at each gate's own threshold: pooled P / R / F1
and, for their reflector-free scans, the ones over 0.2 %.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from bench.ensemble import cached_scores
from cli.evaluate_command import scan_files
from cli.inputs import scan_names
from model.evaluation import metrics_from_counts, point_metrics
from model.config import RegionGate
from model.ghost_regions import angular_step_deg, kept_as_ghosts, region_sizes
from model.threshold_rule import DEFAULT_MAX_REMOVED_PERCENT, choose

F1_TIE = 0.0005
THRESHOLDS = (0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50, 0.55)
# The family measured in docs/RESULTS.md ("The region gate"): sizes in returns and in square degrees.
GATES = ([None] + [RegionGate(min_size=m, near_steps=near, unit="points") for m in (100, 300, 1000)
                   for near in (10, 30, 100, None)]
         + [RegionGate(min_size=a, near_steps=near, unit="deg2") for a in (10, 20, 30, 50) for near in (30, 100, None)])


def gate_name(gate: RegionGate | None) -> str:
    if gate is None:
        return "none"
    unit = "" if gate.unit == "points" else "deg2"
    return f"{gate.min_size:g}{unit}/" + ("scan" if gate.near_steps is None else f"{gate.near_steps:g}")


def removed_masks(points: np.ndarray, scores: np.ndarray, thresholds) -> dict:
    """{(gate name, threshold): removed mask} for every gate and threshold."""
    step = angular_step_deg(points)
    out = {}
    for t in thresholds:
        flag = scores >= t
        where = np.flatnonzero(flag)
        flagged = np.asarray(points[where, :3], dtype=np.float64)
        sizes = region_sizes(flagged, step)
        for gate in GATES:
            if gate is None:
                out[("none", t)] = flag
                continue
            mask = np.zeros_like(flag)
            mask[where[kept_as_ghosts(flagged, sizes, gate, step)]] = True
            out[(gate_name(gate), t)] = mask
    return out


def mean_scores(models: list[Path], directory: Path, cache: Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Labels and scores of every scan of a set (bench.ensemble's cache); with several models, the
    mean of their scores (heads judging together)."""
    runs = [cached_scores(m, directory.name, [directory], cache) for m in models]
    labels = runs[0][0]
    return labels, [np.mean([run[1][i] for run in runs], axis=0) for i in range(len(labels))]


def set_counts(models: list[Path], directory: Path, cache: Path, masks) -> dict:
    """{key: {"tp", "fp", "fn", "points", "free": {scan: removed %}}} of one set, for every key of
    `masks(points, scores)` ({key: removed mask})."""
    files = scan_files([directory])
    labels, scores = mean_scores(models, directory, cache)
    counts: dict = {}
    for path, name, lab, sc in zip(files, scan_names(files), labels, scores):
        points = np.load(path, mmap_mode="r")
        for key, mask in masks(points, sc).items():
            scan = point_metrics(lab, mask)
            c = counts.setdefault(key, {"tp": 0, "fp": 0, "fn": 0, "points": 0, "free": {}})
            for k in ("tp", "fp", "fn", "points"):
                c[k] += scan[k]
            if not lab.any():
                c["free"][name] = 100.0 * float(mask.mean())
        print(f"  {directory.name}/{name}", flush=True)
    return counts


def metrics(c: dict) -> dict:
    """Pooled precision, recall and F1 of summed counts."""
    m = metrics_from_counts(c["tp"], c["fp"], c["fn"], c["points"])
    return {k: m[k] for k in ("precision", "recall", "f1")}


def held_out_figures(c: dict) -> dict:
    """A held-out set's pooled figures and its reflector-free scans over the limit, from its counts."""
    over = {s: round(p, 3) for s, p in c["free"].items() if p > DEFAULT_MAX_REMOVED_PERCENT}
    return {**metrics(c), "tp": c["tp"], "fp": c["fp"], "fn": c["fn"], "free_scans": len(c["free"]),
            "free_over_limit": over}


def held_out(models: list[Path], sets: list[Path], cache: Path, masks, allowed: dict, level: str) -> dict:
    """{set: {choice: figures}}: each held-out set scored at every allowed choice's own level
    (`allowed`: choice -> its rule-chosen row, whose "threshold" is the level, named `level`)."""
    held = {}
    for d in sets:
        counts = set_counts(models, d, cache, masks)
        held[d.name] = {}
        for choice, row in allowed.items():
            m = held[d.name][str(choice)] = {level: row["threshold"], **held_out_figures(counts[(choice, row["threshold"])])}
            print(f"{d.name:>18} {choice!s:>9} {level} {row['threshold']:.2f}: F1 {m['f1']:.4f} P {m['precision']:.4f} "
                  f"over {len(m['free_over_limit'])}/{m['free_scans']} {m['free_over_limit']}", flush=True)
    return held


def pooled(sets: list[dict], key) -> dict:
    total = {"tp": 0, "fp": 0, "fn": 0, "points": 0, "free": {}}
    for s in sets:
        for k in ("tp", "fp", "fn", "points"):
            total[k] += s[key][k]
        total["free"].update(s[key]["free"])
    return total


def choose_gate(allowed: dict[str, dict]) -> str:
    """The gate of least worst limit-scan loss among those within F1_TIE of the best validation F1
    (`allowed`: gate name -> its rule-chosen row, in GATES order)."""
    best_f1 = max(row["f1"] for row in allowed.values())
    near_best = [name for name, row in allowed.items() if row["f1"] >= best_f1 - F1_TIE]
    return min(near_best, key=lambda name: (allowed[name]["worst_free_removed_percent"], -allowed[name]["f1"],
                                            "deg2" not in name, near_best.index(name)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, nargs="+", help="a model file; several: their scores' mean")
    parser.add_argument("--val", type=Path, nargs="+", required=True)
    parser.add_argument("--limit", type=Path, nargs="+", required=True)
    parser.add_argument("--set", type=Path, nargs="*", default=[])
    parser.add_argument("--cache", type=Path, default=Path("runs/ensemble"))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    def masks(points, scores):
        return removed_masks(points, scores, THRESHOLDS)

    val = [set_counts(args.model, d, args.cache, masks) for d in args.val]
    limit = [set_counts(args.model, d, args.cache, masks) for d in args.limit]
    choices = {}
    for gate in GATES:
        name = gate_name(gate)
        rows = []
        for t in THRESHOLDS:
            v, free = pooled(val, (name, t)), pooled(limit, (name, t))["free"]
            rows.append({"threshold": t, "worst_free_removed_percent": max(free.values(), default=0.0), **metrics(v)})
        chosen = choose(rows, DEFAULT_MAX_REMOVED_PERCENT)
        choices[name] = {"rows": rows, "chosen": chosen}
        pick = "refused" if chosen is None else f"{chosen['threshold']:.2f}: val F1 {chosen['f1']:.4f} (P {chosen['precision']:.4f})"
        print(f"gate {name:>9}: {pick}", flush=True)
    allowed = {k: v["chosen"] for k, v in choices.items() if v["chosen"] is not None}
    best = choose_gate(allowed)
    print(f"chosen gate: {best} at {allowed[best]['threshold']:.2f}")
    held = held_out(args.model, args.set, args.cache, masks, allowed, "threshold")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"model": [str(m) for m in args.model], "thresholds": THRESHOLDS,
                                         "gates": {k: v for k, v in choices.items()}, "chosen_gate": best,
                                         "held_out": held}, indent=1))


if __name__ == "__main__":
    main()
