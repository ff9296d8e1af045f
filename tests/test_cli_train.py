"""`vpr train` and `vpr finetune` as processes, on tiny budgets: the plumbing, not the accuracy."""
import subprocess
import sys

import numpy as np
from plyfile import PlyData, PlyElement

from model.checkpoint import load_bundle
from tests.conftest import mirror_room


def run_vpr(*args):
    return subprocess.run([sys.executable, "-m", "cli.main", *map(str, args)], capture_output=True, text=True,
                          timeout=600)


def test_train_then_finetune_on_a_labelled_ply(tmp_path):
    points, labels = mirror_room()
    np.save(tmp_path / "room_a.npy", np.column_stack([points, labels]).astype(np.float32))
    vertex = np.zeros(len(points), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("label", "u1")])
    vertex["x"], vertex["y"], vertex["z"] = points.T
    vertex["label"] = labels
    PlyData([PlyElement.describe(vertex, "vertex")]).write(str(tmp_path / "room_b.ply"))

    trained = tmp_path / "trained.pt"
    result = run_vpr("train", "--train", tmp_path / "room_a.npy", "--val", tmp_path / "room_b.ply",
                     "-o", trained, "--steps", "3", "--refine-steps", "3", "--height", "64", "--width", "128",
                     "--name", "tiny")
    assert result.returncode == 0, result.stderr
    bundle = load_bundle(trained)
    assert bundle.name == "tiny" and bundle.refinement is not None
    assert bundle.pipeline.unprojection == "refined" and bundle.metadata["steps"] == 3
    assert set(bundle.metadata["validation"]) >= {"eq5", "nearest_sampled", "refined", "ceiling_eq5"}

    tuned = tmp_path / "tuned.pt"
    result = run_vpr("finetune", "--model", trained, "--train", tmp_path / "room_b.ply", "-o", tuned,
                     "--steps", "2", "--refine-steps", "3")
    assert result.returncode == 0, result.stderr
    adapted = load_bundle(tuned)
    assert adapted.name == "tiny-finetuned" and adapted.pipeline.height == 64
    assert adapted.metadata["train_scans"] == ["room_b"]


def test_scans_without_labels_are_refused(tmp_path):
    points, _ = mirror_room()
    np.save(tmp_path / "plain.npy", points)
    result = run_vpr("train", "--train", tmp_path / "plain.npy", "-o", tmp_path / "m.pt", "--steps", "1")
    assert result.returncode == 2 and "no label column" in result.stderr and "Traceback" not in result.stderr
