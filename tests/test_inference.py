"""Scoring points from cell probabilities: every rule gives one score per point, chunking changes nothing."""
import numpy as np
import torch

from model import inference
from model.checkpoint import ModelBundle, load_bundle, save_bundle
from model.config import PipelineConfig
from model.network import NetworkConfig, VirtualPointNet
from model.prepare import prepare
from model.refinement import GEOMETRY_FEATURES, RefinementHead
from tests.conftest import mirror_room


def plumbing_bundle() -> ModelBundle:
    torch.manual_seed(0)
    config = NetworkConfig.preset("cpu")
    head = RefinementHead(GEOMETRY_FEATURES + config.channels[-1])
    return ModelBundle("untrained", PipelineConfig(height=64, width=128, normals="gradient"),
                       VirtualPointNet(config), head).eval()


def test_every_rule_scores_every_point_and_chunks_do_not_matter(monkeypatch):
    bundle = plumbing_bundle()
    points, _ = mirror_room()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    prob, cell_feats = inference.predict_cells(bundle, prepared)
    for rule in ("eq5", "nearest_sampled", "refined"):
        scores = inference.score_points(bundle, prepared, prob, cell_feats, rule)
        assert scores.shape == (len(points),) and scores.dtype == np.float32
        assert ((scores >= 0) & (scores <= 1)).all()
    whole = inference.score_points(bundle, prepared, prob, cell_feats, "refined")
    monkeypatch.setattr(inference, "REFINE_CHUNK", 1000)
    assert np.allclose(inference.score_points(bundle, prepared, prob, cell_feats, "refined"), whole, atol=1e-6)


def test_a_saved_bundle_loads_with_the_same_behaviour(tmp_path):
    bundle = plumbing_bundle()
    path = tmp_path / "m.pt"
    digest = save_bundle(bundle, path)
    loaded = load_bundle(path)
    assert loaded.sha256 == digest and loaded.pipeline == bundle.pipeline
    points, _ = mirror_room()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    a = inference.predict_cells(bundle, prepared)[0]
    b = inference.predict_cells(loaded, prepared)[0]
    assert np.array_equal(a, b)
