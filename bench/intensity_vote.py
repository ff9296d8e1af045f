"""Does the return's intensity help the neighbourhood vote? The shipped vote's inputs against the
same inputs plus intensity, trained and scored as bench.vote_inputs does.

    .venv/bin/python -m bench.intensity_vote --scans data/stack data/rr_stack data/base_stack/* \
        --val data/val data/rr_val --held-out data/test data/rr_test data/val2 data/rr_test2 \
        data/base_pump data/base_pump2 [--json docs/results/intensity_vote.json]

A ghost seen in glass comes back with the small share of the pulse the pane reflects (Fresnel:
a few per cent head-on), a real room behind the pane with the share it lets through; so behind
the same window the ghost is much dimmer than the room. Scanners calibrate intensity differently
(8 or 16 bit, float, range-compensated or not), so the vote would read no raw value, only the
point's rank among the scan's points of about the same range (model.intensity): invariant to
any calibration that keeps the order of the values. The columns (model/vote.py, the shipped
intensity vote's): that rank, per grid of the vote the voxel's mean rank, the ranks of the
point's map pixel's returns, and the rank of the return nearest its mirror image in its pixel's
first surface (a ghost's original is brighter than the ghost). Each scan's intensity comes from
the synthetic generator's NAME.intensity.npy beside it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.vote_inputs import arguments_and_rows, drawn_rows, score_variants, with_targets, write_json
from model.intensity import sorted_rank
from model.training import load_labelled_intensity
from model.vote import GRIDS, VOTE_FEATURES, IntensityTables, VoxelTables, vote_features


def scan_rows(bundle, loader, path: Path, rng) -> dict[str, np.ndarray]:
    """One scan's rows as bench.vote_inputs.scan_rows draws them, with the shipped intensity
    vote's columns (model.vote.vote_features) split into the groups the variants pick from."""
    prepared, scores, labels, rows, weight = drawn_rows(bundle, loader, path, rng)
    rank = sorted_rank(prepared, load_labelled_intensity(path))
    tables = VoxelTables(prepared.points, scores, rank=rank)
    feats = vote_features(tables, rows, scores, IntensityTables.of(prepared, rank))
    own_and_voxels = VOTE_FEATURES + 1 + len(GRIDS)
    pixel = own_and_voxels + 4
    groups = {"shipped": feats[:, :VOTE_FEATURES], "intensity": feats[:, VOTE_FEATURES:own_and_voxels],
              "pixel": feats[:, own_and_voxels:pixel], "image": feats[:, pixel:]}
    return with_targets(groups, labels, rows, weight)


VARIANTS = {
    "shipped inputs": lambda g: [g["shipped"]],
    "+ intensity rank, own": lambda g: [g["shipped"], g["intensity"][:, :1]],
    "+ intensity rank, own + voxels": lambda g: [g["shipped"], g["intensity"]],
    "+ own + pixel's returns": lambda g: [g["shipped"], g["intensity"][:, :1], g["pixel"]],
    "+ own + voxels + pixel's returns": lambda g: [g["shipped"], g["intensity"], g["pixel"]],
    "+ own + voxels + pixel + image's rank": lambda g: [g["shipped"], g["intensity"], g["pixel"], g["image"]],
}


def main() -> None:
    args, bundle, train, val, held_out, after_draws = arguments_and_rows(scan_rows)
    print(f"{'vote inputs':<32}{'inputs':>7}{'F1':>8}{'P':>8}{'R':>8}{'thr':>6}  " + "  ".join(held_out))
    write_json(args, bundle, score_variants(VARIANTS, train, val, held_out, after_draws))


if __name__ == "__main__":
    main()
