"""Running a trained bundle on a prepared map: cell probabilities, then one score per input point."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

from model.checkpoint import ModelBundle
from model.prepare import PreparedMap, batch_csr
from model.indices import compact_indices
from model.refinement import MapTables, MirrorGeometry, point_features
from model.vote import IntensityTables, vote_scores
from model.unprojection import (
    scatter_to_input, sorted_point_layers, unproject_eq5, unproject_nearest_sampled)


# Points per refinement chunk: measured on 1M points, 64k-point chunks (14 MB of features, in
# cache) ran 0.64 s, 1M-point ones 1.3-1.9 s.
REFINE_CHUNK = 1 << 16
# Measured on the validation and test scans with vpr-cpu-v4: gates from 0.02 to 0.3 give the same
# pooled F1 to 3 decimals (0.02 -> 0.1: test F1 0.7872 -> 0.7871), and 0.1 sends a fifth fewer points
# through the head than 0.02. Scores below the gate are cell probabilities, not the head's, so a
# refined threshold under it means little (clean_points warns).
REFINE_GATE = 0.1


def refinement_workers() -> int:
    """Threads that score refinement chunks side by side: as many as torch's threads (set from the
    cores the process owns, model.clean.set_cpu_threads). numpy computes a chunk's features on one
    core and releases the GIL inside each array operation, so on two cores two chunks in flight
    took the street scan's head from 0.36-0.39 s to 0.24-0.27 s (docs/PERFORMANCE.md)."""
    return max(1, torch.get_num_threads())


def neighbourhood_max(image: np.ndarray) -> np.ndarray:
    """3 x 3 maximum of an (H, W) map; the azimuth (width) wraps around, the elevation does not."""
    rows = image.copy()
    rows[1:] = np.maximum(rows[1:], image[:-1])
    rows[:-1] = np.maximum(rows[:-1], image[1:])
    return np.maximum(rows, np.maximum(np.roll(rows, 1, axis=1), np.roll(rows, -1, axis=1)))


@torch.inference_mode()
def predict_cells(bundle: ModelBundle, prepared: PreparedMap) -> tuple[np.ndarray, np.ndarray]:
    """(prob (L, H, W), last tokens (T, H, W, C)) for one scan; with the bundle's `flip_average`
    the mean of the network's judgement of the map and of its mirror image, flipped back."""
    features = torch.from_numpy(prepared.features)[None]
    paths = [batch_csr([keys]) for keys in prepared.keys]
    logits, cell_feats = bundle.network(features, paths, return_features=True)
    prob = torch.sigmoid(logits[0])
    cell_feats = cell_feats[0]
    if bundle.pipeline.flip_average:
        mirrored = torch.from_numpy(np.ascontiguousarray(prepared.features[..., ::-1]))[None]
        mirrored_paths = [batch_csr([keys.flipped()]) for keys in prepared.keys]
        logits, feats = bundle.network(mirrored, mirrored_paths, return_features=True)
        prob = 0.5 * (prob + torch.sigmoid(logits[0]).flip(-1))        # (L, H, W): W last
        cell_feats = 0.5 * (cell_feats + feats[0].flip(2))             # (T, H, W, C): W third
    prob = np.where(prepared.layer_map.valid, prob.numpy(), 0.0).astype(np.float32)
    return prob, cell_feats.numpy()


# The rules a bundle's heads judge by; with several head sets (ModelBundle.more_heads), their mean.
HEAD_RULES = ("refined", "voted")


@torch.inference_mode()
def score_points(bundle: ModelBundle, prepared: PreparedMap, prob: np.ndarray,
                 cell_feats: np.ndarray, rule: str | None = None, rank: np.ndarray | None = None) -> np.ndarray:
    """The probability of being virtual for every input point, in input order (rule: the bundle's
    unprojection unless given; "refined" needs a bundle with a refinement head, "voted" one with
    a refinement head and a vote head; a bundle with several head sets gives the mean of theirs).
    `rank`: the points' intensity ranks in the map's sorted order (model.intensity.sorted_rank),
    read by the bundle's intensity heads if it has any."""
    rule = rule or bundle.pipeline.unprojection
    layer_map = prepared.layer_map
    if rule == "eq5":
        return unproject_eq5(layer_map, prob)
    if rule == "nearest_sampled":
        return unproject_nearest_sampled(layer_map, prob)
    if rule not in HEAD_RULES:
        raise ValueError(f"unknown unprojection rule {rule!r}")
    if rule == "voted" and bundle.vote is None:
        raise ValueError(f"model {bundle.name!r} has no vote head; use refined, eq5 or nearest_sampled")
    # One set of intensity tables for every head set: they read the same map.
    brightness = intensity_tables(bundle, prepared, rank)
    return scatter_to_input(layer_map, head_sorted_scores(bundle, prepared, prob, cell_feats, {rule}, brightness)[rule])


def head_sorted_scores(bundle: ModelBundle, prepared: PreparedMap, prob: np.ndarray, cell_feats: np.ndarray,
                       rules: set[str], brightness: IntensityTables | None) -> dict[str, np.ndarray]:
    """{rule: score of every kept point in the map's sorted order} for `rules` (of HEAD_RULES).
    With several head sets, their mean, summed into the first set's arrays one set at a time and
    kept in sorted order until the caller's one scatter: at 10M points each set's scores are 40 MB,
    and holding a second array took `vpr clean` to within a few MB of its 2 GB (docs/PERFORMANCE.md)."""
    totals: dict[str, np.ndarray] = {}
    for view in bundle.head_sets():
        for rule, scores in _one_set_sorted_scores(view, prepared, prob, cell_feats, rules, brightness).items():
            if rule in totals:
                totals[rule] += scores
            else:
                totals[rule] = scores
    if bundle.more_heads:
        for total in totals.values():
            total /= np.float32(len(bundle.more_heads) + 1)
    return totals


def _one_set_sorted_scores(bundle: ModelBundle, prepared: PreparedMap, prob: np.ndarray, cell_feats: np.ndarray,
                           rules: set[str], brightness: IntensityTables | None) -> dict[str, np.ndarray]:
    """head_sorted_scores by the bundle's own heads: the refinement head, most of the cost, runs
    once; the vote re-judges its scores in place, or a copy of them where "refined" is wanted too."""
    refined = refined_sorted_scores(bundle, prepared, prob, cell_feats, brightness)
    out = {}
    if "voted" in rules:
        out["voted"] = voted_sorted_scores(bundle, prepared, refined, brightness, in_place="refined" not in rules)
    if "refined" in rules:
        out["refined"] = refined
    return out


def scores_by_rule(bundle: ModelBundle, prepared: PreparedMap, prob: np.ndarray, cell_feats: np.ndarray,
                   rules: list[str | None], rank: np.ndarray | None = None) -> dict[str | None, np.ndarray]:
    """score_points for each of `rules` on one map (None: the bundle's own rule), keyed as given.
    Where both "refined" and "voted" are asked for, each head set's refinement head runs once for
    both (validation and `vpr evaluate` score both)."""
    wanted = {rule: rule or bundle.pipeline.unprojection for rule in rules}
    both = set(HEAD_RULES) <= set(wanted.values()) and bundle.refinement is not None and bundle.vote is not None
    totals = (head_sorted_scores(bundle, prepared, prob, cell_feats, set(HEAD_RULES),
                                 intensity_tables(bundle, prepared, rank)) if both else {})
    return {key: scatter_to_input(prepared.layer_map, totals[rule]) if rule in totals
            else score_points(bundle, prepared, prob, cell_feats, rule, rank) for key, rule in wanted.items()}


def reads_intensity(bundle: ModelBundle, rank: np.ndarray | None, rule: str | None = None) -> bool:
    """Whether scoring with `rule` (the bundle's own unless given) reads the scan's intensity."""
    rule = rule or bundle.pipeline.unprojection
    return rank is not None and ((rule == "voted" and bundle.vote_intensity is not None)
                                 or (rule in HEAD_RULES and bundle.refinement_intensity is not None))


def intensity_tables(bundle: ModelBundle, prepared: PreparedMap, rank: np.ndarray | None) -> IntensityTables | None:
    """The intensity evidence of a map for the bundle's intensity heads, or None where the scan's
    intensity says nothing (`rank` None) or the bundle has no such head."""
    if rank is None or not bundle.reads_intensity():
        return None
    return IntensityTables.of(prepared, rank)


def voted_sorted_scores(bundle: ModelBundle, prepared: PreparedMap, refined: np.ndarray,
                        brightness: IntensityTables | None, in_place: bool = False) -> np.ndarray:
    """The vote over the head's scores (sorted order): the intensity vote where the scan has a
    usable intensity (`brightness`) and the bundle one, else the geometry vote."""
    if brightness is not None and bundle.vote_intensity is not None:
        return vote_scores(bundle.vote_intensity, prepared.points, refined, in_place, brightness)
    return vote_scores(bundle.vote, prepared.points, refined, in_place)


def gated_points(layer_map, tables: MapTables, image_shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(every kept point's neighbourhood's highest cell probability, in the map's sorted order;
    the sorted positions of those at REFINE_GATE or above, which the refinement head judges)."""
    nearby = neighbourhood_max(tables.pixel_max.reshape(image_shape)).reshape(-1)
    sorted_scores = nearby[layer_map.sorted_pixel]
    # int32 positions where the scan allows (as the map's own order): 40 MB less at 10M points.
    return sorted_scores, compact_indices(np.flatnonzero(sorted_scores >= REFINE_GATE), sorted_scores.size)


def refined_sorted_scores(bundle: ModelBundle, prepared: PreparedMap, prob: np.ndarray,
                          cell_feats: np.ndarray, brightness: IntensityTables | None = None) -> np.ndarray:
    """The refinement head's score of every kept point, in the map's sorted order: the head that
    reads the intensity where `brightness` is given and the bundle has one."""
    layer_map = prepared.layer_map
    if bundle.refinement is None:
        raise ValueError(f"model {bundle.name!r} has no refinement head; use eq5 or nearest_sampled")
    head = bundle.refinement_intensity if brightness is not None and bundle.refinement_intensity else bundle.refinement
    brightness = brightness if head.intensity else None
    # Only points near a likely ghost go through the head: a point whose pixel and eight
    # neighbours have no cell at REFINE_GATE or above keeps that neighbourhood's highest cell
    # probability as its score (below the gate, so below any sensible threshold). Most of
    # a scan is such points, and the head's ~50 features a point are what it costs.
    tables = MapTables.of(prob)
    mirror = MirrorGeometry.of(prepared, head.mirror) if head.mirror else None
    sorted_scores, candidates = gated_points(layer_map, tables, prob.shape[1:])
    # In chunks: the point features for a 10M-point scan at once would be 2 GB, and the
    # per-point layer bookkeeping another 0.7 GB. Chunks write disjoint positions, so the
    # threads share `sorted_scores` without a lock; at most `workers` chunks are in memory.
    def score_chunk(start: int) -> None:
        positions = candidates[start:start + REFINE_CHUNK]
        feats = point_features(layer_map, sorted_point_layers(layer_map, positions), prob, cell_feats, tables,
                               mirror, brightness, head.min_range_m)
        with torch.inference_mode():
            sorted_scores[positions] = torch.sigmoid(head(torch.from_numpy(feats))).numpy()

    starts = range(0, candidates.size, REFINE_CHUNK)
    workers = max(1, min(refinement_workers(), len(starts)))
    with ThreadPoolExecutor(workers, thread_name_prefix="vpr-refine") as pool:
        list(pool.map(score_chunk, starts))   # list(): re-raises a chunk's error here
    return sorted_scores
