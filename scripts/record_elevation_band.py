"""Record in a model file the elevations its network was trained on (PipelineConfig.elevation_band_deg),
for files written before `vpr train` recorded them; the weights stay as they are.

    .venv/bin/python scripts/record_elevation_band.py model/weights/default.pt --scans data/stack data/rr_stack
    .venv/bin/python scripts/record_elevation_band.py model/weights/default.pt --generator

--scans: the extent of those labelled scans, as `vpr train` records it (model/elevation_band.py);
--generator: the field of view of `vpr synth`'s scanner (ScannerParams' -40..+60 degrees, never
randomized) widened by the jitter margin: every scan of every training stage of the shipped
models came from it.
"""
import argparse
from pathlib import Path

from cli.inputs import labelled_files
from model.checkpoint import load_bundle, save_bundle
from model.elevation_band import widened
from model.synth.scanner import ScannerParams
from model.training import with_training_band

parser = argparse.ArgumentParser()
parser.add_argument("model", type=Path)
source = parser.add_mutually_exclusive_group(required=True)
source.add_argument("--scans", type=Path, nargs="+", help="the network's training scans or their directories")
source.add_argument("--generator", action="store_true", help="vpr synth's field of view")
args = parser.parse_args()
bundle = load_bundle(args.model)
if args.generator:
    scanner = ScannerParams()
    band = widened(scanner.elevation_min_deg, scanner.elevation_max_deg)
else:
    band = with_training_band(bundle.pipeline.model_copy(update={"elevation_band_deg": None}),
                              labelled_files(args.scans)).elevation_band_deg
bundle.pipeline = bundle.pipeline.model_copy(update={"elevation_band_deg": band})
print(f"{bundle.name}: elevations {band[0]:+.2f}..{band[1]:+.2f} degrees; sha256 {save_bundle(bundle, args.model)}")
