"""Write a copy of a model file with a region gate (model/ghost_regions.py), the weights unchanged.

    PYTHONPATH=. .venv/bin/python scripts/set_region_gate.py runs/cpu_v37.pt -o runs/cpu_v43.pt \
        --min-size 30 --unit deg2 --name vpr-cpu-v43
    PYTHONPATH=. .venv/bin/python scripts/set_region_gate.py runs/cpu_v43.pt -o runs/cpu_v44.pt \
        --min-size 30 --unit deg2 --core-margin 0.2 --name vpr-cpu-v44

With the gate a point at or above the threshold is removed only as part of a ghost region: the
model's false positives in scans without reflectors are specks, a ghost is a region (docs/RESULTS.md,
"The region gate", where bench.region_gate chose 30 square degrees, anywhere in the scan). The
threshold stays the model's own: validation chose the same one with the gate. With a core margin
the size test is made on the points that much above the threshold and a region at the threshold
goes with its core (docs/RESULTS.md, "A core for the region gate", bench.region_growth).
"""
import argparse
from dataclasses import replace
from pathlib import Path

from pydantic import ValidationError

from model.checkpoint import load_bundle, save_bundle
from model.config import RegionGate

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("model", type=Path)
parser.add_argument("-o", "--output", type=Path, required=True)
parser.add_argument("--min-size", type=float, required=True, help="the smallest ghost region (0: no gate)")
parser.add_argument("--unit", choices=["deg2", "points"], default="deg2",
                    help="square degrees of the scanner's view (default) or returns")
parser.add_argument("--near-steps", type=float, help="smaller regions go within this many steps of a large "
                                                     "one (default: anywhere in a scan that has one)")
parser.add_argument("--core-margin", type=float, help="test the size on the points this much above the "
                                                      "threshold; regions at the threshold go with their core")
parser.add_argument("--name", required=True, help="the copy's model name: it removes differently")
args = parser.parse_args()
try:
    gate = None if args.min_size == 0 else RegionGate(min_size=args.min_size, unit=args.unit,
                                                             near_steps=args.near_steps, core_margin=args.core_margin)
except ValidationError as error:
    raise SystemExit(f"error: {error.errors()[0]['loc'][0]}: {error.errors()[0]['msg']}")
bundle = load_bundle(args.model)
copy = replace(bundle, name=args.name, pipeline=bundle.pipeline.model_copy(update={"region_gate": gate}),
               metadata={**bundle.metadata, "region_gate_from": {"model": bundle.name, "sha256": bundle.sha256,
                                                                 "gate": None if gate is None else gate.model_dump()}})
print(args.output, save_bundle(copy, args.output))
