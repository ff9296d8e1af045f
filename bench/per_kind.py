"""Per scene kind, from a `vpr evaluate --json` file: F1 for kinds with ghosts, the share of points
lost for the reflector-free ones (docs/RESULTS.md, "Per kind").

    .venv/bin/python -m bench.per_kind docs/results/test_evaluation.json

Per-scan counts are summed over the scans of a kind (the kind is the file name before its seed).
"""
from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

from model.evaluation import metrics_from_counts
from model.synth.writer import scan_kind


def per_kind(per_scan: dict[str, dict]) -> dict[str, dict]:
    totals: dict[str, dict] = defaultdict(lambda: {"tp": 0, "fp": 0, "fn": 0, "points": 0})
    for name, metrics in per_scan.items():
        total = totals[scan_kind(name)]
        for key in total:
            total[key] += metrics[key]
    return {kind: metrics_from_counts(**total) for kind, total in totals.items()}


def cell(metrics: dict) -> str:
    if metrics["virtual"] == 0:   # no ghost in these scans: what is lost is all real
        return f"{metrics['real_removed_share']:.2%} lost"
    return f"{metrics['f1']:.3f}"


def main() -> None:
    figures = json.loads(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/results/test_evaluation.json").read_text())
    methods = list(figures["per_scan"])
    tables = {method: per_kind(figures["per_scan"][method]) for method in methods}
    kinds = sorted({kind for table in tables.values() for kind in table},
                   key=lambda k: (k in ("symmetric", "no_reflector"), k))
    print("| kind | " + " | ".join(methods) + " |\n|---|" + "---|" * len(methods))
    for kind in kinds:
        print(f"| {kind} | " + " | ".join(cell(tables[m][kind]) if kind in tables[m] else "-" for m in methods) + " |")


if __name__ == "__main__":
    main()
