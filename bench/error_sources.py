"""Which stage each of a model's errors comes from: the map, the network, or the point stage.

    .venv/bin/python -m bench.error_sources data/test [--model PATH] [--cell-threshold 0.5] [--json OUT]

Every point is judged three ways on the same map: as `vpr clean` removes it (the model's own
rule, the scan's intensity read, its region gate, at its threshold); by the network alone, its
cell probabilities unprojected by the nearest sampled range (`nearest_sampled`) at
--cell-threshold; and by perfect cell labels unprojected the same way (`ceiling_nearest_sampled`:
each cell labelled with the point it sampled). Each final error (a real point removed, a ghost
kept) is put in the first group that explains it:
- `map`: the point's cell sampled a point of the other label, so even a perfect network's cell
  says the wrong thing about this point; only the point stage can be right here;
- `network`: the map's cell says the right thing, the network's cell does not, and the point
  stage (head, vote, gate) did not overturn it;
- `point stage`: the map and the network's cell are both right, and the point stage made the
  point wrong; split by the step that did it: the `head` (refinement head alone wrong, and the
  vote and the gate kept it so), the `vote` (the head right, the vote wrong), the `gate` (the
  vote right, the region gate wrong).
Also counted: points whose network cell was wrong and that the point stage set right. The F1
columns say what each group is worth: the pooled F1 were its errors set right and nothing else.

Then, where the point stage and the network disagree, who is right, by the network's cell
probability (bins of 0.05): and the pooled F1 were the network's verdict to overrule the point
stage above and below a probability (a rule that needs no training; chosen on one set, it must be
checked on others); and the same were the refinement head's own score to overrule the vote and
the gate after it.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from cli.evaluate_command import scan_files, station_scores
from model.checkpoint import load_bundle
from model.clean import file_intensity, set_cpu_threads
from model.evaluation import metrics_from_counts
from model.scan_io import read_scan
from model.scan_io.origin import sidecar_origin

GROUPS = ("map", "network", "point stage")
POINT_STEPS = ("head", "vote", "gate")
PROB_BINS = 20
METHODS = ["model", "nearest_sampled", "ceiling_nearest_sampled", "refined", "voted"]


def error_groups(labels: np.ndarray, removed: np.ndarray, network: np.ndarray,
                 ceiling: np.ndarray, head: np.ndarray | None = None,
                 voted: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Masks over the points: each GROUPS entry's final errors, `fixed` (the network's cell
    wrong, the final decision right), and where the verdicts of the `head` alone and of the
    head with the vote are given, the point stage's errors by POINT_STEPS. All inputs boolean,
    True = virtual / removed."""
    wrong = removed != labels
    map_wrong = ceiling != labels
    network_wrong = network != labels
    out = {"map": wrong & map_wrong,
           "network": wrong & ~map_wrong & network_wrong,
           "point stage": wrong & ~map_wrong & ~network_wrong,
           "fixed": ~wrong & network_wrong}
    if head is not None and voted is not None:
        vote_wrong = voted != labels
        out["head"] = out["point stage"] & (head != labels) & vote_wrong
        out["vote"] = out["point stage"] & (head == labels) & vote_wrong
        out["gate"] = out["point stage"] & ~vote_wrong
    return out


def empty_row() -> dict:
    # [bin, label, removed]: the final decisions by the network's probability, and by the head's score.
    row = {"points": 0, "virtual": 0, "tp": 0, "fp": 0, "fn": 0, "fixed": 0,
           "by_network_prob": np.zeros((PROB_BINS, 2, 2), dtype=np.int64),
           "by_head_score": np.zeros((PROB_BINS, 2, 2), dtype=np.int64)}
    row.update({f"{group} {kind}": 0 for group in GROUPS + POINT_STEPS for kind in ("fp", "fn")})
    return row


def prob_bins(prob: np.ndarray) -> np.ndarray:
    return np.clip((np.asarray(prob) * PROB_BINS).astype(np.int64), 0, PROB_BINS - 1)


def decision_table(score: np.ndarray, labels: np.ndarray, removed: np.ndarray) -> np.ndarray:
    """(PROB_BINS, 2, 2) counts of the points by [bin of `score`, label, removed]."""
    flat = (prob_bins(score) * 2 + labels) * 2 + removed
    return np.bincount(flat, minlength=PROB_BINS * 4).reshape(PROB_BINS, 2, 2)


def add_scan(row: dict, labels: np.ndarray, removed: np.ndarray, network: np.ndarray, ceiling: np.ndarray,
             network_prob: np.ndarray | None = None, head: np.ndarray | None = None,
             voted: np.ndarray | None = None, head_score: np.ndarray | None = None) -> None:
    """Adds one scan's counts to `row`; `network_prob` (the network's cell probability of each
    point) fills row["by_network_prob"], `head_score` (the refinement head's) row["by_head_score"];
    `head` and `voted` (verdicts) the POINT_STEPS counts."""
    if network_prob is not None:
        row["by_network_prob"] += decision_table(network_prob, labels, removed)
    if head_score is not None:
        row["by_head_score"] += decision_table(head_score, labels, removed)
    groups = error_groups(labels, removed, network, ceiling, head, voted)
    row["points"] += labels.size
    row["virtual"] += int(labels.sum())
    row["tp"] += int((removed & labels).sum())
    row["fp"] += int((removed & ~labels).sum())
    row["fn"] += int((~removed & labels).sum())
    row["fixed"] += int(groups["fixed"].sum())
    for group in GROUPS + POINT_STEPS:
        if group in groups:
            row[f"{group} fp"] += int((groups[group] & ~labels).sum())
            row[f"{group} fn"] += int((groups[group] & labels).sum())


def overruled_counts(by_prob: np.ndarray, low: float, high: float) -> tuple[int, int, int, int]:
    """(tp, fp, fn, points) were every point whose score (the table's: the network's probability,
    or the head's score) is below `low` kept and every one at `high` or above removed (bins whose
    lower edge is at `high` or whose upper edge is at `low`), the final decision standing for the
    rest; from a decision_table."""
    edges = np.arange(PROB_BINS) / PROB_BINS
    removed = by_prob.copy()
    for b in np.flatnonzero(edges >= high - 1e-9):
        removed[b, :, 1] += removed[b, :, 0]
        removed[b, :, 0] = 0
    for b in np.flatnonzero(edges + 1 / PROB_BINS <= low + 1e-9):
        removed[b, :, 0] += removed[b, :, 1]
        removed[b, :, 1] = 0
    return int(removed[:, 1, 1].sum()), int(removed[:, 0, 1].sum()), int(removed[:, 1, 0].sum()), int(removed.sum())


def network_alone(by_prob: np.ndarray, cell_threshold: float) -> dict:
    """The network's own metrics (its cells unprojected by the nearest sampled range) at
    `cell_threshold`, from a by_network_prob table: exact where the threshold is a bin edge."""
    first = int(round(cell_threshold * PROB_BINS))
    tp, fp = int(by_prob[first:, 1].sum()), int(by_prob[first:, 0].sum())
    return metrics_from_counts(tp, fp, int(by_prob[:first, 1].sum()), int(by_prob.sum()))


def merge_rows(row: dict, other: dict) -> None:
    """Adds `other`'s counts (numbers and tables alike) to `row`."""
    for key, value in other.items():
        row[key] += value


def summary(row: dict, cell_threshold: float = 0.5) -> dict:
    """The row's metrics, the network's alone, and for each group the metrics were its errors
    set right."""
    out = {**row, "by_network_prob": row["by_network_prob"].tolist(), "by_head_score": row["by_head_score"].tolist()}
    out["network alone"] = network_alone(row["by_network_prob"], cell_threshold)
    out["metrics"] = metrics_from_counts(row["tp"], row["fp"], row["fn"], row["points"])
    for group in GROUPS + POINT_STEPS:
        fp, fn = row[f"{group} fp"], row[f"{group} fn"]
        out[f"f1 without {group} errors"] = metrics_from_counts(row["tp"] + fn, row["fp"] - fp, row["fn"] - fn,
                                                                row["points"])["f1"]
    return out


def tally(paths: list[Path], bundle, cell_threshold: float) -> dict:
    """Per kind (the file name before its seed) and pooled: the rows of add_scan, summarised."""
    rows: dict[str, dict] = {}
    threshold = bundle.pipeline.threshold
    for path in paths:
        scan = read_scan(path)
        labels, scores, _ = station_scores(scan, METHODS, bundle, sidecar_origin(path),
                                           file_intensity(scan, bundle), gate_threshold=threshold)
        labels = labels.astype(bool)
        scan_row = empty_row()   # counted once, then added to its kind and to the pool
        add_scan(scan_row, labels, scores["model"] >= threshold, scores["nearest_sampled"] >= cell_threshold,
                 scores["ceiling_nearest_sampled"] >= 0.5, scores["nearest_sampled"], scores["refined"] >= threshold,
                 scores["voted"] >= threshold, scores["refined"])
        for name in (path.stem.rsplit("_", 1)[0], "pooled"):
            merge_rows(rows.setdefault(name, empty_row()), scan_row)
    return {name: summary(row, cell_threshold) for name, row in rows.items()}


def judged(metrics: dict) -> str:
    """F1 (P), or for a set with no ghost the share of its points removed."""
    if metrics["virtual"] == 0:
        return f"{100 * metrics['real_removed_share']:.3f} % removed"
    return f"{metrics['f1']:.3f} ({metrics['precision']:.3f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("inputs", type=Path, nargs="+", help="labelled scans or folders of them")
    parser.add_argument("--model", type=Path, default=Path("model/weights/default.pt"))
    parser.add_argument("--cell-threshold", type=float, default=0.5,
                        help="where the network's own cell probability calls a point virtual")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model)
    result = tally(scan_files(args.inputs), bundle, args.cell_threshold)
    print(f"{bundle.name}, threshold {bundle.pipeline.threshold:g}, network cells at {args.cell_threshold:g}")
    print("| set | F1 (P) | the network alone: F1 (P) | real removed: map / network / point stage | ghosts kept: map / network / point stage "
          "| network cells set right | F1 were the map's / network's / point stage's errors set right |")
    print("|---|---|---|---|---|---|---|")
    for name, row in sorted(result.items(), key=lambda item: item[0] == "pooled"):
        m = row["metrics"]
        fp = " / ".join(f"{row[f'{g} fp']:,}" for g in GROUPS)
        fn = " / ".join(f"{row[f'{g} fn']:,}" for g in GROUPS)
        f1 = " / ".join(f"{row[f'f1 without {g} errors']:.3f}" for g in GROUPS)
        print(f"| {name} | {judged(m)} | {judged(row['network alone'])} | {fp} | {fn} | {row['fixed']:,} | {f1} |")
    by_prob = np.array(result["pooled"]["by_network_prob"])
    print("\npooled, where the final decision and the network's cell (at its threshold) disagree:")
    print("| network probability | final right | final wrong |")
    print("|---|---|---|")
    for b in range(PROB_BINS):
        lo = b / PROB_BINS
        network_says = lo + 0.5 / PROB_BINS >= args.cell_threshold
        counts = by_prob[b]            # [label, removed]
        disagree_right = counts[int(not network_says), int(not network_says)]
        disagree_wrong = counts[int(network_says), int(not network_says)]
        print(f"| {lo:.2f}-{lo + 1 / PROB_BINS:.2f} | {disagree_right:,} | {disagree_wrong:,} |")
    for who, table in (("the network's verdict to overrule the point stage", by_prob),
                       ("the head's own score to overrule the vote and the gate",
                        np.array(result["pooled"]["by_head_score"]))):
        print(f"\npooled F1 (P) were {who} below LOW and from HIGH up:")
        for low in (0.0, 0.05, 0.1, 0.2):
            cells = []
            for high in (0.8, 0.9, 0.95, 1.0):
                m = metrics_from_counts(*overruled_counts(table, low, high))
                cells.append(f"high {high:.2f}: {m['f1']:.4f} ({m['precision']:.4f})")
            print(f"low {low:.2f}: " + ", ".join(cells))
    print("\nthe point stage's errors by the step that made them (real removed / ghosts kept; F1 were they set right):")
    for name, row in sorted(result.items(), key=lambda item: item[0] == "pooled"):
        worth = {step: "-" if row["virtual"] == 0 else f"{row[f'f1 without {step} errors']:.3f}" for step in POINT_STEPS}
        steps = ", ".join(f"{step} {row[f'{step} fp']:,} / {row[f'{step} fn']:,} ({worth[step]})" for step in POINT_STEPS)
        print(f"{name}: {steps}")
    if args.json:
        args.json.write_text(json.dumps({"model": bundle.name, "cell_threshold": args.cell_threshold,
                                         "sets": result}, indent=2))


if __name__ == "__main__":
    main()
