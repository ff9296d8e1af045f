"""Several finished models judging each point together: their per-point scores combined (the
mean, the median, the lowest), the threshold chosen on validation groups, every set scored at it
(docs/RESULTS.md, "Several models together").

    .venv/bin/python -m bench.ensemble runs/cpu_v11.pt runs/cpu_v13.pt model/weights/default.pt \
        --select val=data/val --select rr_val=data/rr_val ... --set test=data/test ... \
        --cache runs/ensemble --json docs/results/ensemble.json

Each model scores every scan once as `vpr evaluate` does (its own rule, the scan's intensity where
it has an intensity vote, the elevations it judges); the scores are cached per model and scan, so
every combination of the models is scored from the cache. A combination's threshold is the one
with the best mean F1 over the --select groups (each group pooled, the groups weighed alike);
each single model is also scored at its own calibrated threshold, as it ships. For a set without
ghosts (bare rooms) the figure that counts is the share of its points removed, and how many of
its scans lose more than the target's 0.2 %.

With --limit NAME=DIR (reflector-free validation scans, repeatable) every combination is also held
to the rule a single model ships by (model/threshold_rule.py, scripts/select_threshold.py): the best
F1 of the --select scans pooled together among the thresholds at which no --limit scan loses more
than 0.2 % (its `validation_mean_f1` is then that pooled F1); a combination no threshold keeps
within the limit is reported and not scored.
"""
from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

from cli.evaluate_command import model_scores_of_file, scan_files
from cli.inputs import scan_names, validation_group
from model.evaluation import point_metrics, pr_curve
from model.threshold_rule import DEFAULT_MAX_REMOVED_PERCENT, DEFAULT_THRESHOLDS, choose, threshold_rows

THRESHOLDS = np.round(np.arange(0.2, 0.801, 0.025), 3)
FREE_LIMIT_PERCENT = DEFAULT_MAX_REMOVED_PERCENT


def cached_scores(model: Path, set_name: str, paths: list[Path], cache: Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Labels and this model's scores of every scan of a set, computed once and kept in `cache`."""
    from model.checkpoint import load_bundle

    files = scan_files(paths)
    where = cache / model.stem / set_name
    bundle = None
    labels, scores = [], []
    for path, name in zip(files, scan_names(files)):
        label_file, score_file = where / f"{name}.labels.npy", where / f"{name}.scores.npy"
        if not score_file.exists():
            if bundle is None:
                bundle = load_bundle(model).eval()
            scan_labels, scan_scores = model_scores_of_file(path, bundle)
            where.mkdir(parents=True, exist_ok=True)
            np.save(label_file, scan_labels.astype(np.uint8))
            np.save(score_file, scan_scores.astype(np.float32))
        labels.append(np.load(label_file).astype(bool))
        scores.append(np.load(score_file))
    return labels, scores


def own_threshold(model: Path) -> float:
    from model.checkpoint import load_bundle

    return float(load_bundle(model).pipeline.threshold)


def set_figures(labels: list[np.ndarray], scores: list[np.ndarray], threshold: float,
                names: list[str] | None = None) -> dict:
    """Pooled metrics of one set at `threshold`, and per scan the share of real points removed
    (what the reflector-free target counts). With the scans' `names`, also which scans without a
    ghost lose more than the target, and how much (a set with ghosts holds some: test's
    no_reflector and symmetric scans), so that a comparison can name the scans newly over it."""
    pooled = point_metrics(np.concatenate(labels), np.concatenate(scores) >= threshold)
    shares = [100.0 * point_metrics(l, s >= threshold)["real_removed_share"] for l, s in zip(labels, scores)]
    figures = {**pooled, "scans": len(labels), "worst_scan_removed_percent": max(shares),
               "scans_over_limit": sum(share > FREE_LIMIT_PERCENT for share in shares)}
    if names is not None:
        figures["reflector_free_scans_over_limit"] = {
            name: round(share, 4) for name, share, scan_labels in zip(names, shares, labels)
            if share > FREE_LIMIT_PERCENT and not scan_labels.any()}
    return figures


# How the members' scores of one point become one: the mean; the median; the lowest (a point is
# removed only where every member would remove it at that threshold).
COMBINE = {"mean": lambda stacked: stacked.mean(axis=0), "median": lambda stacked: np.median(stacked, axis=0),
           "min": lambda stacked: stacked.min(axis=0)}


def combined(members: tuple[int, ...], per_model: list[list[np.ndarray]], how: str = "mean") -> list[np.ndarray]:
    """The members' scores combined by COMBINE[how], scan by scan."""
    return [COMBINE[how](np.stack([per_model[m][i] for m in members]))
            for i in range(len(per_model[members[0]]))]


def choose_threshold(select: dict[str, tuple[list, list[list[np.ndarray]]]], members: tuple[int, ...],
                     how: str = "mean") -> tuple[float, float]:
    """The threshold with the best mean of the groups' pooled F1 (the first of equals), and that mean."""
    curves = [pr_curve(np.concatenate(labels), np.concatenate(combined(members, per_model, how)), THRESHOLDS)
              for labels, per_model in select.values()]
    mean_f1 = np.mean([[point["f1"] for point in curve] for curve in curves], axis=0)
    best = int(np.argmax(mean_f1))
    return float(THRESHOLDS[best]), float(mean_f1[best])


def limit_rule_threshold(select: dict[str, tuple[list, list[list[np.ndarray]]]],
                         limit: dict[str, tuple[list, list[list[np.ndarray]]]], members: tuple[int, ...],
                         how: str = "mean") -> tuple[float | None, float | None]:
    """The combination's threshold by the validation limit rule, and the pooled validation F1 there;
    (None, None) where no threshold keeps every reflector-free scan within the limit."""
    val = [(scan_labels, scan_scores) for labels, per_model in select.values()
           for scan_labels, scan_scores in zip(labels, combined(members, per_model, how))]
    free = [scan_scores for _, per_model in limit.values() for scan_scores in combined(members, per_model, how)]
    chosen = choose(threshold_rows(val, free, DEFAULT_THRESHOLDS), DEFAULT_MAX_REMOVED_PERCENT)
    return (None, None) if chosen is None else (chosen["threshold"], chosen["f1"])


def figures_cell(name: str, figures: dict) -> str:
    """One set's figures in a line: F1 and precision, or for a reflector-free set what it loses."""
    if figures["virtual"] == 0:   # reflector-free: what it loses
        return (f"{name} removed {figures['real_removed_share'] * 100:.3f} % "
                f"({figures['scans_over_limit']} of {figures['scans']} scans over {FREE_LIMIT_PERCENT} %)")
    return f"{name} {figures['f1']:.3f} (P {figures['precision']:.3f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", type=Path, nargs="+")
    parser.add_argument("--select", action="append", required=True,
                        help="NAME=DIR or NAME=DIR/*: a validation group for the threshold")
    parser.add_argument("--set", action="append", required=True, help="NAME=DIR or NAME=DIR/*: a held-out set to score")
    parser.add_argument("--limit", action="append", default=[],
                        help="NAME=DIR or NAME=DIR/*: reflector-free validation scans for the limit rule")
    parser.add_argument("--cache", type=Path, default=Path("runs/ensemble"))
    parser.add_argument("--combine", default="mean,min", help=f"comma-separated, of {', '.join(COMBINE)}")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    from model.clean import set_cpu_threads

    set_cpu_threads()

    def load(name: str, paths: list[Path]) -> tuple[list, list[list[np.ndarray]]]:
        per_model = []
        for model in args.models:
            labels, scores = cached_scores(model, name, paths, args.cache)
            per_model.append(scores)
        return labels, per_model

    try:
        select = {name: load(name, paths) for name, paths in map(validation_group, args.select)}
        limit = {name: load(name, paths) for name, paths in map(validation_group, args.limit)}
        held_out_paths = dict(map(validation_group, args.set))
        held_out = {name: load(name, paths) for name, paths in held_out_paths.items()}
        held_out_names = {name: scan_names(scan_files(paths)) for name, paths in held_out_paths.items()}
    except ValueError as error:
        raise SystemExit(f"error: {error}")
    names = [m.stem for m in args.models]
    results = []
    combines = [c.strip() for c in args.combine.split(",") if c.strip()]
    unknown = [c for c in combines if c not in COMBINE]
    if unknown:
        raise SystemExit(f"unknown --combine {', '.join(unknown)}; choose from {', '.join(COMBINE)}")
    runs = [((m,), "mean") for m in range(len(args.models))] + [
        (members, how) for size in range(2, len(args.models) + 1)
        for members in itertools.combinations(range(len(args.models)), size) for how in combines
        if not (how == "median" and size == 2)]   # the median of two is their mean
    for members, how in runs:
        thresholds = [("validation", *choose_threshold(select, members, how))]
        if len(members) == 1:
            thresholds.append(("own", own_threshold(args.models[members[0]]), None))
        if limit:
            thresholds.append(("limit rule", *limit_rule_threshold(select, limit, members, how)))
        # The held-out scores of this combination, combined once for all its thresholds.
        held_out_scores = {name: combined(members, per_model, how) for name, (_, per_model) in held_out.items()}
        for source, threshold, select_mean in thresholds:
            row = {"members": [names[m] for m in members], "combine": how, "threshold_from": source,
                   "threshold": threshold, "validation_mean_f1": select_mean, "sets": {}}
            results.append(row)
            if threshold is None:   # recorded, so the JSON says the rule refused this combination
                print(f"{'+'.join(row['members'])} ({how}): no threshold keeps every --limit scan "
                      f"within {FREE_LIMIT_PERCENT} %", flush=True)
                continue
            row["sets"] = {name: set_figures(labels, held_out_scores[name], threshold, held_out_names[name])
                           for name, (labels, _) in held_out.items()}
            print(f"{'+'.join(row['members'])} ({how}) @ {threshold} ({source}): "
                  + ", ".join(figures_cell(n, f) for n, f in row["sets"].items()), flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
