"""Train the neighbourhood vote (model/vote.py) of a model file, its network and head frozen, and
calibrate the threshold of the rule "voted".

    PYTHONPATH=. .venv/bin/python scripts/train_vote.py model/weights/default.pt -o runs/cpu_v10.pt \
        --name vpr-cpu-v10 --scans data/stack data/rr_stack data/base_stack/* --val data/val data/rr_val

The vote's scans must be ones the head was not trained on (model/vote_training.py). Then
`scripts/select_default_rule.py OUTPUT` picks the rule and threshold and installs it.

With `--intensity` it trains the intensity vote (model/vote.py, IntensityTables) of a model that
has its vote and threshold already, on the scans that carry intensity, and shifts its output so
that the model's threshold is its best on the validation scans with intensity; the rest of the
model, its threshold included, stays as it was:

    PYTHONPATH=. .venv/bin/python scripts/train_vote.py runs/cpu_v10.pt -o runs/cpu_v11.pt --intensity \
        --name vpr-cpu-v11 --scans data/stack data/rr_stack data/base_stack/* --val data/val data/rr_val
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from cli.inputs import labelled_files
from model.checkpoint import load_bundle, require_one_head_set, save_bundle
from model.clean import set_cpu_threads
from model.training import SampleLoader, calibrate_and_validate, load_labelled_intensity
from model.vote_training import VOTE_HIDDEN, VOTE_POINTS_PER_SCAN, VOTE_STEPS, calibrate_intensity_vote, train_vote


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("model", type=Path)
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--name", required=True)
    parser.add_argument("--scans", type=Path, nargs="+", required=True, help="labelled scans the head never saw")
    parser.add_argument("--val", type=Path, nargs="+", required=True)
    parser.add_argument("--steps", type=int, default=VOTE_STEPS)
    parser.add_argument("--hidden", type=int, default=VOTE_HIDDEN)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--intensity", action="store_true", help="train the intensity vote, keep the rest")
    args = parser.parse_args()
    set_cpu_threads()
    started = time.perf_counter()
    bundle = require_one_head_set(load_bundle(args.model), "train_vote.py")
    origin = {"name": bundle.name, "sha256": bundle.sha256}
    scans, val_paths = labelled_files(args.scans), labelled_files(args.val)
    loader = SampleLoader(bundle.pipeline, bundle.network.config.path_levels, None)
    if args.intensity:
        train_intensity_vote(bundle, args, scans, val_paths, loader, origin, started)
        return
    bundle.vote = train_vote(bundle, scans, args.steps, args.hidden, args.seed, loader=loader)
    bundle.name = args.name
    bundle.pipeline = bundle.pipeline.model_copy(update={"unprojection": "voted"})
    bundle.metadata.pop("selection", None)
    threshold, _ = calibrate_and_validate(bundle, [loader.load(path) for path in val_paths])
    bundle.metadata["vote"] = {"network_and_head_of": origin, "scans": [str(p) for p in scans],
                               "steps": args.steps, "hidden": args.hidden, "seed": args.seed,
                               "points_per_scan": VOTE_POINTS_PER_SCAN, "seconds": time.perf_counter() - started}
    print({rule: round(m["f1"], 4) for rule, m in bundle.metadata["validation"].items()}, f"threshold {threshold}")
    print(args.output, save_bundle(bundle, args.output))


def train_intensity_vote(bundle, args, scans, val_paths, loader, origin, started) -> None:
    if bundle.vote is None:
        raise SystemExit(f"{args.model}: train its geometry vote first (without --intensity)")
    bundle.vote_intensity = train_vote(bundle, scans, args.steps, args.hidden, args.seed, loader=loader,
                                       intensity=True)
    bundle.name = args.name
    calibration = calibrate_intensity_vote(bundle, [(loader.load(path), load_labelled_intensity(path))
                                                    for path in val_paths])
    bundle.metadata["vote_intensity"].update({
        "network_head_and_vote_of": origin, "scans": [str(p) for p in scans], "steps": args.steps,
        "hidden": args.hidden, "seed": args.seed, "points_per_scan": VOTE_POINTS_PER_SCAN,
        "seconds": time.perf_counter() - started})
    best = calibration["best"]
    print(f"intensity vote on {calibration['scans']} validation scans: F1 {best['f1']:.4f} (P {best['precision']:.4f}, "
          f"R {best['recall']:.4f}) at {calibration['best_threshold']}, shifted to {calibration['threshold']}")
    print(args.output, save_bundle(bundle, args.output))


if __name__ == "__main__":
    main()
