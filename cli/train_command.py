"""`vpr train` (a model from scratch) and `vpr finetune` (adapt a model to a firm's own labelled scans).

Both train the network on cell labels, then the refinement head on point labels, optionally the
neighbourhood vote on the head's scores (--vote), and validate."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cli.inputs import labelled_files
from model.errors import ScanInputError

def register(subparsers) -> None:
    train = subparsers.add_parser("train", help="train a model on labelled scans",
                                  description="Train the network and the refinement head on labelled scans "
                                              "(3DRN layout .npy/.txt N x 4, or PLY with a label property).")
    _common(train)
    train.add_argument("--preset", default="cpu", choices=["cpu", "paper"])
    train.add_argument("--height", type=int, default=128, help="ERP rows (default 128)")
    train.add_argument("--width", type=int, default=256, help="ERP columns (default 256)")
    train.add_argument("--normals", default="gradient", choices=["pca", "gradient"])
    train.add_argument("--layers", default="geometric", choices=["geometric", "uniform"],
                       help="spacing of the L reference distances: geometric from 2 m to 160 m (default; "
                            "finer near the scanner, where indoor ghosts are) or the paper's uniform 5 m")
    train.add_argument("--init", type=Path, help="start from this model file's network weights")
    train.add_argument("--steps", type=int, default=2000)
    train.add_argument("--name", default="vpr-cpu")
    train.set_defaults(func=run_train)

    finetune = subparsers.add_parser("finetune", help="adapt a trained model to your labelled scans",
                                     description="Continue training a model (its preset and map settings "
                                                 "are kept) on your own labelled scans.")
    _common(finetune)
    finetune.add_argument("--model", type=Path, help="model to adapt (default: the installed model)")
    finetune.add_argument("--steps", type=int, default=500)
    finetune.add_argument("--lr", type=float, default=5e-5, help="learning rate (default 5e-5, half the pre-training's)")
    finetune.add_argument("--name", help="name of the adapted model (default: BASE-finetuned)")
    finetune.set_defaults(func=run_finetune)


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--train", type=Path, nargs="+", required=True, help="labelled scans or directories")
    parser.add_argument("--val", type=Path, nargs="+", help="validation scans or directories")
    parser.add_argument("--refine", type=Path, nargs="+",
                        help="scans for the refinement head (default: --train). Scans the network never saw "
                             "are better: on its own training scans the network is over-confident and the "
                             "head learns to trust it")
    parser.add_argument("--vote", type=Path, nargs="+",
                        help="scans for the neighbourhood vote, trained after the head on its scores; the "
                             "model's rule is then voted (default: no vote, rule refined). Scans neither the "
                             "network nor the head saw: on those the head is better than anywhere else")
    parser.add_argument("--vote-steps", type=int, default=4000)
    parser.add_argument("-o", "--output", type=Path, required=True, help="model file to write")
    parser.add_argument("--refine-steps", type=int, default=1500)
    parser.add_argument("--refine-hidden", type=int, default=48, help="the refinement head's width")
    parser.add_argument("--refine-activation", default="gelu", choices=["gelu", "relu"],
                        help="the refinement head's activation (relu: about half the head's MLP time)")
    parser.add_argument("--lr-schedule", default="cosine", choices=["cosine", "constant"],
                        help="cosine: decay the learning rate to 5 %% of its start over the steps (default)")
    parser.add_argument("--stop-after", type=int, metavar="STEP",
                        help="end the run after this step, the rate still decaying over --steps (the first "
                             "part of a longer run; run again without it to go on)")
    parser.add_argument("--checkpoint", type=Path, help="resumable training state (default: OUTPUT.ckpt)")
    parser.add_argument("--snapshot-every", type=int, default=0, metavar="STEPS",
                        help="also keep the network's weights every STEPS steps, in CHECKPOINT.snapshots/, "
                             "to choose among afterwards (scripts/select_snapshot.py); default: never")
    parser.add_argument("--cache-dir", type=Path,
                        help="where prepared maps are kept between runs (default: $XDG_CACHE_HOME/vpr/maps, "
                             "else ~/.cache/vpr/maps); a scan is prepared once, then loaded when a step draws it")
    parser.add_argument("--cache-max-gb", type=float,
                        help="size limit of the map cache; least recently used maps are evicted (default: "
                             "half of the disk's free space plus the cache's own, at most 20)")
    parser.add_argument("--no-cache", action="store_true",
                        help="prepare every scan into memory instead (the training set must fit in RAM)")
    parser.add_argument("--log-json", metavar="FILE",
                        help="append the training history as JSON lines (one per validation interval) to FILE, "
                             "'-' for stdout (default: CHECKPOINT.jsonl)")
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="no progress display and no messages on stderr (warnings and errors still)")


def _fit(args, pipeline, network, config, name: str) -> int:
    import json

    from model.checkpoint import save_bundle
    from model.map_cache import GB, MapCache
    from model.progress import Progress
    from model.training import fit

    train = labelled_files(args.train)
    if not train:
        raise ScanInputError("no labelled scans in --train")
    refine = labelled_files(args.refine) or train
    if args.cache_max_gb is not None and args.cache_max_gb < 0:
        raise ScanInputError("--cache-max-gb must be 0 or more")

    progress = None if args.quiet else Progress(sys.stderr)

    def log(message: str) -> None:
        if progress is not None:
            progress.message(message)

    def warn(message: str) -> None:
        if progress is not None:
            progress.message(message)
        else:
            print(message, file=sys.stderr, flush=True)

    checkpoint = args.checkpoint or args.output.with_suffix(".ckpt")
    cache = None
    if not args.no_cache:
        try:
            cache = MapCache(args.cache_dir, None if args.cache_max_gb is None else int(args.cache_max_gb * GB), warn)
            log(f"map cache {cache.directory} (limit {cache.max_bytes / GB:.1f} GB)")
        except OSError as error:   # a read-only home, a full disk: train as before, from memory
            warn(f"warning: no map cache ({error}); every scan is prepared into memory")
    json_target = args.log_json or f"{checkpoint}.jsonl"
    json_file = sys.stdout if json_target == "-" else open(json_target, "a", encoding="utf-8")

    def record(entry: dict) -> None:
        json_file.write(json.dumps(entry) + "\n")
        json_file.flush()

    try:
        bundle = fit(train, labelled_files(args.val), refine, pipeline, network, config, checkpoint, name, log,
                     cache=cache, progress=progress, record=record, vote_paths=labelled_files(args.vote))
    finally:
        if json_file is not sys.stdout:
            json_file.close()
    digest = save_bundle(bundle, args.output)
    log(f"wrote {args.output} (sha256 {digest[:12]})")
    return 0


def _train_config(args: argparse.Namespace, **extra):
    """The TrainConfig of `vpr train` and `vpr finetune`'s shared options (and `extra`)."""
    from model.training import TrainConfig

    if args.stop_after is not None and args.stop_after < 1:
        raise ScanInputError(f"--stop-after must be a step of 1 or more, not {args.stop_after}")
    return TrainConfig(steps=args.steps, refine_steps=args.refine_steps, refine_hidden=args.refine_hidden,
                       refine_activation=args.refine_activation, vote_steps=args.vote_steps,
                       lr_schedule=args.lr_schedule, snapshot_every=args.snapshot_every,
                       stop_after=args.stop_after, **extra)


def run_train(args: argparse.Namespace) -> int:
    import torch

    from model.checkpoint import load_bundle
    from model.clean import set_cpu_threads
    from model.config import PipelineConfig
    from model.network import NetworkConfig, VirtualPointNet

    set_cpu_threads()
    torch.manual_seed(0)
    network = VirtualPointNet(NetworkConfig.preset(args.preset))
    if args.init:
        network.load_state_dict(load_bundle(args.init).network.state_dict())
    pipeline = PipelineConfig(height=args.height, width=args.width, normals=args.normals, layer_scheme=args.layers)
    return _fit(args, pipeline, network, _train_config(args), args.name)


def run_finetune(args: argparse.Namespace) -> int:
    import torch

    from model.checkpoint import load_bundle, require_one_head_set
    from model.clean import set_cpu_threads

    set_cpu_threads()
    torch.manual_seed(0)
    base = require_one_head_set(load_bundle(args.model), "vpr finetune")
    base.network.train()
    config = _train_config(args, lr=args.lr)
    if base.vote is not None and not args.vote and not args.quiet:
        # The vote learned how the old head's scores relate to labels; the head is trained anew.
        print(f"note: {base.name}'s neighbourhood vote is not kept (it was trained on the old head's scores); "
              "give --vote SCANS to train one for the adapted model", file=sys.stderr, flush=True)
    return _fit(args, base.pipeline, base.network, config, args.name or f"{base.name}-finetuned")
