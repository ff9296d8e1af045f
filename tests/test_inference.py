"""Scoring points from cell probabilities: every rule gives one score per point, chunking changes nothing."""
import numpy as np
import pytest
import torch

from model import inference
from model.checkpoint import ModelBundle, load_bundle, save_bundle
from model.errors import ScanInputError
from model.config import PipelineConfig
from model.network import NetworkConfig, VirtualPointNet
from model.prepare import prepare
from model.refinement import GEOMETRY_FEATURES, MIRROR_COLUMNS, MIRROR_VERSION, RefinementHead
from tests.conftest import mirror_room


def plumbing_bundle(mirror: int = MIRROR_VERSION, hidden: int = 48, activation: str = "gelu") -> ModelBundle:
    """Untrained weights (plumbing only); `mirror`: the version of the mirror features its head
    reads (as heads trained now do, or vpr-cpu-v4's version 1), or 0 for none (vpr-cpu-v3)."""
    torch.manual_seed(0)
    config = NetworkConfig.preset("cpu")
    head = RefinementHead(GEOMETRY_FEATURES + MIRROR_COLUMNS.get(mirror, 0) + config.channels[-1], mirror=mirror,
                          hidden=hidden, activation=activation)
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


def test_chunks_scored_side_by_side_give_the_serial_scores_and_raise_a_chunks_error(monkeypatch):
    bundle = plumbing_bundle()
    points, _ = mirror_room()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    prob, cell_feats = inference.predict_cells(bundle, prepared)
    monkeypatch.setattr(inference, "REFINE_CHUNK", 500)
    monkeypatch.setattr(inference, "REFINE_GATE", 0.0)          # every point, so many chunks
    scores = {}
    for workers in (1, 3):
        monkeypatch.setattr(inference, "refinement_workers", lambda: workers)
        scores[workers] = inference.score_points(bundle, prepared, prob, cell_feats, "refined")
    assert len(points) > 4 * 500
    assert np.array_equal(scores[1], scores[3])

    def broken(features):
        raise RuntimeError("head failed on this chunk")
    monkeypatch.setattr(bundle.refinement, "forward", broken)
    with pytest.raises(RuntimeError, match="head failed"):
        inference.score_points(bundle, prepared, prob, cell_feats, "refined")


@pytest.mark.parametrize("mirror,hidden,activation", [(0, 48, "gelu"), (1, 48, "gelu"), (2, 48, "gelu"),
                                                      (2, 80, "relu")])
def test_a_saved_bundle_loads_with_the_same_behaviour(tmp_path, mirror, hidden, activation):
    bundle = plumbing_bundle(mirror, hidden, activation)
    path = tmp_path / "m.pt"
    digest = save_bundle(bundle, path)
    loaded = load_bundle(path)
    assert loaded.sha256 == digest and loaded.pipeline == bundle.pipeline
    assert loaded.refinement.mirror == mirror and loaded.refinement.hidden == hidden
    assert loaded.refinement.activation == activation
    points, _ = mirror_room()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    a, cell_feats = inference.predict_cells(bundle, prepared)
    b = inference.predict_cells(loaded, prepared)[0]
    assert np.array_equal(a, b)
    scores = [inference.score_points(m, prepared, a, cell_feats, "refined") for m in (bundle, loaded)]
    assert np.array_equal(*scores)


def test_files_of_v4_and_of_an_unknown_mirror_version_load_as_they_should(tmp_path):
    payload_path = tmp_path / "m.pt"
    save_bundle(plumbing_bundle(1), payload_path)
    payload = torch.load(payload_path, weights_only=False)
    payload["refinement"]["mirror"] = True                  # what vpr-cpu-v4's file holds,
    del payload["refinement"]["hidden"]                     # with a head 48 wide,
    del payload["refinement"]["activation"]                 # GELU
    torch.save(payload, payload_path)
    head = load_bundle(payload_path).refinement
    assert (head.mirror, head.hidden, head.activation) == (1, 48, "gelu")
    payload["refinement"]["mirror"] = max(MIRROR_COLUMNS) + 1
    torch.save(payload, payload_path)
    with pytest.raises(ScanInputError, match="mirror features of version"):
        load_bundle(payload_path)


def test_neighbourhood_max_wraps_in_azimuth_not_in_elevation():
    image = np.zeros((4, 6), dtype=np.float32)
    image[0, 0] = 1.0
    near = inference.neighbourhood_max(image)
    assert near[0, 0] == near[1, 0] == near[0, 1] == near[0, 5] == near[1, 5] == 1.0   # across the seam
    assert near[3, 0] == 0.0 and near[2, 0] == 0.0 and near[0, 2] == 0.0              # no wrap in rows


def test_the_gate_only_skips_points_far_from_any_likely_ghost(monkeypatch):
    bundle = plumbing_bundle()
    points, _ = mirror_room()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    prob, cell_feats = inference.predict_cells(bundle, prepared)
    monkeypatch.setattr(inference, "REFINE_GATE", 0.0)            # every point through the head
    ungated = inference.score_points(bundle, prepared, prob, cell_feats, "refined")
    layer_map = prepared.layer_map
    nearby = np.zeros(len(points), dtype=np.float32)
    nearby[layer_map.order] = inference.neighbourhood_max(prob.max(axis=0)).reshape(-1)[layer_map.sorted_pixel]
    gate = float(np.median(nearby[layer_map.order]))             # half the points skip the head
    monkeypatch.setattr(inference, "REFINE_GATE", gate)
    gated = inference.score_points(bundle, prepared, prob, cell_feats, "refined")
    through = np.zeros(len(points), dtype=bool)
    through[layer_map.order] = nearby[layer_map.order] >= gate
    assert 0 < through.sum() < layer_map.order.size
    # Equal up to float rounding: the MLP's batches differ in size, and BLAS may sum in another order.
    np.testing.assert_allclose(gated[through], ungated[through], atol=1e-6)
    skipped = ~through & np.isin(np.arange(len(points)), layer_map.order)
    assert np.array_equal(gated[skipped], nearby[skipped]) and (gated[skipped] < gate).all()


def test_a_refined_threshold_below_the_gate_is_warned_about():
    from model.clean import clean_points

    bundle = plumbing_bundle()
    bundle.pipeline = bundle.pipeline.model_copy(update={"unprojection": "refined"})
    points, _ = mirror_room()
    low = clean_points(points, bundle, threshold=inference.REFINE_GATE / 2)
    assert len(low.warnings) == 1 and "below the refinement gate" in low.warnings[0]
    assert not clean_points(points, bundle, threshold=0.5).warnings
    assert not clean_points(points, bundle.with_rule("eq5", inference.REFINE_GATE / 2)).warnings


def test_a_bundle_with_another_rule_takes_the_threshold_calibrated_for_it():
    from model.errors import ScanInputError

    network = VirtualPointNet(NetworkConfig.preset("cpu")).eval()
    pipeline = PipelineConfig(height=64, width=128, unprojection="nearest_sampled", threshold=0.4)
    selection = {"validation_best": {"eq5": {"threshold": 0.65, "f1": 0.79}}}
    bundle = ModelBundle("m", pipeline, network, metadata={"selection": selection})
    assert bundle.with_rule("eq5").pipeline.threshold == 0.65
    assert bundle.with_rule("eq5", 0.3).pipeline.threshold == 0.3
    assert bundle.with_rule("nearest_sampled").pipeline.threshold == 0.4
    assert bundle.pipeline.unprojection == "nearest_sampled"      # the loaded model is left as it was
    assert bundle.with_rule("eq5").network is bundle.network     # the weights are shared, not copied
    with pytest.raises(ScanInputError, match="no threshold calibrated"):
        ModelBundle("m", pipeline, network).with_rule("eq5")
    with pytest.raises(ScanInputError, match="no refinement head"):
        bundle.with_rule("refined")
    with pytest.raises(ScanInputError, match="unknown unprojection rule"):
        bundle.with_rule("closest")


def test_flip_averaging_judges_a_map_and_its_mirror_image_alike():
    """With `flip_average` the network's judgement is the mean over the map and its mirror image,
    so the mirrored map gets the mirror image of the judgement (exactly: flipping twice is the
    identity), where the network alone gives no such symmetry."""
    from dataclasses import replace

    bundle = plumbing_bundle()
    points, _ = mirror_room()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    mirrored = replace(prepared, features=np.ascontiguousarray(prepared.features[..., ::-1]),
                       keys=[keys.flipped() for keys in prepared.keys])
    both = prepared.layer_map.valid & prepared.layer_map.valid[..., ::-1]
    plain = inference.predict_cells(bundle, prepared)
    bundle.pipeline = bundle.pipeline.model_copy(update={"flip_average": True})
    averaged, averaged_mirrored = inference.predict_cells(bundle, prepared), inference.predict_cells(bundle, mirrored)
    assert np.allclose(averaged_mirrored[1], averaged[1][:, :, ::-1], atol=1e-5)
    assert np.allclose(np.where(both, averaged_mirrored[0][..., ::-1], 0), np.where(both, averaged[0], 0), atol=1e-6)
    assert not np.allclose(plain[1], averaged[1], atol=1e-5)
