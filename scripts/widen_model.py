"""Write a model file whose network is a trained one widened (model/widen.py), to fine-tune on.

    PYTHONPATH=. .venv/bin/python scripts/widen_model.py runs/cpu_v13.pt -o runs/v13_x2.pt --factor 2
    .venv/bin/vpr finetune --model runs/v13_x2.pt --train ... -o runs/net_x2.pt

The heads are not kept: they read the network's last tokens, which are now `factor` times as many,
and the heads trained on the narrow network's scores would be wrong for the wide one's anyway.
`vpr finetune` trains a refinement head; scripts/retrain_head.py and train_vote.py the shipped ones.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from model.checkpoint import ModelBundle, load_bundle, save_bundle
from model.widen import widen_network


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, help="the model file whose network is widened")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--factor", type=int, default=2, help="copies of each channel (default 2)")
    parser.add_argument("--noise", type=float, default=0.01,
                        help="noise on the copies, relative to each weight tensor's spread, so that they "
                             "train apart (default 0.01)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--name", help="the output's name (default: NAME-xFACTOR)")
    args = parser.parse_args()

    base = load_bundle(args.model)
    network = widen_network(base.network, factor=args.factor, noise=args.noise, seed=args.seed)
    # The training settings go on (retrain_head.py reads them); the heads' records do not apply.
    metadata = {key: value for key, value in base.metadata.items() if key == "train_config"}
    metadata["widened_from"] = {"model": base.name, "sha256": base.sha256, "factor": args.factor,
                                "noise": args.noise, "seed": args.seed}
    # Without heads the file can only unproject by a cell rule: the network alone, as training validates it.
    pipeline = base.pipeline.model_copy(update={"unprojection": "nearest_sampled", "threshold": 0.5})
    bundle = ModelBundle(name=args.name or f"{base.name}-x{args.factor}", pipeline=pipeline,
                         network=network, metadata=metadata)
    digest = save_bundle(bundle, args.output)
    parameters = sum(p.numel() for p in network.parameters())
    print(f"wrote {args.output} (sha256 {digest[:12]}): {network.config.channels}, {parameters:,} parameters")


if __name__ == "__main__":
    main()
