"""Intensity as the model reads it: the rank within a range band, where a scan's intensity comes
from, the intensity vote, and how a model file and `vpr clean` use it."""
import numpy as np
import pytest
import torch

from model.errors import ScanInputError
from model.evaluation import point_metrics
from model.intensity import range_bands, range_rank, sorted_rank, usable
from model.training import balanced_draw, fit_head
from model.vote import (INTENSITY_FEATURES, VOTE_FEATURES, ImageRanks, IntensityTables, VoteHead, VoxelTables, gated,
                        vote_features, vote_scores)
from tests.conftest import real_fixtures_dir

REAL = real_fixtures_dir()


def points_at(ranges: np.ndarray) -> np.ndarray:
    """Points along x at the given ranges."""
    return np.column_stack([ranges, np.zeros_like(ranges), np.zeros_like(ranges)])


def test_the_rank_is_the_same_for_every_calibration_that_keeps_the_order():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(2000, 3)) * 15
    raw = rng.random(2000)
    rank = range_rank(points, raw)
    for calibrated in (raw * 65535, raw ** 2.2 + 7, np.log(raw + 1e-6)):
        np.testing.assert_array_equal(range_rank(points, calibrated), rank)
    assert rank.min() == 0.0 and rank.max() == 1.0
    # A range compensation reorders returns only within a band's span of ranges (1.25 x).
    ranges = np.linalg.norm(points, axis=1)
    compensated = range_rank(points, raw * (1 + (ranges / 20) ** 2))
    assert 0 < np.abs(compensated - rank).mean() < 0.05


def test_a_point_is_ranked_among_points_of_about_its_own_range_only():
    # At 2 m the values are 1..3, at 40 m 100..300: each band ranks its own from 0 to 1.
    points = points_at(np.array([2.0, 2.01, 2.02, 40.0, 40.1, 40.2]))
    rank = range_rank(points, np.array([1.0, 2.0, 3.0, 100.0, 300.0, 200.0]))
    np.testing.assert_allclose(rank, [0.0, 0.5, 1.0, 0.0, 1.0, 0.5])
    assert len(set(range_bands(points))) == 2


def test_equal_values_share_their_mean_rank_and_a_lone_point_is_in_the_middle():
    points = points_at(np.array([5.0, 5.01, 5.02, 5.03, 90.0]))
    rank = range_rank(points, np.array([1.0, 1.0, 1.0, 4.0, 9.0]))
    np.testing.assert_allclose(rank, [1 / 3, 1 / 3, 1 / 3, 1.0, 0.5])


def test_non_finite_values_rank_lowest():
    points = points_at(np.array([5.0, 5.01, 5.02]))
    np.testing.assert_allclose(range_rank(points, np.array([np.nan, 2.0, 1.0])), [0.0, 1.0, 0.5])


def test_an_intensity_of_one_value_or_none_says_nothing():
    assert not usable(None) and not usable(np.zeros(10)) and not usable(np.full(3, np.nan))
    assert usable(np.array([0.0, 1.0]))
    # Integer scales (read without a float copy) and floats with non-finite values among them.
    assert usable(np.array([3, 7], np.uint16)) and not usable(np.full(5, 9, np.int16))
    assert usable(np.array([np.nan, 1.0, np.inf, 2.0])) and not usable(np.array([np.inf, 1.0, -np.inf, 1.0]))
    with pytest.raises(ValueError, match="shape"):
        range_rank(points_at(np.ones(3)), np.ones(4))


def test_an_npy_scan_takes_its_intensity_from_the_file_beside_it(tmp_path):
    from model.scan_io import read_scan
    from model.scan_io.intensity import scan_intensity

    np.save(tmp_path / "scan.npy", np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32))
    assert scan_intensity(read_scan(tmp_path / "scan.npy")) is None
    values = np.arange(50, dtype=np.float32)
    np.save(tmp_path / "scan.intensity.npy", values)
    np.testing.assert_array_equal(scan_intensity(read_scan(tmp_path / "scan.npy")), values)
    np.save(tmp_path / "scan.intensity.npy", values[:40])
    with pytest.raises(ScanInputError, match=r"scan.intensity.npy: expected 50 intensity values"):
        read_scan(tmp_path / "scan.npy")
    (tmp_path / "scan.npy").rename(tmp_path / "upload")      # no extension: the sidecar is NAME.intensity.npy
    np.save(tmp_path / "upload.intensity.npy", values)
    np.testing.assert_array_equal(scan_intensity(read_scan(tmp_path / "upload")), values)


@pytest.mark.parametrize("name", ["simple.las", "pdal_no-color.ptx", "pdal_test.pts", "pdal_A_B.e57"])
def test_a_format_with_an_intensity_field_gives_it_in_the_files_point_order(name):
    from model.scan_io import read_scan
    from model.scan_io.formats import FORMATS
    from model.scan_io.intensity import scan_intensity

    scan = read_scan(REAL / name)
    intensity = scan_intensity(scan)
    assert intensity is not None and intensity.shape == (len(scan),)
    columns = FORMATS[scan.format].columns(scan)
    np.testing.assert_array_equal(intensity, next(v for k, v in columns.items() if k.lower() == "intensity"))


def test_a_format_without_intensity_gives_none():
    from model.scan_io import read_scan
    from model.scan_io.intensity import scan_intensity

    assert scan_intensity(read_scan(REAL / "tinyCartesianFloatRgb.e57")) is None


def prepared_map(points: np.ndarray):
    from model.config import PipelineConfig
    from model.network import NetworkConfig
    from model.prepare import prepare

    return prepare(points, PipelineConfig(height=64, width=128, normals="gradient"),
                   NetworkConfig.preset("cpu").path_levels)


def glass_scan(seed: int):
    """A patch of ghosts and a patch of real points side by side whose head scores say nothing
    (0.5 +- 0.1 in both: a real room behind a pane looks like a ghost in it), but whose ghosts
    are dim and real points bright among the returns of their range band. In the map's sorted
    order, with the map."""
    rng = np.random.default_rng(seed)
    ghosts = rng.uniform([10, 0, 0], [14, 4, 2], (6000, 3))
    real = rng.uniform([10, 5, 0], [14, 9, 2], (6000, 3))
    points = np.concatenate([ghosts, real])
    labels = np.concatenate([np.ones(6000), np.zeros(6000)]).astype(np.uint8)
    intensity = np.where(labels == 1, rng.uniform(0.0, 0.3, 12000), rng.uniform(0.2, 1.0, 12000))
    prepared = prepared_map(points)
    order = prepared.layer_map.order
    scores = (0.5 + rng.uniform(-0.1, 0.1, order.size)).astype(np.float32)
    return prepared, labels[order], scores, sorted_rank(prepared, intensity)


def test_a_trained_intensity_vote_tells_dim_ghosts_from_bright_rooms_where_the_scores_cannot():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    prepared, labels, scores, rank = glass_scan(1)
    tables = VoxelTables(prepared.points, scores, rank=rank)
    rows, weight = balanced_draw(labels, gated(scores), 8000, rng)
    feats = vote_features(tables, rows, scores, IntensityTables.of(prepared, rank))
    target = torch.from_numpy(np.stack([labels[rows], weight], axis=1).astype(np.float32))
    head = fit_head(torch.from_numpy(feats), target, 16, 400, rng, lr=3e-3,
                    head=VoteHead(VOTE_FEATURES + INTENSITY_FEATURES, 16), stage="vote", log=lambda line: None)
    prepared, labels, scores, rank = glass_scan(2)   # a scan it did not see
    voted = vote_scores(head, prepared.points, scores, brightness=IntensityTables.of(prepared, rank))
    assert point_metrics(labels.astype(bool), voted >= 0.5)["f1"] > 0.9
    assert point_metrics(labels.astype(bool), scores >= 0.5)["f1"] < 0.75


def test_the_intensity_columns_read_the_point_its_voxels_and_its_pixels_returns():
    # Two points in one 0.1 m voxel, two in another 30 m away; pixels 7 and 9, two returns each.
    points = np.array([[3.0, 3.0, 3.0], [3.02, 3.02, 3.02], [33.0, 3.0, 3.0], [33.02, 3.02, 3.02]])
    rank = np.array([0.2, 0.8, 0.4, 0.6], np.float32)
    scores = np.full(4, 0.5, np.float32)
    tables = VoxelTables(points, scores, rank=rank)
    images = ImageRanks(prepared_map(points), rank)
    feats = vote_features(tables, np.arange(4), scores, IntensityTables(np.array([7, 7, 9, 9]), rank, images))
    assert feats.shape == (4, VOTE_FEATURES + INTENSITY_FEATURES)
    np.testing.assert_array_equal(feats[:, :VOTE_FEATURES], VoxelTables(points, scores).features(np.arange(4), scores))
    np.testing.assert_allclose(feats[:, VOTE_FEATURES], rank)                        # own rank
    np.testing.assert_allclose(feats[:, VOTE_FEATURES + 1], [0.5, 0.5, 0.5, 0.5])    # finest voxel's mean rank
    pixel = feats[:, -8:-4]     # nearest return's rank, is the nearest, pixel mean, pixel max
    np.testing.assert_allclose(pixel, [[0.2, 1, 0.5, 0.8], [0.2, 0, 0.5, 0.8], [0.4, 1, 0.5, 0.6], [0.4, 0, 0.5, 0.6]],
                               atol=1e-6)


def test_a_ghosts_image_column_carries_the_rank_of_its_original():
    from tests.conftest import mirror_room

    points, labels = mirror_room()             # a box, and its copy behind a mirror wall at x = 8
    prepared = prepared_map(points)
    order = prepared.layer_map.order
    sorted_labels = labels[order]
    box = np.flatnonzero((points[order, 0] > 1.9) & (points[order, 0] < 4.1) & (sorted_labels == 0))
    rank = np.full(order.size, 0.5, np.float32)
    rank[box] = 0.9                            # the real box bright, its ghost dim
    rank[sorted_labels == 1] = 0.1
    ghosts = np.flatnonzero(sorted_labels == 1)
    columns = ImageRanks(prepared, rank).columns(ghosts)
    found = columns[:, 0] == 1
    assert found.mean() > 0.8                  # behind the wall, with a return near the image
    assert np.median(columns[found, 1]) == pytest.approx(0.9)          # the original's rank
    assert np.median(columns[found, 2]) == pytest.approx(0.1 - 0.9)    # the ghost is dimmer
    first_returns = np.flatnonzero(prepared.layer_map.sorted_pixel != np.roll(prepared.layer_map.sorted_pixel, 1))
    np.testing.assert_array_equal(ImageRanks(prepared, rank).columns(first_returns), 0)


def test_a_vote_head_refuses_inputs_of_the_other_kind():
    prepared, labels, scores, rank = glass_scan(3)
    with pytest.raises(ValueError, match="an intensity vote gives"):
        vote_scores(VoteHead(), prepared.points, scores, brightness=IntensityTables.of(prepared, rank))
    with pytest.raises(ValueError, match="a geometry vote gives"):
        vote_scores(VoteHead(VOTE_FEATURES + INTENSITY_FEATURES), prepared.points, scores)


def test_a_model_file_keeps_its_intensity_vote_and_refuses_one_of_another_width(tmp_path):
    from model.checkpoint import load_bundle, save_bundle
    from tests.test_vote import tiny_bundle

    bundle = tiny_bundle(VoteHead(hidden=8))
    bundle.vote_intensity = VoteHead(VOTE_FEATURES + INTENSITY_FEATURES, 8)
    save_bundle(bundle, tmp_path / "m.pt")
    loaded = load_bundle(tmp_path / "m.pt")
    for a, b in zip(bundle.vote_intensity.state_dict().values(), loaded.vote_intensity.state_dict().values()):
        assert torch.equal(a, b)
    bundle.vote_intensity = VoteHead(VOTE_FEATURES + 3, 8)
    save_bundle(bundle, tmp_path / "odd.pt")
    with pytest.raises(ScanInputError, match="intensity vote reads 26 features"):
        load_bundle(tmp_path / "odd.pt")


def labelled_offices(folder, seed: int, step_deg: float) -> list:
    """Two labelled office scans in the 3DRN layout: the first (seed) with its intensity beside
    it, the second (seed + 1) without."""
    from model.synth import ScannerParams, generate_scan

    paths = []
    for offset in (0, 1):
        scan = generate_scan("office", seed + offset, ScannerParams(step_deg=step_deg), randomize_scanner=False)
        paths.append(folder / f"office_{seed + offset}.npy")
        np.save(paths[-1], np.column_stack([scan.points, scan.labels]).astype(np.float32))
        if offset == 0:
            np.save(folder / f"office_{seed}.intensity.npy", scan.intensity.astype(np.float32))
    return paths


def test_the_intensity_vote_trains_on_the_scans_with_intensity_and_is_calibrated_to_the_models_threshold(tmp_path):
    from model.checkpoint import load_bundle
    from model.evaluation import point_metrics
    from model.inference import predict_cells, score_points
    from model.training import SampleLoader, load_labelled_intensity
    from model.vote_training import calibrate_intensity_vote, train_vote

    paths = labelled_offices(tmp_path, 7003, 0.5)
    bundle = load_bundle()
    loader = SampleLoader(bundle.pipeline, bundle.network.config.path_levels, None)
    with pytest.raises(ValueError, match="usable intensity"):
        train_vote(bundle, paths[1:], steps=10, hidden=8, loader=loader, log=lambda line: None, intensity=True)
    bundle.vote_intensity = train_vote(bundle, paths, steps=60, hidden=8, loader=loader, log=lambda line: None,
                                       intensity=True)
    assert bundle.vote_intensity.in_features == VOTE_FEATURES + INTENSITY_FEATURES
    sample, intensity = loader.load(paths[0]), load_labelled_intensity(paths[0])
    calibration = calibrate_intensity_vote(bundle, [(sample, intensity), (loader.load(paths[1]), None)])
    assert calibration["scans"] == 1
    prob, cell_feats = predict_cells(bundle, sample.prepared)
    rank = sorted_rank(sample.prepared, intensity)
    scores = score_points(bundle, sample.prepared, prob, cell_feats, "voted", rank)
    at_threshold = point_metrics(sample.labels.astype(bool), scores >= bundle.pipeline.threshold)["f1"]
    assert at_threshold == pytest.approx(calibration["best"]["f1"], abs=1e-3)


def test_a_refinement_head_for_intensity_reads_it_where_the_scan_has_it_and_is_kept_in_the_model_file(tmp_path):
    from model import inference
    from model.checkpoint import load_bundle, save_bundle
    from model.prepare import prepare
    from model.refinement import HEAD_INTENSITY_FEATURES, RefinementHead
    from tests.conftest import mirror_room
    from tests.test_inference import plumbing_bundle

    bundle = plumbing_bundle()
    torch.manual_seed(3)
    geometry_head = bundle.refinement
    bundle.refinement_intensity = RefinementHead(geometry_head.in_features + HEAD_INTENSITY_FEATURES, hidden=16,
                                                 mirror=geometry_head.mirror, intensity=True).eval()
    points, _ = mirror_room()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    prob, cell_feats = inference.predict_cells(bundle, prepared)
    rank = sorted_rank(prepared, np.random.default_rng(0).random(len(points)))
    with_intensity = inference.score_points(bundle, prepared, prob, cell_feats, "refined", rank)
    without = inference.score_points(bundle, prepared, prob, cell_feats, "refined")
    assert inference.reads_intensity(bundle, rank, "refined") and not inference.reads_intensity(bundle, None, "refined")
    assert not np.allclose(with_intensity, without)
    bundle.refinement_intensity = None             # the geometry head alone gives what it gave
    np.testing.assert_array_equal(inference.score_points(bundle, prepared, prob, cell_feats, "refined", rank), without)

    bundle.refinement_intensity = RefinementHead(geometry_head.in_features + HEAD_INTENSITY_FEATURES, hidden=16,
                                                 mirror=geometry_head.mirror, intensity=True)
    save_bundle(bundle, tmp_path / "m.pt")
    loaded = load_bundle(tmp_path / "m.pt")
    assert loaded.refinement_intensity.intensity and not loaded.refinement.intensity and loaded.reads_intensity()
    for a, b in zip(bundle.refinement_intensity.state_dict().values(), loaded.refinement_intensity.state_dict().values()):
        assert torch.equal(a, b)


def test_an_intensity_refinement_head_trains_on_the_scans_with_intensity_only(tmp_path):
    from model.refinement import GEOMETRY_FEATURES, HEAD_INTENSITY_FEATURES, MIRROR_FEATURES
    from model.synth import ScannerParams, generate_scan
    from model.training import TrainConfig, train_refinement
    from tests.test_inference import plumbing_bundle

    paths = labelled_offices(tmp_path, 7006, 0.6)
    bundle = plumbing_bundle()
    config = TrainConfig(refine_steps=20, refine_hidden=8, refine_points_per_scan=2000)
    with pytest.raises(ValueError, match="none has usable intensity"):
        train_refinement(bundle.network, paths[1:], bundle.pipeline, config, log=lambda line: None, intensity=True)
    head = train_refinement(bundle.network, paths, bundle.pipeline, config, log=lambda line: None, intensity=True)
    channels = bundle.network.config.channels[-1]
    assert head.intensity
    assert head.in_features == GEOMETRY_FEATURES + MIRROR_FEATURES + HEAD_INTENSITY_FEATURES + channels
