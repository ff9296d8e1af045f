"""`vpr train` and `vpr finetune` as processes, on tiny budgets: the plumbing, not the accuracy."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from plyfile import PlyData, PlyElement

from model.checkpoint import load_bundle
from model.elevation_band import scans_extent
from tests.conftest import mirror_room


def run_vpr(*args, cache_home=None):
    """`vpr ARGS`; the map cache's default directory under `cache_home` (never the user's ~/.cache)."""
    env = dict(os.environ)
    if cache_home is not None:
        env["XDG_CACHE_HOME"] = str(cache_home)
    return subprocess.run([sys.executable, "-m", "cli.main", *map(str, args)], capture_output=True, text=True,
                          timeout=600, env=env)


def write_rooms(directory):
    points, labels = mirror_room()
    np.save(directory / "room_a.npy", np.column_stack([points, labels]).astype(np.float32))
    vertex = np.zeros(len(points), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("label", "u1")])
    vertex["x"], vertex["y"], vertex["z"] = points.T
    vertex["label"] = labels
    PlyData([PlyElement.describe(vertex, "vertex")]).write(str(directory / "room_b.ply"))


def test_train_then_finetune_on_a_labelled_ply(tmp_path):
    write_rooms(tmp_path)
    trained = tmp_path / "trained.pt"
    result = run_vpr("train", "--train", tmp_path / "room_a.npy", "--val", tmp_path / "room_b.ply",
                     "-o", trained, "--steps", "3", "--refine-steps", "3", "--height", "64", "--width", "128",
                     "--refine-hidden", "24", "--refine-activation", "relu", "--name", "tiny",
                     cache_home=tmp_path / "xdg")
    assert result.returncode == 0, result.stderr
    # stderr is no terminal here: plain progress lines, no carriage returns; maps in the default cache.
    assert "\r" not in result.stderr
    assert any(line.startswith("network  3/3  100%") and "F1" in line for line in result.stderr.splitlines())
    assert len(list((tmp_path / "xdg" / "vpr" / "maps").glob("*.npz"))) == 3
    # The history's JSON lines beside the checkpoint (--log-json's default).
    entries = [json.loads(line) for line in (tmp_path / "trained.ckpt.jsonl").read_text().splitlines()]
    assert entries[0]["step"] == 3 and {"loss", "precision", "recall", "f1"} <= set(entries[0])
    assert "validation" in entries[-1]
    bundle = load_bundle(trained)
    assert bundle.name == "tiny" and bundle.refinement is not None
    assert (bundle.refinement.hidden, bundle.refinement.activation) == (24, "relu")
    assert bundle.pipeline.unprojection == "refined" and bundle.metadata["steps"] == 3
    assert bundle.pipeline.layer_scheme == "geometric" and bundle.metadata["train_config"]["lr_schedule"] == "cosine"
    assert set(bundle.metadata["validation"]) >= {"eq5", "nearest_sampled", "refined", "ceiling_eq5"}
    # The elevations judged are those of the training scans (model/elevation_band.py).
    assert bundle.pipeline.elevation_band_deg == pytest.approx(scans_extent([mirror_room()[0]], 180 / 64), abs=1e-4)

    tuned = tmp_path / "tuned.pt"
    result = run_vpr("finetune", "--model", trained, "--train", tmp_path / "room_b.ply", "-o", tuned,
                     "--steps", "2", "--refine-steps", "3", "--quiet", "--no-cache", "--log-json", "-",
                     "--vote", tmp_path / "room_a.npy", "--vote-steps", "3", "--val", tmp_path / "room_a.npy",
                     cache_home=tmp_path / "xdg")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    entries = [json.loads(line) for line in result.stdout.splitlines()]
    assert [entry["step"] for entry in entries if "step" in entry] == [2]
    assert "voted" in entries[-1]["validation"]
    adapted = load_bundle(tuned)
    assert adapted.name == "tiny-finetuned" and adapted.pipeline.height == 64
    assert adapted.pipeline.layer_scheme == "geometric"   # a fine-tuned model keeps its map settings
    assert adapted.metadata["train_scans"] == ["room_b"]
    assert adapted.pipeline.elevation_band_deg == bundle.pipeline.elevation_band_deg   # the same room's extent
    # --vote: the neighbourhood vote trained after the head, and the rule that uses it.
    assert adapted.vote is not None and adapted.pipeline.unprojection == "voted"
    assert adapted.metadata["vote_scans"] == ["room_a"]


def test_scans_without_labels_are_refused(tmp_path):
    points, _ = mirror_room()
    np.save(tmp_path / "plain.npy", points)
    result = run_vpr("train", "--train", tmp_path / "plain.npy", "-o", tmp_path / "m.pt", "--steps", "1",
                     cache_home=tmp_path / "xdg")
    assert result.returncode == 2 and "no label column" in result.stderr and "Traceback" not in result.stderr


def test_a_second_run_reads_its_maps_from_the_cache(tmp_path):
    write_rooms(tmp_path)
    args = ["train", "--train", tmp_path / "room_a.npy", "--val", tmp_path / "room_b.ply", "--steps", "2",
            "--refine-steps", "2", "--height", "64", "--width", "128", "--cache-dir", tmp_path / "maps"]
    first = run_vpr(*args, "-o", tmp_path / "one.pt")
    second = run_vpr(*args, "-o", tmp_path / "two.pt")
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    assert "(2 prepared, 0 from the map cache" in first.stderr
    assert "(0 prepared, 2 from the map cache" in second.stderr
    # The same training from the maps on disk as from the freshly prepared ones ("seconds" differ).
    losses = [[(entry["step"], entry["loss"], entry["f1"]) for entry in load_bundle(tmp_path / name).metadata["history"]]
              for name in ("one.pt", "two.pt")]
    assert losses[0] == losses[1]


def test_a_stop_before_the_first_step_is_refused(tmp_path):
    write_rooms(tmp_path)
    result = run_vpr("train", "--train", tmp_path / "room_a.npy", "-o", tmp_path / "m.pt", "--steps", "4",
                     "--stop-after", "0", cache_home=tmp_path / "xdg")
    assert result.returncode == 2 and "--stop-after must be a step of 1 or more" in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "m.pt").exists()
