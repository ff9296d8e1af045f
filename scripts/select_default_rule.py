"""Install a trained model (default runs/cpu_v6.pt) as the default: the rule and threshold with the best validation F1 (measured here).

    .venv/bin/python scripts/select_default_rule.py runs/cpu_v8.pt --val data/val data/rr_val

`-o FILE` writes the model with its rule there instead of installing it (a candidate, so that two
candidates' scripts can run side by side without taking turns at the default's file).
"""
import argparse, json
from pathlib import Path
from cli.inputs import labelled_files
from model.checkpoint import load_bundle, save_bundle, DEFAULT_MODEL
from model.clean import set_cpu_threads
from model.training import calibrate_threshold, evaluate_bundle, prepare_sample
parser = argparse.ArgumentParser()
parser.add_argument("model", type=Path, nargs="?", default=Path("runs/cpu_v6.pt"))
parser.add_argument("--val", type=Path, nargs="+", default=[Path("data/val")], help="validation scans or directories")
parser.add_argument("-o", "--output", type=Path, default=DEFAULT_MODEL, help=f"default: install it ({DEFAULT_MODEL})")
args = parser.parse_args()
set_cpu_threads()
b = load_bundle(args.model)
val = [prepare_sample(path, b.pipeline, b.network.config.path_levels) for path in labelled_files(args.val)]
choices = {}
for rule in b.available_rules():
    b.pipeline = b.pipeline.model_copy(update={"unprojection": rule})
    choices[rule] = calibrate_threshold(b, val)
    print(rule, choices[rule])
rule = max(choices, key=lambda r: choices[r][1]["f1"])
threshold, best = choices[rule]
b.pipeline = b.pipeline.model_copy(update={"unprojection": rule, "threshold": threshold})
b.metadata["selection"] = {"rule": rule, "threshold": threshold,
                           "validation_best": {r: c[1] for r, c in choices.items()}}
b.metadata["validation"] = evaluate_bundle(b, val)
print(rule, threshold, json.dumps({k: round(v["f1"], 4) for k, v in b.metadata["validation"].items()}))
print(save_bundle(b, args.output))
