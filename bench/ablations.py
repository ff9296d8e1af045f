"""The paper's ablations (Table 2a: projection and attention; Table 2b: normals and their noise) on our
held-out synthetic scans, every variant trained from scratch with the same budget and seeds.

    .venv/bin/python -m bench.ablations --train data/train --test data/test --steps 1500 \
        --seeds 0,1 [--only "NAME" "NAME"] --json docs/results/ablations.json > docs/ablations.md

Every variant uses the shipped model's map settings (128 x 256, geometric layers, gradient
normals) and the cpu preset; the seed sets the network's initial weights and the order of the
training scans. Networks are compared without the refinement head (it would hide differences
between cell labels) with both unprojection rules. F1 is reported at the fixed threshold 0.5 and
at each variant's best threshold (so a variant is not judged by its calibration), and the gap to
ray-path attention comes with a paired bootstrap interval over test scans (a gap inside it could
be the choice of test scans alone). Each variant and seed takes about steps x 0.5 s on 2 cores.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from cli.inputs import labelled_files
from model.checkpoint import ModelBundle
from model.clean import set_cpu_threads
from model.config import PipelineConfig
from model.evaluation import bootstrap_f1_difference, metrics_from_counts, point_metrics, pr_curve
from model.inference import score_points
from model.network import NetworkConfig, VirtualPointNet
from model.training import TrainConfig, network_sample, predict_cells, prepare_sample, train_network
from model.unprojection import unproject_nearest_sampled

BASE = dict(height=128, width=256, normals="gradient", layer_scheme="geometric")
REFERENCE = "ray-path-aware (ours)"
RULES = ("eq5", "nearest_sampled")
VARIANTS = {
    # Table 2a
    "naive interval projection": (dict(projection="interval"), {}),
    "convolutions only (no attention)": ({}, dict(attention="none")),
    "horizontal window": ({}, dict(attention="h_window")),
    "horizontal + vertical window": ({}, dict(attention="hv_window")),
    "global (at low resolution)": ({}, dict(attention="global")),
    "ray-path-aware (ours)": ({}, {}),
    # Table 2b
    "normals: 3D PCA": (dict(normals="pca"), {}),
    "normal noise [0, 3] deg": (dict(normal_noise_deg=3.0), {}),
    "normal noise [0, 6] deg": (dict(normal_noise_deg=6.0), {}),
    "normal noise [0, 9] deg": (dict(normal_noise_deg=9.0), {}),
    "10 % outlier normals": (dict(normal_outliers=0.1), {}),
    "20 % outlier normals": (dict(normal_outliers=0.2), {}),
    # What the cpu preset gives up for its speed (not in the paper's tables): its blocks start at
    # half the map's resolution, and every 4 of the 32 layers share one token.
    "blocks at the map's resolution (stem stride 1)": ({}, dict(stem_stride=1)),
    "one token a layer (layer group 1)": ({}, dict(layer_group=1)),
}


def run_variant(name, pipeline_overrides, network_overrides, seed, train_paths: list[Path], test_paths: list[Path],
                steps: int, layers: str, log, fit_paths: list[Path] | None = None) -> dict:
    """Train one variant from scratch with `seed`; its test figures, with per-scan counts, and
    with `fit_paths` (scans it trained on) its nearest-sampled figures there: how well it fits."""
    pipeline = PipelineConfig(**{**BASE, "layer_scheme": layers, **pipeline_overrides})
    torch.manual_seed(seed)   # the initial weights
    network = VirtualPointNet(NetworkConfig.preset("cpu", **network_overrides))
    levels = network.config.path_levels
    train = [network_sample(prepare_sample(p, pipeline, levels)) for p in train_paths]
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        config = TrainConfig(steps=steps, validate_every=steps, checkpoint_every=steps, seed=seed)
        train_network(network, train, [], pipeline, config, Path(tmp) / "state.ckpt", log)
    seconds = time.perf_counter() - started
    del train
    bundle = ModelBundle(name, pipeline, network).eval()
    result = {"name": name, "seed": seed, "seconds": seconds, "scans": [p.stem for p in test_paths]}
    labels, scores = [], {rule: [] for rule in RULES}
    ceiling = []
    for path in test_paths:
        sample, by_rule = judged_scan(bundle, pipeline, levels, path, RULES)
        labels.append(sample.labels)
        for rule in RULES:
            scores[rule].append(by_rule[rule])
        ceiling.append(unproject_nearest_sampled(sample.prepared.layer_map, sample.cells) >= 0.5)
    for rule in RULES:
        per_scan = [point_metrics(l, s >= 0.5) for l, s in zip(labels, scores[rule])]
        curve = pr_curve(np.concatenate(labels), np.concatenate(scores[rule]))
        result[rule] = {**metrics_from_counts(*(sum(m[k] for m in per_scan) for k in ("tp", "fp", "fn")),
                                              sum(m["points"] for m in per_scan)),
                        "best": max(curve, key=lambda point: point["f1"]),
                        "per_scan": [[m["tp"], m["fp"], m["fn"]] for m in per_scan]}
    result["ceiling_nearest_sampled"] = point_metrics(np.concatenate(labels), np.concatenate(ceiling))
    if fit_paths:
        fit = [judged_scan(bundle, pipeline, levels, path, ("nearest_sampled",)) for path in fit_paths]
        result["fit_nearest_sampled"] = point_metrics(np.concatenate([sample.labels for sample, _ in fit]),
                                                      np.concatenate([s["nearest_sampled"] >= 0.5 for _, s in fit]))
    return result


def judged_scan(bundle: ModelBundle, pipeline: PipelineConfig, levels: list[int], path: Path, rules) -> tuple:
    """(the prepared sample of `path`, {rule: its points' scores}) for the trained `bundle`."""
    sample = prepare_sample(path, pipeline, levels)
    prob, cell_feats = predict_cells(bundle, sample.prepared)
    return sample, {rule: score_points(bundle, sample.prepared, prob, cell_feats, rule) for rule in rules}


def pooled_over_seeds(runs: list[dict], rule: str) -> tuple[dict, np.ndarray]:
    """The rule's metrics with every seed's test points pooled, and the (scans, 3) counts behind them."""
    counts = np.sum([np.asarray(run[rule]["per_scan"]) for run in runs], axis=0)
    tp, fp, fn = counts.sum(0)
    return metrics_from_counts(int(tp), int(fp), int(fn), sum(run[rule]["points"] for run in runs)), counts


def report(results: dict[str, list[dict]], args) -> None:
    print(f"Every variant: cpu preset, {BASE['height']} x {BASE['width']}, {args.layers} layers, {args.steps} steps "
          f"from scratch on {args.train}, seeds {args.seeds}, tested on {args.test}. F1 pooled over points "
          f"(and over seeds); per-seed F1 in brackets; threshold 0.5 unless 'best'.\n")
    print("| variant | F1 nearest sampled [per seed] | P / R | best-threshold F1 | F1 Eq. 5 | "
          f"gap to ray-path (95 % bootstrap over scans) | ceiling F1 | train s | F1 on --fit scans |")
    print("|---|---|---|---|---|---|---|---|---|")
    reference = results.get(REFERENCE)
    for name, runs in results.items():
        near, counts = pooled_over_seeds(runs, "nearest_sampled")
        eq5, _ = pooled_over_seeds(runs, "eq5")
        seeds = ", ".join(f"{run['nearest_sampled']['f1']:.3f}" for run in runs)
        best = np.mean([run["nearest_sampled"]["best"]["f1"] for run in runs])
        gap = "-"
        if reference is not None and name != REFERENCE and len(reference) == len(runs):
            _, reference_counts = pooled_over_seeds(reference, "nearest_sampled")
            difference, low, high = bootstrap_f1_difference(counts, reference_counts)
            gap = f"{difference:+.3f} [{low:+.3f}, {high:+.3f}]"
        print(f"| {name} | {near['f1']:.3f} [{seeds}] | {near['precision']:.3f} / {near['recall']:.3f} | "
              f"{best:.3f} | {eq5['f1']:.3f} | {gap} | {runs[0]['ceiling_nearest_sampled']['f1']:.3f} | "
              f"{np.mean([run['seconds'] for run in runs]):.0f} | {fit_f1(runs)} |", flush=True)


def fit_f1(runs: list[dict]) -> str:
    """The runs' nearest-sampled F1 on the scans they trained on (--fit), per seed; - if not measured."""
    fits = [run["fit_nearest_sampled"]["f1"] for run in runs if "fit_nearest_sampled" in run]
    return ", ".join(f"{f:.3f}" for f in fits) or "-"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--train", type=Path, default=Path("data/train"))
    parser.add_argument("--test", type=Path, default=Path("data/test"))
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--seeds", default="0", help="comma-separated training seeds (default 0)")
    parser.add_argument("--layers", default="geometric", choices=["geometric", "uniform"])
    parser.add_argument("--only", nargs="+", help="variant names (some hold commas: one quoted name each)")
    parser.add_argument("--json", type=Path, help="write every run's figures here, after each run; a run "
                                                  "already in it (same settings) is not run again")
    parser.add_argument("--report", type=Path, help="only print the table of a JSON written before")
    parser.add_argument("--fit", type=Path, help="scans among --train to score each variant on too: how "
                                                 "well it fits what it trained on")
    args = parser.parse_args()
    set_cpu_threads()
    seeds = [int(s) for s in args.seeds.split(",")]

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    if args.report:
        saved = json.loads(args.report.read_text())
        args.steps, args.seeds, args.layers = saved["steps"], saved["seeds"], saved["layers"]
        args.train, args.test = saved["train"], saved["test"]
        report(saved["results"], args)
        return
    names = [n.strip() for n in args.only] if args.only else list(VARIANTS)
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        parser.error(f"unknown variants {unknown}; choose from {list(VARIANTS)}")
    results: dict[str, list[dict]] = {}
    settings = {"steps": args.steps, "layers": args.layers, "train": str(args.train), "test": str(args.test)}
    if args.json and args.json.exists():   # resume: keep the runs of the same settings, skip them
        saved = json.loads(args.json.read_text())
        if {k: saved.get(k) for k in settings} != settings:
            parser.error(f"{args.json} holds runs of other settings; choose another --json")
        results = saved["results"]
    for name in names:
        for seed in seeds:
            if any(run["seed"] == seed for run in results.get(name, [])):
                log(f"== {name}, seed {seed}: in {args.json} already")
                continue
            log(f"== {name}, seed {seed}")
            results.setdefault(name, []).append(run_variant(
                name, *VARIANTS[name], seed, labelled_files([args.train]), labelled_files([args.test]),
                args.steps, args.layers, log, labelled_files([args.fit]) if args.fit else None))
            if args.json:   # after every run: a session cut short keeps what has finished
                done_seeds = sorted({run["seed"] for runs in results.values() for run in runs})
                args.json.write_text(json.dumps({**settings, "seeds": ",".join(map(str, done_seeds)),
                                                 "results": results}, indent=1))
    report(results, args)


if __name__ == "__main__":
    main()
