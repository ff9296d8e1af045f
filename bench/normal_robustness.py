"""How the shipped model degrades when its normals are worse than those it was trained on: the
perturbations of the paper's Table 2b, applied at test time to the installed model (not retrained).

    .venv/bin/python -m bench.normal_robustness data/test [--json docs/results/normal_robustness.json]

The paper trains each setting; this measures what a user meets, a fixed model and normals that
are noisier than its training's (a scanner with more range noise, a sparser scan). The settings:
the model's own depth-gradient normals, 3D PCA normals, every normal tilted by U[0, 3 | 6 | 9]
degrees, and 10 %, 20 % or all of them tilted by 30-50 degrees. The rule and threshold are the model's
own; each gap to the unperturbed model comes with a paired bootstrap interval over test scans.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from cli.inputs import labelled_files
from model.checkpoint import load_bundle
from model.clean import set_cpu_threads
from model.evaluation import bootstrap_f1_difference, metrics_from_counts, point_metrics
from model.inference import score_points
from model.training import predict_cells, prepare_sample

SETTINGS = {
    "as trained (depth-gradient normals)": {},
    "3D PCA normals": {"normals": "pca"},
    "uniform noise [0, 3] deg": {"normal_noise_deg": 3.0},
    "uniform noise [0, 6] deg": {"normal_noise_deg": 6.0},
    "uniform noise [0, 9] deg": {"normal_noise_deg": 9.0},
    "outliers 30-50 deg (10 %)": {"normal_outliers": 0.1},
    "outliers 30-50 deg (20 %)": {"normal_outliers": 0.2},
    # Beyond the paper: every normal wrong, so every ray path is. What is left of the F1 is what
    # the model gets without reflection geometry.
    "outliers 30-50 deg (100 %)": {"normal_outliers": 1.0},
}


def per_scan_counts(bundle, paths: list[Path]) -> np.ndarray:
    """(scans, 3) tp, fp, fn of the bundle's own rule and threshold."""
    levels = bundle.network.config.path_levels
    counts = []
    for path in paths:
        sample = prepare_sample(path, bundle.pipeline, levels)
        prob, cell_feats = predict_cells(bundle, sample.prepared)
        scores = score_points(bundle, sample.prepared, prob, cell_feats)
        m = point_metrics(sample.labels, scores >= bundle.pipeline.threshold)
        counts.append([m["tp"], m["fp"], m["fn"]])
    return np.asarray(counts)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("test", type=Path, nargs="+")
    parser.add_argument("--model", type=Path, help="model file (default: the installed model)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    set_cpu_threads()
    shipped = load_bundle(args.model).eval()
    paths = labelled_files(args.test)
    results = {}
    for name, update in SETTINGS.items():
        bundle = replace(shipped, pipeline=shipped.pipeline.model_copy(update=update))
        counts = per_scan_counts(bundle, paths)
        results[name] = {"counts": counts.tolist(),
                         **metrics_from_counts(*(int(c) for c in counts.sum(0)), 0)}
    reference = np.asarray(next(iter(results.values()))["counts"])
    print(f"Model {shipped.name} (rule {shipped.pipeline.unprojection}, threshold {shipped.pipeline.threshold}), "
          f"not retrained; {len(paths)} test scans.\n")
    print("| normals at test time | P | R | F1 | F1 gap (95 % bootstrap over scans) |")
    print("|---|---|---|---|---|")
    for name, r in results.items():
        gap, low, high = bootstrap_f1_difference(np.asarray(r["counts"]), reference)
        r["gap"] = {"f1": gap, "low": low, "high": high}
        shown = "-" if name == next(iter(results)) else f"{gap:+.3f} [{low:+.3f}, {high:+.3f}]"
        print(f"| {name} | {r['precision']:.3f} | {r['recall']:.3f} | {r['f1']:.3f} | {shown} |")
    if args.json:
        args.json.write_text(json.dumps({"model": {"name": shipped.name, "sha256": shipped.sha256},
                                         "scans": [p.stem for p in paths], "results": results}, indent=1))


if __name__ == "__main__":
    main()
