"""Retrain only the refinement head of a model file, its network frozen, and calibrate the threshold.

    .venv/bin/python scripts/retrain_head.py model/weights/default.pt -o runs/cpu_v6.pt --name vpr-cpu-v6 \
        --refine data/refine data/refine2 data/refine3 --val data/val --steps 36000 --hidden 64

For a head with new features or data on a network that took hours to train (vpr-cpu-v4, v5 and
v6 are vpr-cpu-v3's network with heads that read the mirror features). The network's metadata (its data, steps,
validation history) is kept; what the head was trained on is added under "head". Then
`scripts/select_default_rule.py OUTPUT` picks the rule and threshold and installs it.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from cli.inputs import labelled_files
from model.checkpoint import load_bundle, require_one_head_set, save_bundle
from model.clean import set_cpu_threads
from model.refinement import MIRROR_COLUMNS, MIRROR_VERSION
from model.training import SampleLoader, TrainConfig, calibrate_and_validate, train_refinement


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("model", type=Path)
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--name", required=True)
    parser.add_argument("--refine", type=Path, nargs="+", required=True)
    parser.add_argument("--val", type=Path, nargs="+", required=True)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--hidden", type=int, default=48, help="the head's width")
    parser.add_argument("--activation", default="gelu", choices=["gelu", "relu"])
    parser.add_argument("--mirror-version", type=int, default=MIRROR_VERSION, choices=sorted(MIRROR_COLUMNS),
                        help="the version of the mirror columns the head reads (model/refinement.py)")
    parser.add_argument("--evidence-dropout", type=float, default=0.0, metavar="SHARE",
                        help="the share of training rows whose network columns are swapped for another row's "
                             "(TrainConfig.refine_evidence_dropout; 0: none)")
    parser.add_argument("--intensity-dropout", type=float, default=0.0, metavar="SHARE",
                        help="with --intensity, the share of training rows whose intensity columns are swapped "
                             "for another row's (TrainConfig.refine_intensity_dropout; 0: none)")
    parser.add_argument("--min-range", type=float, default=0.0, metavar="M",
                        help="the floor (m) under the range column the head is trained and run with "
                             "(TrainConfig.refine_min_range_m; 0: none)")
    parser.add_argument("--seed", type=int, default=None,
                        help="the seed of the head's row draw, batches and initial weights (default: the network's training seed, "
                             "as every shipped head); another seed measures how far one head run spreads")
    parser.add_argument("--intensity", action="store_true",
                        help="train the model's refinement head for scans with intensity instead, keep the rest "
                             "(then retrain its intensity vote on this head: scripts/train_vote.py --intensity)")
    args = parser.parse_args()
    if args.intensity_dropout and not args.intensity:
        parser.error("--intensity-dropout is for an intensity head: add --intensity")
    if args.min_range < 0:
        parser.error(f"--min-range must be 0 or more metres, got {args.min_range}")
    set_cpu_threads()
    started = time.perf_counter()
    base = require_one_head_set(load_bundle(args.model), "retrain_head.py")
    origin = {"name": base.name, "sha256": base.sha256}
    config = TrainConfig(**{**base.metadata.get("train_config", {}), "refine_steps": args.steps,
                            "refine_hidden": args.hidden, "refine_activation": args.activation,
                            "refine_mirror": args.mirror_version,
                            "refine_evidence_dropout": args.evidence_dropout,
                            "refine_intensity_dropout": args.intensity_dropout,
                            "refine_min_range_m": args.min_range,
                            **({} if args.seed is None else {"seed": args.seed})})
    refine, val_paths = labelled_files(args.refine), labelled_files(args.val)
    loader = SampleLoader(base.pipeline, base.network.config.path_levels, None)
    torch.manual_seed(config.seed)   # the head's initial weights: a rerun of one command gives the same head
    head = train_refinement(base.network.eval(), refine, base.pipeline, config, print, loader,
                            intensity=args.intensity)
    # What either kind of head records about its training (the two branches add their own keys).
    trained = {"network_of": origin, "refine_steps": args.steps, "hidden": args.hidden,
               "evidence_dropout": args.evidence_dropout, "min_range_m": args.min_range,
               "seed": config.seed, "seconds": time.perf_counter() - started}
    if args.intensity:
        base.name, base.refinement_intensity = args.name, head.eval()
        base.metadata["refinement_intensity"] = {
            **trained, "refine_scans": [p.stem for p in refine], "intensity_dropout": args.intensity_dropout}
        print(args.output, save_bundle(base, args.output))
        return
    bundle = base
    bundle.name, bundle.refinement = args.name, head.eval()
    bundle.pipeline = bundle.pipeline.model_copy(update={"unprojection": "refined"})
    bundle.metadata.pop("selection", None)
    threshold, _ = calibrate_and_validate(bundle, [loader.load(path) for path in val_paths])
    bundle.metadata.update({
        "refine_scans": [p.stem for p in refine],
        "head": {**trained, "mirror_features": head.mirror, "activation": args.activation,
                 "points_per_scan": config.refine_points_per_scan},
    })
    print({rule: round(m["f1"], 4) for rule, m in bundle.metadata["validation"].items()}, f"threshold {threshold}")
    print(args.output, save_bundle(bundle, args.output))


if __name__ == "__main__":
    main()
