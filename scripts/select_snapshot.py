"""Keep the network snapshot of a training run with the best mean of the validation groups' F1.

    .venv/bin/vpr finetune ... -o runs/net_v9.pt --snapshot-every 500
    PYTHONPATH=. .venv/bin/python scripts/select_snapshot.py runs/net_v9.pt -o runs/net_v9_kept.pt

A run keeps the network of its best validation step by F1 pooled over all validation scans,
which the group with the most ghosts decides; here each group (cli.inputs.DEFAULT_VALIDATION_GROUPS:
the ordinary kinds, free-standing reflectors, unseen geometry) weighs the same. Each snapshot's
network is scored alone (nearest sampled range), by default at threshold 0.5 as during training;
`--score best-f1` takes each group's best pooled F1 over thresholds 0.30-0.90 instead. The heads
trained on the kept network set its threshold anew, so a network that is only calibrated
differently is no worse: at 0.5, neighbouring snapshots of one run differed mostly in precision
(docs/RESULTS.md, "Rooms"). `--flip-average` scores each network averaged over the map and its
mirror image (PipelineConfig.flip_average) and keeps that setting in the output.
`--reflector-free NAME=DIR` (scans without ghosts, e.g. bare rooms) drops every snapshot whose
network alone, at 0.5, removes more than `--max-removed` per cent of the group's points: F1 cannot
weigh scans without ghosts, and one run's snapshots 100 steps apart removed 0.002 % and 9.5 % of
the same bare rooms (docs/RESULTS.md, "A threshold-free snapshot choice"); where none is within
the limit, `--if-none least-removed` keeps the one whose worst group loses the least. The output is
the run's model file with the kept network; its head still needs training on it
(scripts/retrain_head.py). `--average N` adds, for every N consecutive snapshots, the mean of
their weights as one more candidate (model/weight_average.py), judged by the same rule; an
average's entry has the last step of its window as its step and lists the steps it averaged.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from cli.inputs import DEFAULT_VALIDATION_GROUPS, validation_group
from model.checkpoint import load_bundle, save_bundle
from model.clean import set_cpu_threads
from model.evaluation import point_metrics
from model.weight_average import mean_weights
from model.training import SampleLoader, best_threshold_point, network_point_scores, snapshot_dir, validate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, help="the run's model file (its map settings and metadata are kept)")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--snapshots", type=Path, help="default: the run's MODEL.snapshots/")
    parser.add_argument("--min-step", type=int, default=0, help="only snapshots from this step on")
    parser.add_argument("--group", action="append", help=f"NAME=DIR or NAME=DIR/* (default: {' '.join(DEFAULT_VALIDATION_GROUPS)})")
    parser.add_argument("--with-run-best", action="store_true",
                        help="also the run's own network (its best pooled validation step), which often "
                             "falls between snapshots")
    parser.add_argument("--average", type=int, default=0, metavar="N",
                        help="also the mean weights of every N consecutive snapshots (0: none)")
    parser.add_argument("--score", choices=SCORES, default="f1",
                        help="f1: each group's pooled F1 at 0.5; best-f1: at its best threshold in 0.30-0.90")
    parser.add_argument("--flip-average", action="store_true",
                        help="score and keep the network averaged over the map and its mirror image")
    parser.add_argument("--reflector-free", action="append", default=[],
                        help="NAME=DIR or NAME=DIR/*: scans without ghosts, a limit on what a snapshot may remove")
    parser.add_argument("--max-removed", type=float, default=0.2,
                        help="per cent of a --reflector-free group's points a snapshot may remove (default 0.2)")
    parser.add_argument("--if-none", choices=("fail", "least-removed"), default="fail",
                        help="where no snapshot is within --max-removed: write nothing (fail), or keep the "
                             "snapshot whose worst reflector-free group loses the least (least-removed)")
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model)
    directory = args.snapshots or snapshot_dir(args.model.with_suffix(".ckpt"))
    # Only the snapshots from --min-step on are read (each is a whole network's weights).
    candidates = {step: torch.load(path, weights_only=True) for step, path in
                  ((int(path.stem.removeprefix("step_")), path) for path in sorted(directory.glob("step_*.pt")))
                  if step >= args.min_step}
    run_step = run_best_step(bundle) if args.with_run_best else -1
    if run_step >= args.min_step:
        candidates.setdefault(run_step, {k: v.clone() for k, v in bundle.network.state_dict().items()})
    candidates = dict(sorted(candidates.items()))
    if not candidates:
        raise SystemExit(f"no snapshots (step_*.pt) in {directory}")
    if args.average < 0 or args.average == 1:
        raise SystemExit(f"--average {args.average}: give 2 or more consecutive snapshots to average, or 0")
    # Keyed by the steps a candidate's weights average: a single snapshot is (step,).
    candidates = {(step,): weights for step, weights in candidates.items()}
    singles = sorted(candidates)
    for start in range(len(singles) - args.average + 1 if args.average else 0):
        window = singles[start:start + args.average]
        candidates[sum(window, ())] = mean_weights([candidates[key] for key in window])
    if args.flip_average:
        bundle.pipeline = bundle.pipeline.model_copy(update={"flip_average": True})
    pipeline = bundle.pipeline.model_copy(update={"threshold": 0.5})
    loader = SampleLoader(pipeline, bundle.network.config.path_levels, None)
    groups = {name: [loader.load(path) for path in paths]
              for name, paths in (validation_group(spec) for spec in (args.group or DEFAULT_VALIDATION_GROUPS))}
    clean = {name: [loader.load(path) for path in paths]
             for name, paths in (validation_group(spec) for spec in args.reflector_free)}
    def score_groups(entry: dict) -> None:
        """The loaded network's F1 on every validation group, and their mean, into `entry`."""
        entry["groups"] = {name: group_score(bundle.network, samples, pipeline, args.score)
                           for name, samples in groups.items()}
        entry["mean_f1"] = float(np.mean(list(entry["groups"].values())))

    scored = []
    print("| step | " + " | ".join([*groups, "mean", *(f"{name} removed" for name in clean)]) + " |\n|---|"
          + "---|" * (len(groups) + 1 + len(clean)))
    for steps, weights in candidates.items():
        step = steps[-1]
        bundle.network.load_state_dict(weights)
        # The reflector-free groups first: a snapshot that cannot be kept is not scored (the
        # validation groups cost several times more than the bare rooms).
        removed = {name: removed_percent(bundle.network, samples, pipeline) for name, samples in clean.items()}
        eligible = all(v <= args.max_removed for v in removed.values())
        entry = {"step": step, "groups": {}, "mean_f1": None, "removed_percent": removed, "eligible": eligible}
        if len(steps) > 1:
            entry["averaged_steps"] = list(steps)
        if eligible:
            score_groups(entry)
        scored.append(entry)
        shown = ([f"{v:.3f}" for v in [*entry["groups"].values(), entry["mean_f1"]]] if eligible
                 else ["not scored"] * (len(groups) + 1))
        label = f"mean of {steps[0]}-{step}" if len(steps) > 1 else str(step)
        print(f"| {label} | " + " | ".join(shown) + " |" + "".join(f" {v:.3f} % |" for v in removed.values()), flush=True)
    eligible = [s for s in scored if s["eligible"]]
    rule = f"mean of the validation groups' {SCORES[args.score]}"
    if not eligible and args.if_none == "least-removed":
        # (Without reflector-free groups every snapshot is eligible, so this needs no guard.)
        # The runs with reflector-free limits swing 10-100x between neighbouring snapshots, so
        # one within every limit may not exist; the fallback is fixed before looking, not chosen
        # after (docs/RESULTS.md, vpr-cpu-v21 and v22).
        least = min(scored, key=lambda s: max(s["removed_percent"].values()))
        bundle.network.load_state_dict(candidates[candidate_key(least)])
        score_groups(least)
        print(f"no snapshot within {args.max_removed} % of every reflector-free group; step {least['step']} "
              f"loses the least at worst ({max(least['removed_percent'].values()):.3f} %)")
        eligible, rule = [least], "the least removed of the worst reflector-free group (none within the limit)"
    if not eligible:
        raise SystemExit(f"no snapshot removes at most {args.max_removed} % of every reflector-free group "
                         f"({', '.join(clean)}); nothing written")
    best = max(eligible, key=lambda s: s["mean_f1"])
    bundle.network.load_state_dict(candidates[candidate_key(best)])
    bundle.network.eval()
    bundle.metadata["kept_snapshot"] = {"step": best["step"], "averaged_steps": best.get("averaged_steps"), "rule": rule,
                                        "max_removed_percent": args.max_removed if clean else None,
                                        "snapshots": scored}
    kept = f"the mean of steps {best['averaged_steps']}" if "averaged_steps" in best else f"step {best['step']}"
    print(f"keeping {kept} (mean F1 {best['mean_f1']:.4f})")
    print(args.output, save_bundle(bundle, args.output))


def candidate_key(entry: dict) -> tuple[int, ...]:
    """A scored entry's key among the candidates: the steps its weights average."""
    return tuple(entry.get("averaged_steps", (entry["step"],)))


SCORES = {"f1": "F1 at 0.5", "best-f1": "best F1 over thresholds 0.30-0.90"}


def group_score(network, samples, pipeline, score: str) -> float:
    """One validation group's pooled F1 for the network alone: at the pipeline's threshold (0.5),
    or at the group's best threshold (`best-f1`)."""
    if score == "best-f1":
        return float(best_threshold_point(*network_point_scores(network, samples, pipeline))["f1"])
    return float(validate(network, samples, pipeline)["f1"])


def removed_percent(network, samples, pipeline) -> float:
    """The share of a group's real points (per cent, pooled; all of them in a reflector-free
    group) the network alone judges virtual at the pipeline's threshold (0.5): `vpr evaluate`'s
    "real removed"."""
    labels, scores = network_point_scores(network, samples, pipeline)
    predicted = np.concatenate(scores) >= pipeline.threshold
    return 100.0 * point_metrics(np.concatenate(labels), predicted)["real_removed_share"]


def run_best_step(bundle) -> int:
    """The step whose network a run's model file holds: its best pooled validation F1."""
    history = [entry for entry in bundle.metadata.get("history", []) if "f1" in entry]
    if not history:
        raise SystemExit("the run's model file records no validation history: its network's step is unknown")
    return int(max(history, key=lambda entry: entry["f1"])["step"])


if __name__ == "__main__":
    main()
