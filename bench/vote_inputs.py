"""What else the neighbourhood vote could read: each candidate input against the shipped inputs.

    .venv/bin/python -m bench.vote_inputs --scans data/stack data/rr_stack data/base_stack/* \
        --val data/val data/rr_val --held-out data/test data/rr_test data/val2 data/rr_test2 \
        data/base_pump data/base_pump2 [--model model/weights/default.pt] [--json docs/results/vote_inputs.json]

The shipped vote (model/vote.py) reads a point's own score and range and, on ten grids of 0.1-1.6 m,
its voxel's mean head score and point count. The candidates, each added to those inputs:
- `mirror image`: the refinement head's mirror columns (model/refinement.py, version 2) of the
  point itself and, per grid, the voxel's share of points with a mirror image and the means of
  the four image columns over those points: is there a return where a ghost's original would be,
  did the scanner look through that place, summed over a region instead of one point;
- `enclosure`: version 3's wall-hole columns (a first return in a hole of a nearer surface, a
  mirror's ghost), the point's own and per grid the voxel's share;
- `mirror + enclosure`: both;
- `scan's RANSAC planes`: the mirror image columns again, but each point reflected in the nearest
  plane RANSAC finds among the scan's multi-return pixels that its ray crosses
  (bench.global_plane_evidence), instead of its pixel's first return: the point's own and per grid
  as above;
- `coarse grids`: the voxel mean score and count on grids of 3.2 m, 3.2-6.4 m or 3.2-12.8 m
  (each also shifted by half a voxel), for ghosts and real rooms larger than 1.6 m.
Every vote is trained as `model.vote_training.train_vote` trains the shipped one (the same scans,
draws, seed, width, steps and rate), on the scores of the model's own network and head; F1 is
pooled over the validation scans' kept points at the best threshold of 0.30-0.90, and over each
held-out set (a folder each) at that threshold.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from cli.inputs import labelled_files
from model.checkpoint import load_bundle
from model.clean import set_cpu_threads
from model.evaluation import point_metrics
from model.inference import predict_cells, refined_sorted_scores
from model.refinement import MIRROR_COLUMNS, MirrorGeometry, _image_values, mirror_columns
from model.training import SampleLoader, balanced_draw, fit_head
from model.unprojection import sorted_point_layers
from model.vote import GRIDS, VoteHead, VoxelTables, base_cells, gated, grid_buckets
from model.vote_training import VOTE_HIDDEN, VOTE_LR, VOTE_POINTS_PER_SCAN, VOTE_STEPS

IMAGE = MIRROR_COLUMNS[2]                  # has an image, two gaps, two free spaces
WALL = MIRROR_COLUMNS[3] - IMAGE           # enclosure, then the same five in a wall's plane
COARSE_GRIDS = tuple((level, shift) for level in (6, 7, 8) for shift in (0.0, 0.5))   # 3.2, 6.4, 12.8 m


def bucket_sums(points: np.ndarray, columns: np.ndarray, grids, bits: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per grid, each bucket's point count and column sums (K, buckets)."""
    cells, size = base_cells(points), 1 << bits
    tables = []
    for level, shift in grids:
        buckets = grid_buckets(cells, level, shift, bits)
        sums = np.stack([np.bincount(buckets, weights=column, minlength=size) for column in columns.T])
        tables.append((np.bincount(buckets, minlength=size), sums))
    return tables


def image_aggregates(points: np.ndarray, rows: np.ndarray, columns: np.ndarray, bits: int) -> np.ndarray:
    """The rows' own image columns (has an image, then four more), and per grid the voxel's share
    of points with an image and the means of the other four over those points."""
    cells = base_cells(points[rows])
    out = [columns[rows]]
    for (level, shift), (count, sums) in zip(GRIDS, bucket_sums(points, columns.astype(np.float64), GRIDS, bits)):
        buckets = grid_buckets(cells, level, shift, bits)
        voxel = sums[:, buckets]
        with_image = np.maximum(voxel[0], 1)
        out.append(np.column_stack([voxel[0] / np.maximum(count[buckets], 1),
                                    *(voxel[k] / with_image for k in range(1, columns.shape[1]))]))
    return np.concatenate(out, axis=1)


def enclosure_aggregates(points: np.ndarray, rows: np.ndarray, columns: np.ndarray, bits: int) -> np.ndarray:
    """Version 3's wall columns (enclosure, then image columns in a wall's plane): the rows' own,
    and per grid the voxel's mean enclosure and the image aggregates of the wall-plane images."""
    cells = base_cells(points[rows])
    enclosure = [columns[rows, :1]]
    for (level, shift), (count, sums) in zip(GRIDS, bucket_sums(points, columns[:, :1].astype(np.float64), GRIDS, bits)):
        buckets = grid_buckets(cells, level, shift, bits)
        enclosure.append((sums[0, buckets] / np.maximum(count[buckets], 1))[:, None])
    return np.concatenate(enclosure + [image_aggregates(points, rows, columns[:, 1:], bits)], axis=1)


def global_plane_columns(prepared, geometry: MirrorGeometry) -> np.ndarray:
    """Every point's image columns in the scan's RANSAC planes (bench.global_plane_evidence):
    zero for points not behind their pixel's first return or behind no supported plane."""
    from bench.global_plane_evidence import global_plane_images, scan_planes

    layer_map = prepared.layer_map
    columns = np.zeros((len(prepared.points), IMAGE), np.float32)
    layers = sorted_point_layers(layer_map, np.arange(len(prepared.points)))
    behind = np.flatnonzero(layers.range - layer_map.t_min.reshape(-1)[layers.pixel] > 0.5)
    has, images = global_plane_images(prepared.points[behind].astype(np.float64),
                                      scan_planes(prepared.points, layer_map, np.random.default_rng(0)))
    if has.any():
        columns[behind[has]] = np.stack(_image_values(layer_map, geometry, images[has]), axis=1)
    return columns


def coarse_columns(points: np.ndarray, rows: np.ndarray, scores: np.ndarray, bits: int) -> np.ndarray:
    """Voxel mean score and log count / 5 of the rows on COARSE_GRIDS (two columns a grid)."""
    cells = base_cells(points[rows])
    columns = []
    for (level, shift), (count, sums) in zip(COARSE_GRIDS, bucket_sums(points, scores[:, None].astype(np.float64),
                                                                       COARSE_GRIDS, bits)):
        buckets = grid_buckets(cells, level, shift, bits)
        columns += [sums[0, buckets] / np.maximum(count[buckets], 1), np.log1p(count[buckets]) * 0.2]
    return np.column_stack(columns)


def drawn_rows(bundle, loader, path: Path, rng: np.random.Generator | None):
    """(prepared map, head scores, labels, rows, weights) of one scan, in the map's sorted order:
    rows drawn as the vote's training draws them (rng), or all gated rows (rng None, validation)."""
    sample = loader.load(path)
    prepared = sample.prepared
    prob, cell_feats = predict_cells(bundle, prepared)
    scores = refined_sorted_scores(bundle, prepared, prob, cell_feats)
    labels = sample.labels[prepared.layer_map.order]
    if rng is None:
        return prepared, scores, labels, gated(scores), None
    return prepared, scores, labels, *balanced_draw(labels, gated(scores), VOTE_POINTS_PER_SCAN, rng)


def with_targets(groups: dict, labels: np.ndarray, rows: np.ndarray, weight) -> dict:
    """The groups with the rows' labels and weights, and how many virtual points the gate left out."""
    groups["label"] = labels[rows].astype(np.float32)
    groups["weight"] = np.ones(rows.size) if weight is None else weight
    groups["virtual_left_out"] = np.array([labels.sum() - labels[rows].sum()])
    return groups


def scan_rows(bundle, loader, path: Path, rng: np.random.Generator | None) -> dict[str, np.ndarray]:
    """Every input group of one scan's rows (drawn_rows), with their labels and weights; for
    validation also how many virtual points the gate leaves out."""
    prepared, scores, labels, rows, weight = drawn_rows(bundle, loader, path, rng)
    layer_map = prepared.layer_map
    tables = VoxelTables(prepared.points, scores)
    everyone = np.arange(labels.size)
    columns = np.stack(mirror_columns(layer_map, sorted_point_layers(layer_map, everyone),
                                      MirrorGeometry.of(prepared, 3)), axis=1)
    groups = {"shipped": tables.features(rows, scores),
              "mirror image": image_aggregates(prepared.points, rows, columns[:, :IMAGE], tables.bits),
              "enclosure": enclosure_aggregates(prepared.points, rows, columns[:, IMAGE:], tables.bits),
              "global planes": image_aggregates(prepared.points, rows,
                                                global_plane_columns(prepared, MirrorGeometry.of(prepared, 2)),
                                                tables.bits),
              "coarse": coarse_columns(prepared.points, rows, scores, tables.bits)}
    groups = {key: value.astype(np.float32) for key, value in groups.items()}
    return with_targets(groups, labels, rows, weight)


def all_rows(bundle, loader, paths: list[Path], rng, rows_of=None) -> dict[str, np.ndarray]:
    """Every scan's rows (`rows_of`: this module's scan_rows unless given), concatenated."""
    rows_of = rows_of or scan_rows
    scans = [rows_of(bundle, loader, path, rng) for path in paths]
    return {key: np.concatenate([scan[key] for scan in scans]) for key in scans[0]}


VARIANTS = {
    "shipped inputs": lambda g: [g["shipped"]],
    "+ mirror image": lambda g: [g["shipped"], g["mirror image"]],
    "+ enclosure": lambda g: [g["shipped"], g["enclosure"]],
    "+ mirror image + enclosure": lambda g: [g["shipped"], g["mirror image"], g["enclosure"]],
    "+ scan's RANSAC planes": lambda g: [g["shipped"], g["global planes"]],
    "+ RANSAC planes, own columns": lambda g: [g["shipped"], g["global planes"][:, :IMAGE]],
    "+ 3.2 m grids": lambda g: [g["shipped"], g["coarse"][:, :4]],
    "+ 3.2-6.4 m grids": lambda g: [g["shipped"], g["coarse"][:, :8]],
    "+ 3.2-12.8 m grids": lambda g: [g["shipped"], g["coarse"]],
}


def pooled_f1(labels: np.ndarray, scores: np.ndarray, virtual_left_out: int, thresholds=None) -> dict:
    """The best pooled F1 over thresholds (0.30-0.90 unless given); the gate's left-out points
    count as kept."""
    best = None
    for threshold in np.round(np.arange(0.3, 0.91, 0.05), 2) if thresholds is None else thresholds:
        m = point_metrics(np.concatenate([labels, np.ones(virtual_left_out)]),
                          np.concatenate([scores >= threshold, np.zeros(virtual_left_out, bool)]))
        if best is None or m["f1"] > best["f1"]:
            best = {"threshold": float(threshold), **{k: m[k] for k in ("precision", "recall", "f1")}}
    return best


def vote_of(head: VoteHead, rows: dict[str, np.ndarray], pick) -> np.ndarray:
    with torch.inference_mode():
        return torch.sigmoid(head(torch.from_numpy(np.concatenate(pick(rows), axis=1).astype(np.float32)))).numpy()


def score_variants(variants: dict, train: dict, val: dict, held_out: dict, after_draws) -> dict:
    """Each variant's vote trained as the shipped one is (`after_draws`: the state of the draws'
    generator, which train_vote's batches continue), its best validation threshold, and each
    held-out set's figures at it; one line printed a variant."""
    target = torch.from_numpy(np.column_stack([train["label"], train["weight"]]).astype(np.float32))
    left_out = int(val["virtual_left_out"].sum())
    results = {}
    for name, pick in variants.items():
        feats = torch.from_numpy(np.concatenate(pick(train), axis=1).astype(np.float32))
        torch.manual_seed(0)
        batches = np.random.default_rng()
        batches.bit_generator.state = after_draws
        head = fit_head(feats, target, VOTE_HIDDEN, VOTE_STEPS, batches, lr=VOTE_LR,
                        log=lambda _: None, head=VoteHead(feats.shape[1], VOTE_HIDDEN), stage="vote")
        r = results[name] = {"inputs": int(feats.shape[1]), **pooled_f1(val["label"], vote_of(head, val, pick), left_out)}
        r["held_out"] = {set_name: pooled_f1(rows["label"], vote_of(head, rows, pick), int(rows["virtual_left_out"].sum()),
                                             [r["threshold"]]) for set_name, rows in held_out.items()}
        print(f"{name:<32}{r['inputs']:>7}{r['f1']:>8.4f}{r['precision']:>8.4f}{r['recall']:>8.4f}{r['threshold']:>6.2f}  "
              + "  ".join(f"{m['f1']:.4f}/{m['precision']:.3f}" for m in r["held_out"].values()), flush=True)
    return results


def arguments_and_rows(rows_of=None):
    """The command line of this bench (and bench.intensity_vote's), the model, and the rows of
    the vote's training, validation and held-out scans (`rows_of`: scan_rows unless given), with
    the state of the draws' generator after the training rows (train_vote's batches continue it)."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--model", type=Path, default=Path("model/weights/default.pt"))
    parser.add_argument("--scans", type=Path, nargs="+", required=True, help="the vote's training scans")
    parser.add_argument("--val", type=Path, nargs="+", required=True)
    parser.add_argument("--held-out", type=Path, nargs="*", default=[], help="folders, each a held-out set")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model).eval()
    loader = SampleLoader(bundle.pipeline, bundle.network.config.path_levels, None)
    rng = np.random.default_rng(0)
    train = all_rows(bundle, loader, labelled_files(args.scans), rng, rows_of)
    after_draws = rng.bit_generator.state
    val = all_rows(bundle, loader, labelled_files(args.val), None, rows_of)
    held_out = {folder.name: all_rows(bundle, loader, labelled_files([folder]), None, rows_of)
                for folder in args.held_out}
    return args, bundle, train, val, held_out, after_draws


def write_json(args, bundle, results: dict) -> None:
    if args.json:
        args.json.write_text(json.dumps({"model": bundle.name, "scans": [str(p) for p in args.scans],
                                         "val": [str(p) for p in args.val],
                                         "held_out": [str(p) for p in args.held_out], "results": results}, indent=1))


def main() -> None:
    args, bundle, train, val, held_out, after_draws = arguments_and_rows()
    target = torch.from_numpy(np.column_stack([train["label"], train["weight"]]).astype(np.float32))
    left_out = int(val["virtual_left_out"].sum())
    results = {"head alone": pooled_f1(val["label"], val["shipped"][:, 1], left_out)}
    results["head alone"]["held_out"] = {
        set_name: pooled_f1(rows["label"], rows["shipped"][:, 1], int(rows["virtual_left_out"].sum()),
                            [results["head alone"]["threshold"]]) for set_name, rows in held_out.items()}
    print(f"{'vote inputs':<32}{'inputs':>7}{'F1':>8}{'P':>8}{'R':>8}{'thr':>6}  " + "  ".join(held_out))
    results.update(score_variants(VARIANTS, train, val, held_out, after_draws))
    r = results["head alone"]
    print(f"{'(the head alone)':<32}{'':>7}{r['f1']:>8.4f}{r['precision']:>8.4f}{r['recall']:>8.4f}{r['threshold']:>6.2f}  "
          + "  ".join(f"{m['f1']:.4f}" for m in r["held_out"].values()))
    write_json(args, bundle, results)


if __name__ == "__main__":
    main()
