"""Write a copy of a model file whose refinement heads read the range with a floor under it, the
weights unchanged.

    PYTHONPATH=. .venv/bin/python scripts/set_head_min_range.py runs/cpu_v31.pt -o runs/cpu_v37.pt \
        --min-range 2.0 --name vpr-cpu-v37

The heads were trained on few points nearer than 2 m; where the field of view ends below beside
a wall 0.3 m off the scanner they took those points for ghosts (docs/RESULTS.md, "A range floor
for the heads"). With the floor they read such a point as one 2 m out. Only the head's first
column changes, and only for points nearer than the floor; the votes read the range themselves.
"""
import argparse
from dataclasses import replace
from pathlib import Path

from model.checkpoint import load_bundle, save_bundle

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("model", type=Path)
parser.add_argument("-o", "--output", type=Path, required=True)
parser.add_argument("--min-range", type=float, required=True, help="metres (0: none)")
parser.add_argument("--name", required=True, help="the copy's model name: it scores differently")
args = parser.parse_args()
if args.min_range < 0:
    raise SystemExit(f"error: --min-range must be 0 or more metres, got {args.min_range}")
bundle = load_bundle(args.model)
heads = [head for view in bundle.head_sets() for head in (view.refinement, view.refinement_intensity)
         if head is not None]   # every head set's
if not heads:
    raise SystemExit(f"error: {args.model} has no refinement head")
for head in heads:
    head.min_range_m = args.min_range
copy = replace(bundle, name=args.name,
               metadata={**bundle.metadata, "head_min_range_from": {"model": bundle.name, "sha256": bundle.sha256,
                                                                    "min_range_m": args.min_range}})
print(args.output, save_bundle(copy, args.output))
