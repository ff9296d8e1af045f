"""The validation figure the default model is chosen by: pooled F1 on each validation group, and
the mean of the groups (docs/MODEL_CARD.md, "How the default is chosen").

    .venv/bin/python -m bench.validation_groups model/weights/default.pt model/weights/v6.pt

The groups test different things: the six ordinary kinds (data/val, seeds 500-501), free-standing
reflectors on our layouts (data/rr_val, 500-503), and geometry no layout has: reflector-free
synthetic scans cut to a sector and used as point-cloud base scenes with random reflectors
(data/base_val/*, bench.partial_bases seeds 600-605, two scans each from seed 5000). Pooled over
all scans, the group with the most ghosts would decide; the mean weighs each the same. Each model
is scored with its own rule and threshold, and reads the scans' intensity where it has an
intensity vote (as `vpr clean` does); `--no-intensity` scores it by geometry alone.
`--flip-average` runs each model with the network averaged over the map and its mirror image
(PipelineConfig.flip_average; docs/RESULTS.md, "Flip averaging").
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from cli.inputs import DEFAULT_VALIDATION_GROUPS, validation_group
from model.checkpoint import load_bundle
from model.clean import set_cpu_threads
from model.evaluation import point_metrics
from model.inference import predict_cells, score_points
from model.intensity import sorted_rank
from model.training import SampleLoader, load_labelled_intensity


def group_figures(model: Path, groups: list[tuple[str, list[Path]]], intensity: bool = True,
                  flip_average: bool = False) -> dict:
    bundle = load_bundle(model).eval()
    if flip_average:
        bundle.pipeline = bundle.pipeline.model_copy(update={"flip_average": True})
    loader = SampleLoader(bundle.pipeline, bundle.network.config.path_levels, None)
    intensity = intensity and bundle.reads_intensity()
    figures = {"model": bundle.name, "rule": bundle.pipeline.unprojection, "threshold": bundle.pipeline.threshold,
               "intensity": intensity, "flip_average": bundle.pipeline.flip_average, "groups": {}}
    for name, paths in groups:
        labels, removed = [], []
        for path in paths:
            sample = loader.load(path)
            prob, cell_feats = predict_cells(bundle, sample.prepared)
            labels.append(sample.labels)
            rank = (sorted_rank(sample.prepared, load_labelled_intensity(path))
                    if intensity else None)
            removed.append(score_points(bundle, sample.prepared, prob, cell_feats, rank=rank) >= bundle.pipeline.threshold)
        figures["groups"][name] = {"scans": len(paths), **point_metrics(np.concatenate(labels), np.concatenate(removed))}
    figures["mean_f1"] = float(np.mean([g["f1"] for g in figures["groups"].values()]))
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", type=Path, nargs="+")
    parser.add_argument("--group", action="append", help=f"NAME=DIR or NAME=DIR/* (default: {' '.join(DEFAULT_VALIDATION_GROUPS)})")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--no-intensity", action="store_true", help="geometry alone, for models with an intensity vote")
    parser.add_argument("--flip-average", action="store_true", help="the network averaged over the map and its mirror image")
    args = parser.parse_args()
    set_cpu_threads()
    groups = [validation_group(spec) for spec in (args.group or DEFAULT_VALIDATION_GROUPS)]
    results = []
    print("| model | rule, threshold | " + " | ".join(name for name, _ in groups) + " | mean |")
    print("|---|---|" + "---|" * (len(groups) + 1))
    for model in args.models:
        figures = group_figures(model, groups, not args.no_intensity, args.flip_average)
        results.append({"file": str(model), **figures})
        cells = " | ".join(f"{g['f1']:.3f} (P {g['precision']:.3f})" for g in figures["groups"].values())
        print(f"| {figures['model']}{' (intensity)' if figures['intensity'] else ''} | {figures['rule']}, {figures['threshold']} | {cells} | {figures['mean_f1']:.3f} |",
              flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
