"""One score per point (probability of being virtual) from any of the methods we evaluate."""
from __future__ import annotations

import numpy as np

from model.checkpoint import ModelBundle
from model.elevation_band import inside_band
from model.unprojection import UNPROJECTION_RULES


# `inside` not given: method_scores checks the model's elevations itself.
_UNCHECKED = object()


def judged_mask(points: np.ndarray, bundle: ModelBundle) -> np.ndarray | None:
    """The points the model judges (inside the elevations it was trained on), None for all."""
    return inside_band(points, bundle.pipeline.elevation_band_deg)


def method_scores(points: np.ndarray, labels: np.ndarray, methods: list[str],
                  bundle: ModelBundle | None, intensity: np.ndarray | None = None,
                  inside=_UNCHECKED, gate_threshold: float | None = None) -> dict[str, np.ndarray]:
    """Scores of every method on one scan; the model runs once for all its unprojection rules.
    `labels` are used only by the ceilings (perfect cell labels, unprojected); `intensity` (input
    order) only by a model's intensity vote; `inside`: judged_mask(points, bundle) where the
    caller has it already (the check is ~0.3 s at 10M points). `gate_threshold`: the "model"
    scores with the model's region gate applied at this threshold, as `vpr clean` removes them
    (model/ghost_regions.py); None: as the rule gives them."""
    from model.baselines.outlier_filters import radius_scores, statistical_scores
    from model.baselines.symmetry import symmetry_scores

    out: dict[str, np.ndarray] = {}
    model_methods = [m for m in methods if m == "model" or m in UNPROJECTION_RULES or m.startswith("ceiling_")]
    if model_methods:
        from model.inference import predict_cells, scores_by_rule
        from model.intensity import sorted_rank
        from model.prepare import prepare
        from model.unprojection import cell_labels_from_points, unproject_eq5, unproject_nearest_sampled

        # The model judges the elevations it was trained on; points outside score 0, as in `vpr clean`.
        if inside is _UNCHECKED:
            inside = judged_mask(points, bundle)
        judged = (points, labels, intensity) if inside is None else (
            points[inside], labels[inside], None if intensity is None else np.asarray(intensity)[inside])
        prepared = prepare(judged[0], bundle.pipeline, bundle.network.config.path_levels)
        model_out = {}
        for method in model_methods:
            if method.startswith("ceiling_"):
                cells = cell_labels_from_points(prepared.layer_map, judged[1])
                rule = unproject_eq5 if method == "ceiling_eq5" else unproject_nearest_sampled
                model_out[method] = rule(prepared.layer_map, cells)
        # "model" is the bundle's own rule (None to scores_by_rule).
        rules = {m: None if m == "model" else m for m in model_methods if not m.startswith("ceiling_")}
        if rules:
            prob, cell_feats = predict_cells(bundle, prepared)
            rank = sorted_rank(prepared, judged[2]) if bundle.reads_intensity() else None
            scores = scores_by_rule(bundle, prepared, prob, cell_feats, list(rules.values()), rank)
            model_out.update({method: scores[rule] for method, rule in rules.items()})
            gate = bundle.pipeline.region_gate
            if "model" in model_out and gate is not None and gate_threshold is not None:
                from model.ghost_regions import gate_mapped_scores

                model_out["model"] = gate_mapped_scores(judged[0], model_out["model"], gate_threshold, gate,
                                                        prepared.layer_map)[0]
        for method, scores in model_out.items():
            out[method] = scores if inside is None else _scattered(scores, inside)
    baselines = {"symmetry": symmetry_scores, "statistical": statistical_scores, "radius": radius_scores}
    for method in methods:
        if method in baselines:
            out[method] = baselines[method](points)
    return out


def _scattered(scores: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Scores of the judged points back to every point; the others score 0 (kept)."""
    out = np.zeros(len(inside), dtype=scores.dtype)
    out[inside] = scores
    return out
