"""Would gradient-boosted trees judge the points better than the refinement head's MLP, on the
same features? (An experiment: no shipped model uses trees.)

    .venv/bin/python -m bench.tree_head model/weights/default.pt --refine data/head6 data/head_rr \
        --val data/val data/rr_val [--mlp-steps 36000] [--json OUT]

The intensity head's rows (model.training.refinement_data: up to 60,000 points a scan, half
virtual at most, each class weighted back to its share of the scan) are drawn from the --refine
scans for training and from the --val scans for scoring, with the model's frozen network, mirror
columns and range floor. Four judges of the validation rows:
- `shipped`: the model file's own intensity head (trained on its own, larger set of scans);
- `mlp`: a new head by the shipped recipe (64 wide, evidence dropout 0.5, intensity dropout
  0.25, --mlp-steps steps) on the --refine rows;
- `trees`: scikit-learn's HistGradientBoostingClassifier on the same rows, class weights as the
  head's loss has them;
- `trees_dropout`: the same on the rows with the head's evidence and intensity dropout drawn once;
- `mlp_plain`: the `mlp` judge without either dropout (is the recipe's dropout the gap to the trees?);
- `distilled`: an MLP as `mlp_plain`, taught the `trees` judge's probabilities of the training rows
  instead of their labels (can a head the pipeline can afford learn what the trees found?);
- `binned`: an MLP as `mlp_plain` whose inputs are each column's piecewise-linear encoding over
  --bins bins at the training rows' quantiles (BinnedInputs): thresholds, which the trees split
  on, made easy for the first layer.
Weighted precision, recall and F1 (virtual = positive) at 0.35, at 0.5 and at each judge's best
threshold: the head alone, before the vote and the region gate, which read its scores. `--judges`
picks some; `--mlp-hidden`, `--tree-iterations`, `--tree-leaves` and `--tree-rate` size them;
each judge's seconds to score a million rows (2 threads) are printed beside it, and its F1 on as
many training rows as there are validation rows (a judge far better there overfits; one no better
underfits). `--rows FILE`
keeps the rows drawn (an .npz) and reads them back on the next run with the same scans;
`--shuffled-groups` prints the shipped head's F1 with each group of its columns (the network's
evidence, the intensity, the rest) taken from other validation rows: what each group is worth to it;
`--train-rows N` trains every judge on N of the training rows drawn at random (the trees copy
their inputs as float64: 25M rows of 88 columns would not fit in 24 GB beside the rows).
Needs scikit-learn (`.venv/bin/pip install scikit-learn`; not a dependency of the project).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from cli.inputs import labelled_files
from model.checkpoint import load_bundle
from model.clean import set_cpu_threads
from model.refinement import RefinementHead, intensity_columns, network_columns
from model.training import SampleLoader, fit_head, refinement_data, swap_evidence

THRESHOLDS = np.round(np.arange(0.05, 0.96, 0.05), 2)


def head_rows(bundle, paths: list[Path], points: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    head = bundle.refinement_intensity
    loader = SampleLoader(bundle.pipeline, bundle.network.config.path_levels, None)
    feats, target = refinement_data(bundle.network.eval(), paths, bundle.pipeline, points,
                                    np.random.default_rng(seed), loader, None, head.mirror, True, head.min_range_m)
    return feats.numpy(), target.numpy()


def scores_table(prob: np.ndarray, target: np.ndarray) -> dict:
    """Weighted P / R / F1 at every threshold of THRESHOLDS, and the best by F1."""
    label, weight = target[:, 0] > 0.5, target[:, 1]
    table = {}
    for t in THRESHOLDS:
        flagged = prob >= t
        tp = float(weight[flagged & label].sum())
        fp = float(weight[flagged & ~label].sum())
        fn = float(weight[~flagged & label].sum())
        p = tp / (tp + fp) if tp + fp else 0.0
        r = tp / (tp + fn) if tp + fn else 0.0
        table[f"{t:.2f}"] = {"precision": p, "recall": r, "f1": 2 * p * r / (p + r) if p + r else 0.0}
    best = max(table, key=lambda k: table[k]["f1"])
    return {"at": table, "best_threshold": float(best)}


def best_point(table: dict) -> dict:
    """scores_table's P / R / F1 at its best threshold."""
    return table["at"][f"{table['best_threshold']:.2f}"]


def mlp_scores(head: torch.nn.Module, feats: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return torch.sigmoid(head(torch.from_numpy(feats))).numpy()


def dropout_rows(feats: np.ndarray, mirror: int, seed: int) -> np.ndarray:
    """The head recipe's evidence dropout (0.5) and intensity dropout (0.25), drawn once."""
    rng = np.random.default_rng(seed)
    table = torch.from_numpy(feats)
    out = swap_evidence(table.clone(), table, network_columns(feats.shape[1], mirror, True), 0.5, rng)
    out = swap_evidence(out, table, intensity_columns(mirror), 0.25, rng)
    return out.numpy()


def fit_trees(feats: np.ndarray, target: np.ndarray, iterations: int, leaves: int, rate: float, seed: int):
    from sklearn.ensemble import HistGradientBoostingClassifier

    weight = target[:, 1] / target[:, 1].mean()
    trees = HistGradientBoostingClassifier(max_iter=iterations, learning_rate=rate, max_leaf_nodes=leaves,
                                           min_samples_leaf=200, l2_regularization=1.0, early_stopping=False,
                                           random_state=seed)
    return trees.fit(feats, target[:, 0] > 0.5, sample_weight=weight)


def seconds_per_million(score, feats: np.ndarray) -> tuple[np.ndarray, float]:
    """The judge's scores of the rows and its seconds per million of them."""
    t0 = time.perf_counter()
    prob = score(feats)
    return prob, (time.perf_counter() - t0) / len(feats) * 1e6


def cached_rows(bundle, args) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    refine, val = labelled_files(args.refine), labelled_files(args.val)
    names = np.array([str(p) for p in refine] + ["--"] + [str(p) for p in val])
    if args.rows is not None and args.rows.exists():
        kept = np.load(args.rows, allow_pickle=False)
        if np.array_equal(kept["names"], names) and int(kept["points"]) == args.points_per_scan:
            return kept["train_feats"], kept["train_target"], kept["val_feats"], kept["val_target"]
    train_feats, train_target = head_rows(bundle, refine, args.points_per_scan, args.seed)
    val_feats, val_target = head_rows(bundle, val, args.points_per_scan, args.seed + 1)
    if args.rows is not None:
        np.savez(args.rows, names=names, points=args.points_per_scan, train_feats=train_feats,
                 train_target=train_target, val_feats=val_feats, val_target=val_target)
    return train_feats, train_target, val_feats, val_target


class BinnedInputs(torch.nn.Module):
    """Each column x as `bins` numbers clip((x - lower_t) / width_t, 0, 1), the bins between its
    quantiles: piecewise-linear encoding (Gorishniy, Rubachev and Babenko, "On Embeddings for
    Numerical Features in Tabular Deep Learning", 2022). A bin of zero width (a column of few
    values) is a step."""

    def __init__(self, feats: np.ndarray, bins: int):
        super().__init__()
        edges = np.quantile(feats, np.linspace(0, 1, bins + 1), axis=0).T.astype(np.float32)   # (F, bins + 1)
        self.register_buffer("lower", torch.from_numpy(edges[:, :-1].copy()))
        self.register_buffer("width", torch.from_numpy(np.maximum(edges[:, 1:] - edges[:, :-1], 1e-6)))

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return ((feats[:, :, None] - self.lower) / self.width).clamp(0, 1).flatten(1)


class BinnedHead(torch.nn.Module):
    """The head's MLP (two hidden layers, GELU) over BinnedInputs."""

    def __init__(self, feats: np.ndarray, bins: int, hidden: int):
        super().__init__()
        self.inputs = BinnedInputs(feats, bins)
        self.mlp = torch.nn.Sequential(torch.nn.Linear(feats.shape[1] * bins, hidden), torch.nn.GELU(),
                                       torch.nn.Linear(hidden, hidden), torch.nn.GELU(), torch.nn.Linear(hidden, 1))

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.inputs(feats)).squeeze(-1)


def distilled_target(trees, feats: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The rows' (label, weight) with the label replaced by the trees' probability: a soft target
    for the MLP's cross-entropy, the class weights kept."""
    taught = target.copy()
    taught[:, 0] = trees.predict_proba(feats)[:, 1]
    return taught


JUDGES = ("shipped", "mlp", "trees", "trees_dropout", "mlp_plain", "distilled", "binned")


def training_subset(feats: np.ndarray, target: np.ndarray, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """`count` of the rows, drawn at random without repeats (all of them when there are fewer), each
    feature row with its own (label, weight), in their original order."""
    if count >= len(feats):
        return feats, target
    kept = np.sort(np.random.default_rng(seed).choice(len(feats), count, replace=False))
    return feats[kept], target[kept]


def column_groups(columns: int, mirror: int) -> dict[str, np.ndarray]:
    """The intensity head's columns by where they come from: the network's evidence, the scan's
    intensity, and the rest (the point's own geometry and the mirror lookups)."""
    network, intensity = network_columns(columns, mirror, True), intensity_columns(mirror)
    rest = np.setdiff1d(np.arange(columns), np.concatenate([network, intensity]))
    return {"network": network, "intensity": intensity, "geometry_and_mirror": rest}


def shuffled_group_f1(score, feats: np.ndarray, target: np.ndarray, groups: dict[str, np.ndarray],
                      seed: int) -> dict[str, float]:
    """Best weighted F1 of `score` with each group's columns taken from other rows (one shuffle
    of the rows a group): what the judge loses without that group's information, the other columns
    as they were."""
    rng, lost = np.random.default_rng(seed), {}
    for name, cols in groups.items():
        shuffled = feats.copy()
        shuffled[:, cols] = feats[rng.permutation(len(feats))[:, None], cols]   # only the group's columns gathered
        lost[name] = best_point(scores_table(score(shuffled), target))["f1"]
    return lost


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("model", type=Path)
    parser.add_argument("--refine", type=Path, nargs="+", required=True)
    parser.add_argument("--val", type=Path, nargs="+", required=True)
    parser.add_argument("--judges", nargs="+", choices=JUDGES, default=list(JUDGES))
    parser.add_argument("--points-per-scan", type=int, default=60000)
    parser.add_argument("--mlp-steps", type=int, default=36000)
    parser.add_argument("--mlp-hidden", type=int, help="the new MLP's width (default: the shipped head's)")
    parser.add_argument("--bins", type=int, default=8, help="the binned judge's bins a column")
    parser.add_argument("--tree-iterations", type=int, default=400)
    parser.add_argument("--tree-leaves", type=int, default=63)
    parser.add_argument("--tree-rate", type=float, default=0.1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rows", type=Path, help="an .npz that keeps the drawn rows between runs")
    parser.add_argument("--train-rows", type=int, help="train on this many of the training rows, drawn at random")
    parser.add_argument("--shuffled-groups", action="store_true",
                        help="the shipped head's F1 with each column group (network, intensity, the rest) shuffled")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model)
    shipped = bundle.refinement_intensity
    if shipped is None:
        parser.error(f"{args.model} has no intensity head")
    started = time.perf_counter()
    train_feats, train_target, val_feats, val_target = cached_rows(bundle, args)
    if args.train_rows is not None:
        train_feats, train_target = training_subset(train_feats, train_target, args.train_rows, args.seed)
    print(f"rows: {len(train_feats):,} training, {len(val_feats):,} validation, {train_feats.shape[1]} columns "
          f"({time.perf_counter() - started:.0f} s)", flush=True)
    results, seconds, shuffled = {}, {}, {}
    seen_rows = np.random.default_rng(args.seed).choice(len(train_feats), min(len(val_feats), len(train_feats)),
                                                        replace=False)

    def judged(name: str, score) -> None:
        prob, per_million = seconds_per_million(score, val_feats)
        seen = scores_table(score(train_feats[seen_rows]), train_target[seen_rows])
        results[name] = {**scores_table(prob, val_target), "seconds_per_million_rows": per_million,
                         "training_rows_best_f1": best_point(seen)["f1"]}
        table = results[name]
        best = best_point(table)
        print(f"{name}: best F1 {best['f1']:.4f} (P {best['precision']:.3f}, R {best['recall']:.3f}) at "
              f"{table['best_threshold']:.2f} (training rows {results[name]['training_rows_best_f1']:.4f}); "
              f"{per_million:.2f} s per million rows"
              + (f"; trained in {seconds[name]:.0f} s" if name in seconds else ""), flush=True)

    if "shipped" in args.judges:
        judged("shipped", lambda feats: mlp_scores(shipped, feats))
    if args.shuffled_groups:
        groups = column_groups(val_feats.shape[1], shipped.mirror)
        shuffled = shuffled_group_f1(lambda feats: mlp_scores(shipped, feats), val_feats, val_target, groups, args.seed)
        print("shipped, best F1 with one column group shuffled across the validation rows: " + ", ".join(
            f"{name} ({len(groups[name])} columns) {f1:.4f}" for name, f1 in shuffled.items()), flush=True)

    def new_mlp(target: np.ndarray, dropout: bool, binned: bool = False) -> torch.nn.Module:
        hidden = args.mlp_hidden or shipped.hidden
        if binned:
            quantile_rows = np.random.default_rng(args.seed).choice(len(train_feats), 200_000)
            head = BinnedHead(train_feats[quantile_rows], args.bins, hidden)
        else:
            head = RefinementHead(train_feats.shape[1], hidden=hidden, mirror=shipped.mirror, activation=shipped.activation,
                                  intensity=True, min_range_m=shipped.min_range_m)
        recipe = dict(evidence_dropout=0.5, evidence_columns=network_columns(train_feats.shape[1], shipped.mirror, True),
                      intensity_dropout=0.25, intensity_columns=intensity_columns(shipped.mirror)) if dropout else {}
        torch.manual_seed(args.seed)   # the initial weights, so that a rerun gives the same judge
        return fit_head(torch.from_numpy(train_feats), torch.from_numpy(target), hidden, args.mlp_steps,
                        np.random.default_rng(args.seed), log=lambda _: None, head=head, **recipe)

    for name, dropout in (("mlp", True), ("mlp_plain", False), ("binned", False)):
        if name in args.judges:
            t0 = time.perf_counter()
            head = new_mlp(train_target, dropout, binned=name == "binned")
            seconds[name] = time.perf_counter() - t0
            judged(name, lambda feats, head=head: mlp_scores(head, feats))

    fitted = {}
    for name in ("trees", "trees_dropout"):
        if name not in args.judges and not (name == "trees" and "distilled" in args.judges):
            continue
        t0 = time.perf_counter()
        feats = train_feats if name == "trees" else dropout_rows(train_feats, shipped.mirror, args.seed)
        fitted[name] = fit_trees(feats, train_target, args.tree_iterations, args.tree_leaves, args.tree_rate, args.seed)
        seconds[name] = time.perf_counter() - t0
        if name in args.judges:
            judged(name, lambda rows, trees=fitted[name]: trees.predict_proba(rows)[:, 1])
    if "distilled" in args.judges:
        t0 = time.perf_counter()
        taught = distilled_target(fitted["trees"], train_feats, train_target)
        head = new_mlp(taught, dropout=False)
        seconds["distilled"] = time.perf_counter() - t0
        judged("distilled", lambda feats: mlp_scores(head, feats))
    print("\n| judge | F1 (P, R) at 0.35 | at 0.5 | best F1 (threshold) |")
    print("|---|---|---|---|")
    for name, table in results.items():
        cells = []
        for key in ("0.35", "0.50", f"{table['best_threshold']:.2f}"):
            row = table["at"][key]
            cells.append(f"{row['f1']:.4f} ({row['precision']:.3f}, {row['recall']:.3f})")
        print(f"| {name} | {cells[0]} | {cells[1]} | {cells[2]} at {table['best_threshold']:.2f} |")
    if args.json:
        args.json.write_text(json.dumps({"arguments": {k: str(v) for k, v in vars(args).items()},
                                         "results": results, "seconds": seconds,
                                         "shipped_with_a_group_shuffled": shuffled,
                                         "rows": {"train": len(train_feats), "val": len(val_feats)}}, indent=1))


if __name__ == "__main__":
    main()
