"""Choose a model's threshold by the validation limit rule: the best pooled F1 of the validation
scans among the thresholds at which no reflector-free validation scan loses more than
`--max-removed` per cent of its points.

    PYTHONPATH=. .venv/bin/python scripts/select_threshold.py runs/v31.pt \
        --val data/val data/rr_val data/val_wide data/rr_val_wide data/rooms_val \
        --reflector-free data/bare_val data/bare_val_narrow data/high_val data/high_val_narrow \
                         data/high_val2 data/high_val2_narrow [--json runs/v31_threshold.json]

Every scan is scored as `vpr evaluate` scores it (its intensity read where it has one), once; the
thresholds are then only compared. The rule was fixed before any held-out scan was scored for
vpr-cpu-v29 to v32 (docs/RESULTS.md, "Intensity dropout for the intensity head"); a scan's limit
is its own, not its group's pooled share, because a firm sees one scan at a time. It prints the
table and the choice, and changes no file.

The scans are scored without the model's region gate: a gate's regions depend on the threshold,
so for a gated model (vpr-cpu-v43 on) the threshold and the gate are chosen together by
`python -m bench.region_growth`, and this script refuses one unless told `--no-region-gate`
(the threshold of the model with its gate off, as `vpr clean --no-region-gate` runs it).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from cli.evaluate_command import model_scores_of_file
from cli.inputs import labelled_files
from model.checkpoint import load_bundle
from model.clean import set_cpu_threads
from model.errors import ScanInputError
from model.threshold_rule import DEFAULT_MAX_REMOVED_PERCENT, DEFAULT_THRESHOLDS, choose, threshold_rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path)
    parser.add_argument("--val", type=Path, nargs="+", required=True, help="labelled validation scans or directories")
    parser.add_argument("--reflector-free", type=Path, nargs="+", required=True,
                        help="validation scans without ghosts, or directories of them")
    parser.add_argument("--max-removed", type=float, default=DEFAULT_MAX_REMOVED_PERCENT,
                        help=f"per cent of one scan's points (default {DEFAULT_MAX_REMOVED_PERCENT})")
    parser.add_argument("--thresholds", type=float, nargs="+", default=list(DEFAULT_THRESHOLDS))
    parser.add_argument("--json", type=Path, help="write the table and the choice here")
    parser.add_argument("--no-region-gate", action="store_true",
                        help="choose for a gated model with its gate off (its scores are then ungated)")
    args = parser.parse_args()
    try:
        val_paths, free_paths = labelled_files(args.val), labelled_files(args.reflector_free)
        set_cpu_threads()
        bundle = load_bundle(args.model)
        if bundle.pipeline.region_gate is not None and not args.no_region_gate:
            raise SystemExit(f"{bundle.name} has a region gate, which this script does not apply: its threshold is "
                             "chosen with the gate by `python -m bench.region_growth`; --no-region-gate chooses "
                             "one for the model with its gate off")
        val = [model_scores_of_file(path, bundle) for path in val_paths]
        free = [model_scores_of_file(path, bundle)[1] for path in free_paths]
    except (FileNotFoundError, ScanInputError) as error:
        raise SystemExit(str(error))
    if not val or not free:
        raise SystemExit("no labelled scans in " + ("--val" if not val else "--reflector-free"))
    rows = threshold_rows(val, free, sorted(args.thresholds))
    chosen = choose(rows, args.max_removed)
    print(f"{bundle.name}: {len(val)} validation scans, {len(free)} reflector-free")
    for row in rows:
        mark = "  <- chosen" if row is chosen else ""
        print(f"  {row['threshold']:.2f}: F1 {row['f1']:.4f} (P {row['precision']:.4f}, R {row['recall']:.4f}), "
              f"worst reflector-free scan {row['worst_free_removed_percent']:.3f} %{mark}")
    if chosen is None:
        print(f"no threshold keeps every reflector-free scan within {args.max_removed} %")
    if args.json:
        args.json.write_text(json.dumps({"model": bundle.name, "sha256": bundle.sha256,
                                         "max_removed_percent": args.max_removed, "rows": rows,
                                         "chosen": None if chosen is None else chosen["threshold"]}, indent=1))
    raise SystemExit(0 if chosen is not None else 1)


if __name__ == "__main__":
    main()
