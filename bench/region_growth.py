"""The region gate with a core margin (model/ghost_regions.py) measured: chosen on validation,
scored on held-out sets.

    .venv/bin/python -m bench.region_growth model/weights/default.pt \\
        --val data/val data/rr_val data/val_wide data/rr_val_wide data/rooms_val \\
        --limit data/bare_val data/bare_val_narrow data/high_val data/high_val_narrow data/high_val2 data/high_val2_narrow \\
        --set data/test ... --cache runs/ensemble --json docs/results/region_growth_v43.json

The gate is the model file's own (its size test and scope; a core margin it has is set aside, so
v43's file and v44's, the same weights, give the same figures); what varies is where its test is made
and how far its regions reach: the size test on the points at a core level (--cores), and the
regions of the points down to core - drop (--drops; 0: the gate as it is, at the core level)
removed where they hold the cores the test lets go. Per drop the core level is chosen by the
validation limit rule (model/threshold_rule.py: best pooled validation F1 with every --limit scan
within 0.2 %); among the drops whose validation F1 there is within bench.region_gate.F1_TIE of the
best, the one whose worst --limit scan loses least (then the higher F1, then the smaller drop).
As shipped, a drop d at core level c is the threshold c - d with RegionGate.core_margin d.
Several model files: their scores' mean is gated (heads judging together). Scores come from
bench.ensemble's cache, ungated. --lowest-threshold leaves out the pairs whose threshold c - d
lies below it (a wide family's low corners: every point of a scan linked, for thresholds no rule
takes). Scored on held-out sets at every drop's choice; to score only the chosen pair, run again
with that --cores and --drops (the masks of a pair do not depend on the family).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from bench.region_gate import F1_TIE, held_out, metrics, pooled, set_counts
from model.checkpoint import load_bundle
from model.config import RegionGate
from model.ghost_regions import Linked, angular_step_deg, gated_linked, grown_linked, linked
from model.threshold_rule import DEFAULT_MAX_REMOVED_PERCENT, choose

CORES = (0.30, 0.35, 0.40, 0.45, 0.50, 0.55)
DROPS = (0.0, 0.05, 0.10, 0.15, 0.20)


def in_family(core: float, drop: float, lowest: float) -> bool:
    """Whether the pair's threshold core - drop is at `lowest` or above."""
    return round(core - drop, 3) >= lowest


def grown_masks(points: np.ndarray, scores: np.ndarray, gate: RegionGate, cores, drops, lowest: float = 0.0) -> dict:
    """{(drop, core): removed mask}: the gate's test at the core level, grown down by the drop,
    for the pairs whose threshold is at `lowest` or above (in_family).
    What model.ghost_regions.gated and grown give, with each level's points linked once: pairs
    (core, drop) that share a level c - d, or a core that is another pair's lower level, share it."""
    step = angular_step_deg(points)
    cache: dict[float, Linked] = {}

    def regions_at(level: float) -> Linked:
        if level not in cache:
            cache[level] = linked(points, scores >= level, step)
        return cache[level]

    out = {}
    for core in cores:
        if not any(in_family(core, drop, lowest) for drop in drops):
            continue
        seeds = gated_linked(regions_at(core), len(scores), gate, step)
        for drop in drops:
            if not in_family(core, drop, lowest):
                continue
            if drop == 0 or not seeds.any():     # nothing to grow from: no level below to link
                out[(drop, core)] = seeds
            else:
                out[(drop, core)] = grown_linked(regions_at(round(core - drop, 3)), seeds)
    return out


def choose_drop(allowed: dict[float, dict]) -> float:
    """The drop of least worst limit-scan loss among those within F1_TIE of the best validation F1
    (`allowed`: drop -> its rule-chosen row)."""
    best_f1 = max(row["f1"] for row in allowed.values())
    near_best = [drop for drop, row in allowed.items() if row["f1"] >= best_f1 - F1_TIE]
    return min(near_best, key=lambda drop: (allowed[drop]["worst_free_removed_percent"], -allowed[drop]["f1"], drop))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, nargs="+", help="a model file with a region gate; several: their "
                                                            "scores' mean, the first one's gate")
    parser.add_argument("--val", type=Path, nargs="+", required=True)
    parser.add_argument("--limit", type=Path, nargs="+", required=True)
    parser.add_argument("--set", type=Path, nargs="*", default=[])
    parser.add_argument("--cores", type=float, nargs="+", default=list(CORES))
    parser.add_argument("--drops", type=float, nargs="+", default=list(DROPS))
    parser.add_argument("--lowest-threshold", type=float, default=0.0,
                        help="leave out the pairs whose threshold core - drop is below this")
    parser.add_argument("--cache", type=Path, default=Path("runs/ensemble"))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    gate = load_bundle(args.model[0]).pipeline.region_gate
    if gate is None:
        raise SystemExit(f"error: {args.model[0]} has no region gate (scripts/set_region_gate.py gives it one)")
    gate = gate.model_copy(update={"core_margin": None})

    def masks(points, scores):
        return grown_masks(points, scores, gate, args.cores, args.drops, args.lowest_threshold)

    val = [set_counts(args.model, d, args.cache, masks) for d in args.val]
    limit = [set_counts(args.model, d, args.cache, masks) for d in args.limit]
    choices = {}
    for drop in args.drops:
        rows = []
        for core in (c for c in args.cores if in_family(c, drop, args.lowest_threshold)):
            v, free = pooled(val, (drop, core)), pooled(limit, (drop, core))["free"]
            rows.append({"threshold": core, "worst_free_removed_percent": max(free.values(), default=0.0), **metrics(v)})
        chosen = choose(rows, DEFAULT_MAX_REMOVED_PERCENT)
        choices[drop] = {"rows": rows, "chosen": chosen}
        pick = "refused" if chosen is None else (f"core {chosen['threshold']:.2f}: val F1 {chosen['f1']:.4f} "
                                                 f"(P {chosen['precision']:.4f}, R {chosen['recall']:.4f})")
        print(f"drop {drop:.2f}: {pick}", flush=True)
    allowed = {k: v["chosen"] for k, v in choices.items() if v["chosen"] is not None}
    best = choose_drop(allowed)
    core = allowed[best]["threshold"]
    print(f"chosen: core {core:.2f}, drop {best:.2f}: threshold {core - best:.2f} with core margin {best:.2f}")
    held = held_out(args.model, args.set, args.cache, masks, allowed, "core")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"model": [str(m) for m in args.model], "gate": gate.model_dump(),
                                         "cores": args.cores, "drops": args.drops,
                                         "lowest_threshold": args.lowest_threshold,
                                         "choices": {f"{k:.2f}": v for k, v in choices.items()},
                                         "chosen": {"drop": best, "core": core}, "held_out": held}, indent=1))


if __name__ == "__main__":
    main()
