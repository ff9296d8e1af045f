"""Write a copy of a model file that holds another model's heads as a further head set, the weights
unchanged: both sets judge the one network's map, and the rules "refined" and "voted" average
their scores (model/checkpoint.py, HeadSet; docs/RESULTS.md, "Two head sets in one model file").

    PYTHONPATH=. .venv/bin/python scripts/add_head_set.py runs/cpu_v44.pt runs/v41c.pt \
        -o runs/cpu_v45_sets.pt --name vpr-cpu-v45

The other model must hold the same network, weight for weight (its heads were trained on that
network's cell features), and prepare maps the same way. Its threshold and region gate are not
read: the copy keeps the first model's (scripts/set_region_gate.py sets them for the mean).
"""
import argparse
from dataclasses import replace
from pathlib import Path

import torch

from model.checkpoint import HEAD_NAMES, HeadSet, load_bundle, save_bundle

# What may differ between the two models' settings: how their final scores are turned into labels.
OWN_SETTINGS = {"threshold", "region_gate"}


def differences(first, other) -> list[str]:
    """Why `other`'s heads cannot judge `first`'s map (empty where they can)."""
    problems = []
    if first.network.config != other.network.config:
        problems.append("the networks differ in shape")
    else:
        theirs = other.network.state_dict()
        changed = [name for name, weight in first.network.state_dict().items() if not torch.equal(weight, theirs[name])]
        if changed:
            problems.append(f"the networks' weights differ ({len(changed)} tensors, first {changed[0]})")
    mine, yours = first.pipeline.model_dump(), other.pipeline.model_dump()
    settings = sorted(key for key in mine if key not in OWN_SETTINGS and mine[key] != yours.get(key))
    if settings:
        problems.append(f"the map settings differ: {', '.join(settings)}")
    return problems


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, help="the model whose network, settings and heads come first")
    parser.add_argument("other", type=Path, help="the model whose heads are added (one head set)")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--name", required=True, help="the copy's model name: it scores differently")
    args = parser.parse_args()
    first, other = load_bundle(args.model), load_bundle(args.other)
    if other.more_heads:
        raise SystemExit(f"error: {args.other} holds {1 + len(other.more_heads)} head sets; add one set at a time")
    problems = differences(first, other)
    if problems:
        raise SystemExit(f"error: {args.other}'s heads cannot judge {args.model}'s map: {'; '.join(problems)}")
    added = HeadSet(**{name: getattr(other, name) for name in HEAD_NAMES},
                    metadata={"from": {"model": other.name, "sha256": other.sha256}, **other.metadata})
    try:
        copy = replace(first, name=args.name, more_heads=(*first.more_heads, added),
                       metadata={**first.metadata, "head_sets_from": [
                           *first.metadata.get("head_sets_from", [{"model": first.name, "sha256": first.sha256}]),
                           {"model": other.name, "sha256": other.sha256}]})
    except ValueError as error:   # the heads present differ (one has an intensity vote, the other not)
        raise SystemExit(f"error: {error}")
    print(args.output, save_bundle(copy, args.output))


if __name__ == "__main__":
    main()
