"""`vpr evaluate`: precision, recall and F1 of a method on labelled scans, per scan and pooled."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from cli.clean_command import parse_origin
from cli.inputs import labelled_files, scan_names
from model.errors import ScanInputError
from model.unprojection import UNPROJECTION_RULES

MODEL_METHODS = ("model", *UNPROJECTION_RULES, "ceiling_eq5", "ceiling_nearest_sampled")
BASELINES = ("symmetry", "statistical", "radius")


def register(subparsers) -> None:
    parser = subparsers.add_parser("evaluate", help="score a method on labelled scans",
                                   description="Point-level precision / recall / F1 (virtual = positive) on "
                                               "labelled scans: 3DRN .npy or .txt (N x 4: x y z label), PLY or PCD "
                                               "with a label/virtual property, LAS/LAZ with a label/virtual "
                                               "extra dimension or classification 7 (what `vpr clean --mark` "
                                               "writes), E57 with vpr:virtual.")
    parser.add_argument("inputs", nargs="+", type=Path, help="labelled scan files or directories of them")
    parser.add_argument("--method", default="model", help=f"comma-separated, of {', '.join(MODEL_METHODS + BASELINES)}")
    parser.add_argument("--model", type=Path, help="model file (default: the installed model)")
    parser.add_argument("--threshold", type=float, help="default: the model's (0.5)")
    parser.add_argument("--json", type=Path, help="write all figures here")
    parser.add_argument("--pr-curve", type=Path, help="PNG of precision against recall over thresholds")
    parser.add_argument("--origin", type=parse_origin, default=None, metavar="X,Y,Z",
                        help="sensor position in the files' frame, for every input without a pose (E57, PTX "
                             "and PCD scans carry their own) and without a FILE.origin beside it giving its own; "
                             "default 0,0,0, with a warning for georeferenced files, whose figures would mean "
                             "nothing")
    parser.add_argument("--no-intensity", action="store_true",
                        help="score the model by geometry alone, ignoring the scans' intensity (by default a "
                             "model with an intensity vote reads it where a file has one: its own field, or "
                             "NAME.intensity.npy beside an .npy)")
    parser.add_argument("--no-region-gate", action="store_true",
                        help="score every point at or above the threshold as removed, as `vpr clean "
                             "--no-region-gate` does (by default the model's region gate keeps points that form no "
                             "ghost region, as `vpr clean` does)")
    parser.set_defaults(func=run)


def scan_files(inputs: list[Path]) -> list[Path]:
    files = labelled_files(inputs)
    if not files:
        raise ScanInputError("no labelled scan files found in the inputs")
    return files


def station_scores(scan, methods: list[str], bundle, origin=None,
                   intensity: np.ndarray | None = None,
                   gate_threshold: float | None = None) -> tuple[np.ndarray, dict[str, np.ndarray], list[str]]:
    """Labels and every method's scores of the points some station saw, each station in its own
    sensor frame (an E57 or PTX with several scans is several projections; a station without a
    pose is taken from `origin`), and the warnings of model.clean.station_points. `intensity`:
    the file's, for a model with an intensity vote; `gate_threshold`: as model.method_scores."""
    from model.clean import station_points
    from model.elevation_band import outside_band_warning
    from model.method_scores import judged_mask, method_scores

    labels, scores, warnings = [], {m: [] for m in methods}, []
    for station in scan.station_list():
        if len(station.index) == 0:
            continue
        local, station_warnings = station_points(scan, station, origin)
        warnings += station_warnings
        station_labels = scan.labels[station.index]
        labels.append(station_labels)
        station_intensity = None if intensity is None else intensity[station.index]
        inside = None if bundle is None else judged_mask(local, bundle)
        if inside is not None:
            warnings.append(outside_band_warning(int((~inside).sum()), len(local), bundle.pipeline.elevation_band_deg))
        for method, values in method_scores(local, station_labels, methods, bundle, station_intensity,
                                            inside, gate_threshold).items():
            scores[method].append(values)
    return np.concatenate(labels), {m: np.concatenate(v) for m, v in scores.items()}, warnings


def model_scores_of_file(path: Path, bundle) -> tuple[np.ndarray, np.ndarray]:
    """A labelled file's labels and the model's scores of them, as `vpr evaluate --method model`
    gives them with no --origin: the file read once, its SCAN.origin and its intensity used."""
    from model.scan_io import read_scan

    return model_scores_of_scan(path, read_scan(path), bundle)


def model_scores_of_scan(path: Path, scan, bundle) -> tuple[np.ndarray, np.ndarray]:
    """model_scores_of_file for a scan already read from `path` (benches that need its points too
    read the file once)."""
    from model.clean import file_intensity
    from model.scan_io.origin import sidecar_origin
    from model.scan_io.scan import missing_labels_message

    if scan.labels is None:
        raise ScanInputError(missing_labels_message(path.name, scan, "evaluate against"))
    labels, by_method, _ = station_scores(scan, ["model"], bundle, sidecar_origin(path), file_intensity(scan, bundle))
    return labels, by_method["model"]


def run(args: argparse.Namespace) -> int:
    from model.clean import file_intensity
    from model.evaluation import plot_pr_curves, point_metrics, pr_curve
    from model.intensity import usable
    from model.scan_io import read_scan
    from model.scan_io.origin import sidecar_origin
    from model.scan_io.scan import missing_labels_message

    methods = [m.strip() for m in args.method.split(",") if m.strip()]
    unknown = [m for m in methods if m not in MODEL_METHODS + BASELINES]
    if unknown:
        raise ScanInputError(f"unknown method(s) {', '.join(unknown)}; choose from {', '.join(MODEL_METHODS + BASELINES)}")
    bundle = None
    if any(m in MODEL_METHODS for m in methods):
        from model.checkpoint import load_bundle
        from model.clean import set_cpu_threads

        set_cpu_threads()
        bundle = load_bundle(args.model)
    threshold = args.threshold if args.threshold is not None else (bundle.pipeline.threshold if bundle else 0.5)

    per_scan: dict[str, dict] = {m: {} for m in methods}
    pooled_labels, pooled_scores = [], {m: [] for m in methods}
    warnings: dict[str, list[str]] = {}
    read_intensity: list[str] = []
    files = scan_files(args.inputs)
    for path, name in zip(files, scan_names(files)):
        scan = read_scan(path)
        if scan.labels is None:
            raise ScanInputError(missing_labels_message(name, scan, "evaluate against"))
        origin = sidecar_origin(path)
        intensity = None if bundle is None or args.no_intensity else file_intensity(scan, bundle)
        if usable(intensity):
            read_intensity.append(name)
        labels, scores, scan_warnings = station_scores(scan, methods, bundle, args.origin if origin is None else origin,
                                                       intensity, None if args.no_region_gate else threshold)
        for warning in scan_warnings:
            print(f"warning: {name}: {warning}", file=sys.stderr, flush=True)
        if scan_warnings:
            warnings[name] = scan_warnings
        pooled_labels.append(labels)
        for method in methods:
            per_scan[method][name] = point_metrics(labels, scores[method] >= threshold)
            pooled_scores[method].append(scores[method])
        print(f"{name}: " + ", ".join(f"{m} F1 {per_scan[m][name]['f1']:.3f}" for m in methods),
              file=sys.stderr, flush=True)

    labels = np.concatenate(pooled_labels)
    result = {"threshold": threshold, "model": None if bundle is None else {"name": bundle.name, "sha256": bundle.sha256},
              "pooled": {}, "per_scan": per_scan, "pr_curve": {}, "warnings": warnings,
              "intensity_read": read_intensity,
              "region_gate": None if bundle is None or args.no_region_gate or bundle.pipeline.region_gate is None
              else {"gate": bundle.pipeline.region_gate.describe(), "applied_at": threshold,
                    "note": "the model's scores are gated at this threshold; the PR curve's other points are not "
                            "gated at their own"}}
    for method in methods:
        scores = np.concatenate(pooled_scores[method])
        result["pooled"][method] = point_metrics(labels, scores >= threshold)
        result["pr_curve"][method] = pr_curve(labels, scores)
    print(f"{'method':<26}{'precision':>10}{'recall':>10}{'F1':>8}{'real removed':>14}")
    for method, m in result["pooled"].items():
        print(f"{method:<26}{m['precision']:>10.3f}{m['recall']:>10.3f}{m['f1']:>8.3f}{100 * m['real_removed_share']:>13.2f}%")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    if args.pr_curve:
        plot_pr_curves(result["pr_curve"], args.pr_curve)
    return 0
