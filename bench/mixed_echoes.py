"""How many of the model's errors are echoes that mix a real surface and a ghost.

    .venv/bin/python -m bench.mixed_echoes [--model PATH] [--kinds ...] [--seeds 1000-1003] [--json F]

A receiver cannot separate two returns of one pulse closer than its echo separation (0.4-1.6 m in
our scans): `vpr synth` merges them into one echo labelled by the larger share of its energy
(model/synth/echoes.py). Such an echo is a ghost and a real surface at once, and its label is the
generator's call, not the geometry's: no method can be asked to get it right every time. This
regenerates the held-out test scans (checked point for point against data/test, as
bench.error_breakdown does) to get each echo's virtual share, judges them as `vpr clean` does
(the scan's intensity read), and splits the false positives (real points removed) and false
negatives (ghosts kept) into mixed and pure echoes, pure ones by first or later return. It also
scores the pooled precision, recall and F1 with the mixed echoes left out, which is what the
model would score if the generator had marked them "either" instead of picking one.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from bench.error_breakdown import add_regeneration_arguments, checked
from model.checkpoint import load_bundle
from model.clean import clean_points, set_cpu_threads
from model.evaluation import metrics_from_counts
from model.synth import generate_scan

GROUPS = ("mixed", "pure first return", "pure later return")


def echo_groups(scan) -> dict[str, np.ndarray]:
    """Masks of each GROUPS entry over a regenerated scan's points."""
    share = scan.echo_virtual_share
    mixed = (share > 0.0) & (share < 1.0)
    return {"mixed": mixed, "pure first return": ~mixed & (scan.echo == 0),
            "pure later return": ~mixed & (scan.echo > 0)}


def tally(kinds: list[str], seeds: list[int], bundle, check: Path) -> dict:
    """Per kind and pooled: points, false positives and false negatives of each echo group."""
    counts: dict = {}
    for kind in kinds:
        for seed in seeds:
            scan = checked(generate_scan(kind, seed), check)
            removed = clean_points(scan.points, bundle, intensity=scan.intensity).labels.astype(bool)
            virtual = scan.labels.astype(bool)
            for name in (kind, "pooled"):
                row = counts.setdefault(name, {g: {"real": 0, "virtual": 0, "fp": 0, "fn": 0, "tp": 0}
                                               for g in GROUPS})
                for group, mask in echo_groups(scan).items():
                    cell = row[group]
                    cell["real"] += int((mask & ~virtual).sum())
                    cell["virtual"] += int((mask & virtual).sum())
                    cell["fp"] += int((mask & ~virtual & removed).sum())
                    cell["fn"] += int((mask & virtual & ~removed).sum())
                    cell["tp"] += int((mask & virtual & removed).sum())
    return counts


def summary(row: dict) -> dict:
    """Pooled scores with and without the mixed echoes, and the mixed echoes' share of the errors."""
    total = {key: sum(row[g][key] for g in GROUPS) for key in ("tp", "fp", "fn", "real", "virtual")}
    pure = {key: total[key] - row["mixed"][key] for key in total}
    errors = total["fp"] + total["fn"]
    mixed_errors = row["mixed"]["fp"] + row["mixed"]["fn"]
    points = total["real"] + total["virtual"]
    return {"all": metrics_from_counts(total["tp"], total["fp"], total["fn"], points),
            "without_mixed": metrics_from_counts(pure["tp"], pure["fp"], pure["fn"],
                                                 pure["real"] + pure["virtual"]),
            "mixed_points": row["mixed"]["real"] + row["mixed"]["virtual"],
            "points": points,
            "mixed_share_of_errors": mixed_errors / errors if errors else 0.0}


def main() -> None:
    parser = argparse.ArgumentParser()
    add_regeneration_arguments(parser)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model).eval()
    counts = tally(args.kinds.split(","), args.seeds, bundle, args.check)
    result = {"model": bundle.name, "seeds": [args.seeds[0], args.seeds[-1]], "counts": counts,
              "summary": {name: summary(row) for name, row in counts.items()}}
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    print(f"Model {bundle.name}, threshold {bundle.pipeline.threshold}, the scans' intensity read; seeds "
          f"{args.seeds[0]}-{args.seeds[-1]}.\n")
    print("| kind | mixed echoes (of all points) | real removed: mixed / pure first / pure later | "
          "ghosts kept: mixed / pure first / pure later | errors in mixed echoes | F1 (P) | F1 (P) without mixed |")
    print("|---|---|---|---|---|---|---|")
    for name, row in counts.items():
        s = summary(row)
        fp = " / ".join(f"{row[g]['fp']:,}" for g in GROUPS)
        fn = " / ".join(f"{row[g]['fn']:,}" for g in GROUPS)
        print(f"| {name} | {s['mixed_points']:,} ({s['mixed_points'] / max(s['points'], 1):.1%}) | {fp} | {fn} | "
              f"{s['mixed_share_of_errors']:.1%} | {s['all']['f1']:.3f} ({s['all']['precision']:.3f}) | "
              f"{s['without_mixed']['f1']:.3f} ({s['without_mixed']['precision']:.3f}) |")


if __name__ == "__main__":
    main()
