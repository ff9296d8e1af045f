"""`vpr train`: train the network, then the refinement head, on labelled scans (3DRN .npy)."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser("train", help="train a model on labelled scans (3DRN layout .npy)")
    parser.add_argument("--train", type=Path, required=True, help="directory of training scans (*.npy, N x 4)")
    parser.add_argument("--val", type=Path, help="directory of validation scans")
    parser.add_argument("-o", "--output", type=Path, required=True, help="model file to write")
    parser.add_argument("--preset", default="cpu", choices=["cpu", "paper"])
    parser.add_argument("--height", type=int, default=128)
    parser.add_argument("--width", type=int, default=256)
    parser.add_argument("--normals", default="gradient", choices=["pca", "gradient"])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--refine-steps", type=int, default=1500)
    parser.add_argument("--checkpoint", type=Path, help="resumable training state (default: OUTPUT.ckpt)")
    parser.add_argument("--name", default="vpr-cpu")
    parser.add_argument("--init", type=Path, help="start from this model file's network weights")
    parser.set_defaults(func=run)


def _scans(directory: Path) -> list[Path]:
    paths = sorted(p for p in directory.glob("*.npy") if not p.name.endswith(".intensity.npy"))
    if not paths:
        from model.errors import ScanInputError
        raise ScanInputError(f"no labelled scans (*.npy, N x 4) in {directory}")
    return paths


def run(args: argparse.Namespace) -> int:
    import torch

    from model.checkpoint import ModelBundle, save_bundle
    from model.clean import set_cpu_threads
    from model.config import PipelineConfig
    from model.network import NetworkConfig, VirtualPointNet
    from model.training import (TrainConfig, evaluate_bundle, network_sample, prepare_sample,
                                train_network, train_refinement)

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    set_cpu_threads()
    torch.manual_seed(0)
    started = time.perf_counter()
    net_config = NetworkConfig.preset(args.preset)
    pipeline = PipelineConfig(height=args.height, width=args.width, normals=args.normals)
    pipeline.check_grid(net_config.path_levels[-1])
    config = TrainConfig(steps=args.steps, refine_steps=args.refine_steps)
    log("preparing scans")
    train_paths = _scans(args.train)
    train = [network_sample(prepare_sample(p, pipeline, net_config.path_levels)) for p in train_paths]
    val = [prepare_sample(p, pipeline, net_config.path_levels) for p in _scans(args.val)] if args.val else []
    log(f"{len(train)} training and {len(val)} validation scans prepared in {time.perf_counter() - started:.0f} s")
    network = VirtualPointNet(net_config)
    if args.init:
        from model.checkpoint import load_bundle

        network.load_state_dict(load_bundle(args.init).network.state_dict())
        log(f"network initialised from {args.init}")
    checkpoint = args.checkpoint or args.output.with_suffix(".ckpt")
    history = train_network(network, train, val, pipeline, config, checkpoint, log)
    log("training the refinement head")
    head = train_refinement(network, train_paths, pipeline, config, log)
    bundle = ModelBundle(args.name, pipeline.model_copy(update={"unprojection": "refined"}), network, head)
    bundle.metadata = {"train_scans": [s.name for s in train], "val_scans": [s.name for s in val],
                       "steps": config.steps, "history": history, "train_config": config.model_dump(),
                       "seconds": time.perf_counter() - started}
    if val:
        bundle.metadata["validation"] = evaluate_bundle(bundle.eval(), val)
        log(json.dumps(bundle.metadata["validation"], indent=1))
    digest = save_bundle(bundle, args.output)
    log(f"wrote {args.output} (sha256 {digest[:12]})")
    return 0
