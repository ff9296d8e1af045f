"""The neighbourhood vote: its voxel features, its gate, what it learns, and its place in a model file."""
import numpy as np
import pytest
import torch

from model.checkpoint import ModelBundle, load_bundle, save_bundle
from model.config import PipelineConfig
from model.errors import ScanInputError
from model.evaluation import point_metrics
from model.network import NetworkConfig, VirtualPointNet
from model.refinement import RefinementHead
from model.training import balanced_draw, fit_head
from model.vote import GRIDS, VOTE_FEATURES, VoteHead, base_cells, gated, grid_buckets, VoxelTables, table_bits, vote_scores


def two_clusters() -> tuple[np.ndarray, np.ndarray]:
    """40 points inside one 0.1 m voxel at (1.02, 1.02, 1.02) scored 0.8, and 10 points 30 m away
    inside another scored 0.2."""
    rng = np.random.default_rng(0)
    near = np.full((40, 3), 1.02) + rng.uniform(0, 0.03, (40, 3))
    far = np.full((10, 3), 31.02) + rng.uniform(0, 0.03, (10, 3))
    return np.concatenate([near, far]), np.concatenate([np.full(40, 0.8), np.full(10, 0.2)]).astype(np.float32)


def test_each_point_reads_its_voxel_mean_and_count_on_the_unshifted_finest_grid():
    points, scores = two_clusters()
    tables = VoxelTables(points, scores)
    feats = tables.features(np.arange(50), scores)
    assert feats.shape == (50, VOTE_FEATURES)
    np.testing.assert_allclose(feats[:, 1], scores)
    np.testing.assert_allclose(feats[:, 2], np.linalg.norm(points, axis=1) / 50, rtol=1e-5)
    # Column 3 and 4: the 0.1 m grid unshifted, whose voxel holds each cluster whole.
    np.testing.assert_allclose(feats[:40, 3], 0.8, rtol=1e-6)
    np.testing.assert_allclose(feats[40:, 3], 0.2, rtol=1e-6)
    np.testing.assert_allclose(feats[:40, 4], np.log1p(40) * 0.2, rtol=1e-6)
    np.testing.assert_allclose(feats[40:, 4], np.log1p(10) * 0.2, rtol=1e-6)


def test_a_voxel_mixes_the_scores_of_the_points_it_holds():
    points, scores = two_clusters()
    scores = scores.copy()
    scores[:20] = 0.0                              # half of the near cluster
    feats = VoxelTables(points, scores).features(np.arange(40), scores)
    np.testing.assert_allclose(feats[:, 3], 0.4, rtol=1e-6)   # (20 * 0 + 20 * 0.8) / 40


def test_the_bucket_table_grows_with_the_scan_within_its_bounds():
    assert table_bits(10) == 16
    assert table_bits(1_000_000) == 19
    assert table_bits(100_000_000) == 20


def constant_head(logit: float) -> VoteHead:
    head = VoteHead()
    with torch.no_grad():
        for parameter in head.parameters():
            parameter.zero_()
        head.mlp[-1].bias.fill_(logit)
    return head.eval()


def test_points_far_from_any_likely_ghost_keep_their_scores():
    points, scores = two_clusters()
    scores = np.where(np.arange(50) < 40, 0.6, 0.01).astype(np.float32)   # far cluster below the gate
    voted = vote_scores(constant_head(3.0), points, scores)
    np.testing.assert_allclose(voted[:40], 1 / (1 + np.exp(-3.0)), rtol=1e-5)
    np.testing.assert_allclose(voted[40:], 0.01)


def test_an_empty_scan_votes_nothing():
    assert vote_scores(constant_head(0.0), np.zeros((0, 3)), np.zeros(0, np.float32)).shape == (0,)


def patchy_scan(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surfaces of 0.5 m patches, each all virtual or all real; each point's score is its label's
    with a third of the points flipped: the per-point errors a head makes, scattered in patches
    that are right as a whole."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-20, 20, (300, 3))
    patch_labels = (rng.random(300) < 0.3).astype(np.uint8)
    which = rng.integers(0, 300, 30000)
    points = centres[which] + rng.uniform(-0.25, 0.25, (30000, 3))
    labels = patch_labels[which]
    flipped = rng.random(30000) < 0.33
    scores = np.where(flipped, 1 - labels, labels) * 0.6 + 0.2 + rng.uniform(-0.1, 0.1, 30000)
    return points, labels, scores.astype(np.float32)


def test_a_trained_vote_corrects_scattered_errors_within_coherent_patches():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    points, labels, scores = patchy_scan(1)
    tables = VoxelTables(points, scores)
    rows, weight = balanced_draw(labels, gated(scores), 20000, rng)
    target = torch.from_numpy(np.stack([labels[rows], weight], axis=1).astype(np.float32))
    head = fit_head(torch.from_numpy(tables.features(rows, scores)), target, 32, 600, rng,
                    lr=3e-3, head=VoteHead(), stage="vote", log=lambda line: None)
    points, labels, scores = patchy_scan(2)         # a scan it did not see
    before = point_metrics(labels.astype(bool), scores >= 0.5)["f1"]
    after = point_metrics(labels.astype(bool), vote_scores(head, points, scores) >= 0.5)["f1"]
    assert before < 0.7 and after > 0.9


def tiny_bundle(vote: VoteHead | None) -> ModelBundle:
    torch.manual_seed(0)
    network = VirtualPointNet(NetworkConfig.preset("cpu"))
    return ModelBundle("tiny", PipelineConfig(height=64, width=128, normals="gradient", unprojection="refined",
                                              threshold=0.5), network, RefinementHead(10), vote=vote).eval()


def test_a_model_file_keeps_its_vote_head(tmp_path):
    vote = VoteHead(hidden=8)
    save_bundle(tiny_bundle(vote), tmp_path / "m.pt")
    loaded = load_bundle(tmp_path / "m.pt")
    assert loaded.vote is not None and loaded.vote.hidden == 8
    for a, b in zip(vote.state_dict().values(), loaded.vote.state_dict().values()):
        assert torch.equal(a, b)


def test_a_model_without_a_vote_head_refuses_the_voted_rule_by_name(tmp_path):
    save_bundle(tiny_bundle(None), tmp_path / "m.pt")
    loaded = load_bundle(tmp_path / "m.pt")
    assert loaded.vote is None
    with pytest.raises(ScanInputError, match="no vote head"):
        loaded.with_rule("voted", 0.5)



def test_the_voted_rule_votes_on_the_refined_scores_of_the_points_in_input_order():
    from model import inference
    from model.prepare import prepare
    from tests.conftest import mirror_room
    from tests.test_inference import plumbing_bundle

    bundle = plumbing_bundle()
    torch.manual_seed(1)
    bundle.vote = VoteHead().eval()            # untrained: this checks the plumbing, not the labels
    points, _ = mirror_room()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    prob, cell_feats = inference.predict_cells(bundle, prepared)
    refined = inference.score_points(bundle, prepared, prob, cell_feats, "refined")
    voted = inference.score_points(bundle, prepared, prob, cell_feats, "voted")
    assert voted.shape == (len(points),) and not np.allclose(voted, refined)
    # The vote's features do not depend on the points' order: in input order it gives the same.
    np.testing.assert_allclose(voted, vote_scores(bundle.vote, points, refined), atol=1e-6)


def test_scoring_several_rules_at_once_gives_what_each_rule_gives_alone():
    from model import inference
    from model.prepare import prepare
    from tests.conftest import mirror_room
    from tests.test_inference import plumbing_bundle

    bundle = plumbing_bundle()
    torch.manual_seed(2)
    bundle.vote = VoteHead().eval()            # untrained: the sharing is under test, not the labels
    bundle.pipeline = bundle.pipeline.model_copy(update={"unprojection": "voted"})
    points, _ = mirror_room()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    prob, cell_feats = inference.predict_cells(bundle, prepared)
    together = inference.scores_by_rule(bundle, prepared, prob, cell_feats, [None, "refined", "voted", "eq5"])
    for rule in ("refined", "voted", "eq5"):
        np.testing.assert_array_equal(together[rule], inference.score_points(bundle, prepared, prob, cell_feats, rule))
    np.testing.assert_array_equal(together[None], together["voted"])   # None: the bundle's own rule


def test_grid_buckets_hash_each_voxels_integer_coordinates():
    """The bucket of a base cell's voxel on every grid: floor((cell + shift) / 2**level) per axis,
    hashed with wrapping int32 products, masked to the table (computed a column at a time)."""
    rng = np.random.default_rng(4)
    cells = base_cells(rng.uniform(-90, 90, size=(5000, 3)))
    bits = 16
    for level, shift in GRIDS:
        offset = int(shift * (1 << level))
        voxel = np.floor_divide(cells.astype(np.int64) + offset, 1 << level)
        mixed = np.zeros(len(cells), np.int64)
        for axis, factor in enumerate((73856093, 19349663, 83492791)):
            product = (voxel[:, axis] * factor) & 0xFFFFFFFF      # int32 wrap-around, as bits
            mixed ^= product
        expected = (mixed & ((1 << bits) - 1)).astype(np.int32)
        assert np.array_equal(grid_buckets(cells, level, shift, bits), expected), (level, shift)
