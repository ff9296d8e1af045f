"""The paper's ablations (Table 2a: projection and attention; Table 2b: normals and their noise) on our
held-out synthetic scans, every variant trained from scratch with the same budget.

    .venv/bin/python -m bench.ablations --train data/train --test data/test \
        --steps 1500 [--only NAME,NAME] > docs/ablations.md

Networks are compared without the refinement head (it would hide differences between cell
labels); both unprojection rules are reported. Each variant takes about steps x 0.5 s on 2 cores.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch

from cli.inputs import labelled_files
from model.checkpoint import ModelBundle
from model.clean import set_cpu_threads
from model.config import PipelineConfig
from model.network import NetworkConfig, VirtualPointNet
from model.training import TrainConfig, evaluate_bundle, network_sample, prepare_sample, train_network

BASE = dict(height=128, width=256, normals="gradient")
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
}


def run_variant(name, pipeline_overrides, network_overrides, args, log) -> dict:
    pipeline = PipelineConfig(**{**BASE, **pipeline_overrides})
    network = VirtualPointNet(NetworkConfig.preset("cpu", **network_overrides))
    levels = network.config.path_levels
    torch.manual_seed(0)
    train = [network_sample(prepare_sample(p, pipeline, levels)) for p in labelled_files([args.train])]
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        config = TrainConfig(steps=args.steps, validate_every=args.steps, checkpoint_every=args.steps)
        train_network(network, train, [], pipeline, config, Path(tmp) / "state.ckpt", log)
    seconds = time.perf_counter() - started
    del train
    test = [prepare_sample(p, pipeline, levels) for p in labelled_files([args.test])]
    figures = evaluate_bundle(ModelBundle(name, pipeline, network).eval(), test, rules=("eq5", "nearest_sampled"))
    return {"name": name, "seconds": seconds, **figures}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--train", type=Path, default=Path("data/train"))
    parser.add_argument("--test", type=Path, default=Path("data/test"))
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--only", help="comma-separated variant names")
    args = parser.parse_args()
    set_cpu_threads()
    names = [n.strip() for n in args.only.split(",")] if args.only else list(VARIANTS)

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    print(f"Every variant: cpu preset, {BASE['height']} x {BASE['width']}, {args.steps} steps from scratch on "
          f"{args.train}, tested on {args.test}; F1 pooled over points.\n")
    print("| variant | F1 (Eq. 5) | F1 (nearest sampled) | P / R (nearest sampled) | ceiling F1 (nearest sampled) | train s |")
    print("|---|---|---|---|---|---|")
    for name in names:
        result = run_variant(name, *VARIANTS[name], args, log)
        near = result["nearest_sampled"]
        print(f"| {name} | {result['eq5']['f1']:.3f} | {near['f1']:.3f} | {near['precision']:.3f} / "
              f"{near['recall']:.3f} | {result['ceiling_nearest_sampled']['f1']:.3f} | {result['seconds']:.0f} |",
              flush=True)


if __name__ == "__main__":
    main()
