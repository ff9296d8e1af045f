"""Write a copy of a model file whose pipeline projects to another ERP size, the weights unchanged:
the start of a fine-tuning run at that size (`vpr finetune` keeps a model's map settings).

    PYTHONPATH=. .venv/bin/python scripts/set_map_size.py model/weights/v14.pt -o runs/v14_256.pt \
        --height 256 --width 512 --name vpr-cpu-v14-256

The network is convolutional and its attention windows are counted in pixels, so it runs at any
size its U-Net divides; what it learned at one size is not calibrated for another (vpr-cpu-v14 at
256 x 512 before any fine-tuning: validation F1 0.855 against 0.896, docs/RESULTS.md, "A finer
map"). Its heads and votes are kept as they are, for a first look; they read map features of
the old size, so after fine-tuning they are trained anew (scripts/retrain_head.py, train_vote.py).
"""
import argparse
from dataclasses import replace
from pathlib import Path

from model.checkpoint import load_bundle, save_bundle

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("model", type=Path)
parser.add_argument("-o", "--output", type=Path, required=True)
parser.add_argument("--height", type=int, required=True, help="ERP rows (elevation)")
parser.add_argument("--width", type=int, required=True, help="ERP columns (azimuth)")
parser.add_argument("--name", help="the copy's model name (default: the original's)")
args = parser.parse_args()
bundle = load_bundle(args.model)
try:
    pipeline = bundle.pipeline.model_validate({**bundle.pipeline.model_dump(), "height": args.height, "width": args.width})
    pipeline.check_grid(bundle.network.config.path_levels[-1])
except ValueError as error:   # pydantic's ValidationError is one too
    raise SystemExit(f"error: {error}")
copy = replace(bundle, name=args.name or bundle.name, pipeline=pipeline,
               metadata={**bundle.metadata, "map_size_from": {"model": bundle.name, "sha256": bundle.sha256,
                                                              "height": bundle.pipeline.height,
                                                              "width": bundle.pipeline.width}})
print(args.output, save_bundle(copy, args.output))
