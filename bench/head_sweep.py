"""The refinement head's width and training steps against validation F1, on one frozen network.

    .venv/bin/python -m bench.head_sweep 48:3000 128:3000 128:9000 256:9000:1e-3 64:9000 64:18000 \
        [--activation gelu|relu] [--model model/weights/default.pt] [--refine data/refine data/refine2] [--val data/val]

Each argument is HIDDEN:STEPS[:LR]. The features (refinement_data, 60,000 points a scan) are drawn
once and shared; every head starts from torch seed 0 and draws its batches from numpy seed 1, so
the configurations differ only in width, steps and rate. F1 is the refined rule's at the threshold
validation picks (calibrate_and_validate), the same for every configuration: it flatters all of
them alike, so read differences, not levels. Repeats of one configuration with other seeds moved
it by about 0.005 (docs/RESULTS.md, "The refinement head's size").
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from cli.inputs import labelled_files
from model.checkpoint import load_bundle
from model.clean import set_cpu_threads
from model.training import REFINE_LR, SampleLoader, calibrate_and_validate, fit_head, refinement_data


def parse_config(text: str) -> tuple[int, int, float]:
    parts = text.split(":")
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected HIDDEN:STEPS[:LR], got {text!r}")
    return int(parts[0]), int(parts[1]), float(parts[2]) if len(parts) == 3 else REFINE_LR


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("configs", type=parse_config, nargs="+", metavar="HIDDEN:STEPS[:LR]")
    parser.add_argument("--model", type=Path, default=Path("model/weights/default.pt"))
    parser.add_argument("--refine", type=Path, nargs="+", default=[Path("data/refine"), Path("data/refine2")])
    parser.add_argument("--val", type=Path, nargs="+", default=[Path("data/val")])
    parser.add_argument("--points-per-scan", type=int, default=60000)
    parser.add_argument("--activation", default="gelu", choices=["gelu", "relu"])
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model)
    loader = SampleLoader(bundle.pipeline, bundle.network.config.path_levels, None)
    val = [loader.load(path) for path in labelled_files(args.val)]
    started = time.perf_counter()
    feats, target = refinement_data(bundle.network.eval(), labelled_files(args.refine), bundle.pipeline,
                                    args.points_per_scan, np.random.default_rng(1), loader)
    print(f"{feats.shape[0]:,} training points, {feats.shape[1]} features, {time.perf_counter() - started:.0f} s\n")
    print(f"{args.activation} heads\n")
    print("| hidden | steps | rate | validation F1 (refined) | threshold | seconds |\n|---|---|---|---|---|---|")
    bundle.pipeline = bundle.pipeline.model_copy(update={"unprojection": "refined"})
    for hidden, steps, lr in args.configs:
        torch.manual_seed(0)
        started = time.perf_counter()
        bundle.refinement = fit_head(feats, target, hidden, steps, np.random.default_rng(1), lr, log=lambda m: None,
                                     activation=args.activation)
        seconds = time.perf_counter() - started
        bundle.metadata.pop("selection", None)
        threshold, _ = calibrate_and_validate(bundle, val)
        f1 = bundle.metadata["validation"]["refined"]["f1"]
        print(f"| {hidden} | {steps} | {lr:g} | {f1:.4f} | {threshold} | {seconds:.0f} |", flush=True)


if __name__ == "__main__":
    main()
