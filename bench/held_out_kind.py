"""Generalization to a kind of scene the network never saw: train without one kind, test on it.

    .venv/bin/python -m bench.held_out_kind --kind office --train data/train --test data/test \
        --steps 1500 --seeds 0,1 --reference runs/ablations.json --json docs/results/held_out_office.json

Every other setting is the ablations' reference variant (bench/ablations.py, "ray-path-aware
(ours)"), so the reference JSON of that runner, trained on every kind with the same steps and
seeds, gives the figure to compare: the same test scans of the held-out kind, seen against
unseen. The test set's other kinds are reported too (they were in training for both).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from bench.ablations import REFERENCE, VARIANTS, pooled_over_seeds, run_variant
from cli.inputs import labelled_files
from model.clean import set_cpu_threads
from model.evaluation import bootstrap_f1_difference, metrics_from_counts
from model.synth.writer import scan_kind


def counts_of(runs: list[dict], keep, test_names: list[str]) -> np.ndarray:
    """(scans, 3) tp, fp, fn of the scans `keep(name)` selects, summed over the runs (seeds). Runs
    written before the runner kept scan names hold them in `test_names`' (sorted) order."""
    names = runs[0].get("scans", test_names)
    if len(names) != len(runs[0]["nearest_sampled"]["per_scan"]):
        raise SystemExit("the reference runs were tested on other scans than --test")
    _, total = pooled_over_seeds(runs, "nearest_sampled")
    return total[[i for i, name in enumerate(names) if keep(name)]]


def f1(counts: np.ndarray) -> float:
    return metrics_from_counts(*(int(c) for c in counts.sum(0)), 0)["f1"]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--kind", required=True, help="the scene kind left out of training")
    parser.add_argument("--train", type=Path, default=Path("data/train"))
    parser.add_argument("--test", type=Path, default=Path("data/test"))
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--layers", default="geometric", choices=["geometric", "uniform"])
    parser.add_argument("--reference", type=Path, help="bench.ablations JSON with the reference variant")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    set_cpu_threads()
    train = [p for p in labelled_files([args.train]) if scan_kind(p.name) != args.kind]
    test = labelled_files([args.test])
    if not any(scan_kind(p.name) == args.kind for p in test):
        parser.error(f"no test scan of kind {args.kind!r} in {args.test}")
    runs = []
    for seed in (int(s) for s in args.seeds.split(",")):
        print(f"== without {args.kind}, seed {seed}: {len(train)} training scans", file=sys.stderr, flush=True)
        runs.append(run_variant(f"{REFERENCE} without {args.kind}", *VARIANTS[REFERENCE], seed, train, test,
                                args.steps, args.layers, lambda m: print(m, file=sys.stderr, flush=True)))
        if args.json:
            args.json.write_text(json.dumps({"kind": args.kind, "steps": args.steps, "seeds": args.seeds,
                                             "train": [p.stem for p in train], "runs": runs}, indent=1))

    held_out = lambda name: scan_kind(name) == args.kind   # noqa: E731
    others = lambda name: scan_kind(name) != args.kind     # noqa: E731
    print(f"Trained without `{args.kind}` ({len(train)} scans, {args.steps} steps, seeds {args.seeds}); F1 "
          "pooled over points and seeds, nearest-sampled rule at 0.5.\n")
    print("| test scans | F1 trained without it | F1 trained with every kind | gap (95 % bootstrap over scans) |")
    print("|---|---|---|---|")
    reference = None
    if args.reference:   # the reference runs with the same seeds as these
        seeds = {run["seed"] for run in runs}
        reference = [run for run in json.loads(args.reference.read_text())["results"][REFERENCE]
                     if run["seed"] in seeds]
    names = [p.stem for p in test]
    for label, keep in ((f"{args.kind} (unseen kind)", held_out), ("the other kinds", others)):
        mine = counts_of(runs, keep, names)
        if reference is not None and len(reference) == len(runs):
            theirs = counts_of(reference, keep, names)
            gap, low, high = bootstrap_f1_difference(mine, theirs)
            print(f"| {label} | {f1(mine):.3f} | {f1(theirs):.3f} | {gap:+.3f} [{low:+.3f}, {high:+.3f}] |")
        else:
            print(f"| {label} | {f1(mine):.3f} | - | - |")


if __name__ == "__main__":
    main()
