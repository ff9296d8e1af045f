"""A refinement head's floor under the range it reads (RefinementHead.min_range_m): only points
nearer than the floor are read differently, the floor travels in the model file, files written
before it read as no floor, and scripts/set_head_min_range.py writes a renamed copy with one."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from model import inference
from model.checkpoint import load_bundle, save_bundle
from model.prepare import prepare
from model.refinement import point_features
from model.unprojection import sorted_point_layers
from tests.conftest import mirror_room
from tests.test_inference import plumbing_bundle
from tests.test_refinement_features import PIPELINE

ROOT = Path(__file__).resolve().parents[1]


def room_with_a_wall_beside_the_scanner():
    """mirror_room plus a wall 0.3 m beside the scanner, from the floor up: points 0.3-2 m out."""
    points, labels = mirror_room(n_box=3000, n_wall=8000)
    rng = np.random.default_rng(1)
    wall = np.column_stack([rng.uniform(-1.0, 1.0, 4000), np.full(4000, 0.3), rng.uniform(-1.5, 0.5, 4000)])
    return np.concatenate([points, wall]), np.concatenate([labels, np.zeros(len(wall), labels.dtype)])


def test_the_floor_changes_the_range_column_of_near_points_and_nothing_else():
    points, _ = room_with_a_wall_beside_the_scanner()
    prepared = prepare(points, PIPELINE, [0])
    layer_map = prepared.layer_map
    layers = sorted_point_layers(layer_map)
    prob = np.random.default_rng(0).random(layer_map.ranges.shape).astype(np.float32)
    plain = point_features(layer_map, layers, prob)
    floored = point_features(layer_map, layers, prob, min_range_m=2.0)
    near = layers.range < 2.0
    assert near.sum() > 1000 and (~near).sum() > 1000
    np.testing.assert_allclose(floored[near, 0], 2.0 / 50.0, rtol=1e-6)
    np.testing.assert_array_equal(floored[~near], plain[~near])
    np.testing.assert_array_equal(floored[:, 1:], plain[:, 1:])


def test_a_heads_floor_is_saved_read_back_and_used_and_older_files_have_none(tmp_path):
    bundle = plumbing_bundle()
    points, _ = room_with_a_wall_beside_the_scanner()
    prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
    prob, cell_feats = inference.predict_cells(bundle, prepared)
    without = inference.score_points(bundle, prepared, prob, cell_feats, "refined")
    bundle.refinement.min_range_m = 2.0
    path = tmp_path / "floored.pt"
    save_bundle(bundle, path)
    loaded = load_bundle(path)
    assert loaded.refinement.min_range_m == 2.0
    floored = inference.score_points(loaded, prepared, prob, cell_feats, "refined")
    ranges = np.linalg.norm(points, axis=1)
    # Points 2 m out or more are read as before; some nearer ones are scored differently.
    np.testing.assert_array_equal(floored[ranges >= 2.0], without[ranges >= 2.0])
    assert not np.array_equal(floored[ranges < 2.0], without[ranges < 2.0])
    payload = torch.load(path, weights_only=False)
    del payload["refinement"]["min_range_m"]                 # a file written before the floor
    torch.save(payload, path)
    assert load_bundle(path).refinement.min_range_m == 0.0


def run_script(script: str, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, f"scripts/{script}", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


def set_head_min_range(*args) -> subprocess.CompletedProcess:
    return run_script("set_head_min_range.py", *args)


def test_the_script_writes_a_renamed_copy_whose_heads_have_the_floor(tmp_path):
    source, copy = tmp_path / "m.pt", tmp_path / "floored.pt"
    save_bundle(plumbing_bundle(), source)
    done = set_head_min_range(source, "-o", copy, "--min-range", "2.0", "--name", "floored")
    assert done.returncode == 0, done.stderr
    original, floored = load_bundle(source), load_bundle(copy)
    assert floored.name == "floored" and floored.refinement.min_range_m == 2.0
    assert floored.metadata["head_min_range_from"] == {"model": original.name, "sha256": original.sha256,
                                                       "min_range_m": 2.0}
    assert original.refinement.min_range_m == 0.0
    refused = set_head_min_range(source, "-o", copy, "--min-range", "-1", "--name", "x")
    assert refused.returncode != 0 and "--min-range must be 0 or more" in refused.stderr


def labelled_room_file(tmp_path) -> Path:
    points, labels = room_with_a_wall_beside_the_scanner()
    path = tmp_path / "room.npy"
    np.save(path, np.column_stack([points, labels]).astype(np.float32))
    return path


def test_a_head_trained_with_a_floor_is_trained_on_floored_rows_and_keeps_the_floor(tmp_path):
    from model.network import NetworkConfig, VirtualPointNet
    from model.training import TrainConfig, refinement_data, train_refinement
    path = labelled_room_file(tmp_path)
    torch.manual_seed(0)
    network = VirtualPointNet(NetworkConfig.preset("cpu")).eval()
    rows = {floor: refinement_data(network, [path], PIPELINE, 4000, np.random.default_rng(0), min_range_m=floor)[0]
            for floor in (0.0, 2.0)}
    near = (rows[0.0][:, 0] < 2.0 / 50.0).numpy()
    assert near.sum() > 100 and (~near).sum() > 100       # the same points drawn, some of them near
    np.testing.assert_allclose(rows[2.0][near, 0], 2.0 / 50.0, rtol=1e-6)
    np.testing.assert_array_equal(rows[2.0][~near], rows[0.0][~near])
    np.testing.assert_array_equal(rows[2.0][:, 1:], rows[0.0][:, 1:])
    config = TrainConfig(refine_steps=5, refine_hidden=8, refine_min_range_m=2.0)
    head = train_refinement(network, [path], PIPELINE, config, log=lambda line: None)
    assert head.min_range_m == 2.0
    assert train_refinement(network, [path], PIPELINE, config.model_copy(update={"refine_min_range_m": 0.0}),
                            log=lambda line: None).min_range_m == 0.0


def retrain_head(*args) -> subprocess.CompletedProcess:
    return run_script("retrain_head.py", *args)


def test_retrain_head_trains_a_head_with_the_floor_and_seed_asked_for_and_refuses_a_negative_floor(tmp_path):
    source, output, room = tmp_path / "m.pt", tmp_path / "floored.pt", labelled_room_file(tmp_path)
    save_bundle(plumbing_bundle(), source)
    common = ["--name", "floored", "--refine", room, "--val", room, "--steps", "5", "--hidden", "8"]
    done = retrain_head(source, "-o", output, *common, "--min-range", "2.0")
    assert done.returncode == 0, done.stderr
    trained = load_bundle(output)
    assert trained.refinement.min_range_m == 2.0 and trained.metadata["head"]["min_range_m"] == 2.0
    assert trained.metadata["head"]["seed"] == 0                   # the network's, as shipped heads
    reseeded = tmp_path / "reseeded.pt"
    assert retrain_head(source, "-o", reseeded, *common, "--seed", "3").returncode == 0
    other = load_bundle(reseeded)
    assert other.metadata["head"]["seed"] == 3 and other.refinement.min_range_m == 0.0
    assert not torch.equal(other.refinement.mlp[0].weight, trained.refinement.mlp[0].weight)
    refused = retrain_head(source, "-o", tmp_path / "x.pt", *common, "--min-range", "-1")
    assert refused.returncode != 0 and "--min-range must be 0 or more metres" in refused.stderr
