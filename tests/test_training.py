"""Training: flips that keep the geometry, learning on a small scene, checkpoints that resume."""
import numpy as np
import pytest
import torch

from model.config import PipelineConfig
from model.network import NetworkConfig, VirtualPointNet
from model.prepare import prepare
from model.training import (Sample, TrainConfig, checkpoint_seconds, learning_rate, network_inputs, network_sample,
                            train_network)
from model.unprojection import cell_labels_from_points
from tests.conftest import mirror_room

PIPELINE = PipelineConfig(height=64, width=128, normals="gradient")
LEVELS = NetworkConfig.preset("cpu").path_levels


def small_sample(seed=0, flip_y=False) -> Sample:
    points, labels = mirror_room(seed)
    if flip_y:
        points = points * np.array([1.0, -1.0, 1.0])
    prepared = prepare(points, PIPELINE, LEVELS)
    return Sample("room", prepared, labels, cell_labels_from_points(prepared.layer_map, labels))


def test_a_flipped_map_is_the_map_of_the_mirrored_cloud():
    direct, mirrored = small_sample(), small_sample(flip_y=True)
    assert np.array_equal(direct.prepared.layer_map.valid[..., ::-1], mirrored.prepared.layer_map.valid)
    assert np.allclose(direct.prepared.features[..., ::-1], mirrored.prepared.features, atol=1e-4)
    # The keys of the flipped map are those of the mirrored cloud on every level, up to the few
    # pairs whose sample sits within rounding of a pixel border.
    for keys, keys_mirrored in zip(direct.prepared.keys, mirrored.prepared.keys):
        flipped = keys.flipped()
        a = set(zip(flipped.row.tolist(), flipped.col.tolist()))
        b = set(zip(keys_mirrored.row.tolist(), keys_mirrored.col.tolist()))
        assert len(a ^ b) <= 0.02 * max(len(a), 1), (len(a), len(b), len(a ^ b))


def test_network_inputs_flip_features_labels_and_keys_together():
    sample = network_sample(small_sample())
    features, paths, cells, valid = network_inputs(sample, flip=True)
    assert torch.equal(cells[0], torch.from_numpy(np.ascontiguousarray(sample.cells[..., ::-1])))
    assert torch.equal(valid[0], torch.from_numpy(np.ascontiguousarray(sample.valid[..., ::-1])))
    assert paths[0].num_edges == sample.keys[0].row.size


def test_training_lowers_the_loss_and_resumes(tmp_path):
    torch.manual_seed(0)
    sample = network_sample(small_sample())
    network = VirtualPointNet(NetworkConfig.preset("cpu"))
    config = TrainConfig(steps=40, lr=3e-3, validate_every=10, checkpoint_every=10, flip_probability=0.5)
    checkpoint = tmp_path / "state.ckpt"
    history = train_network(network, [sample], [], PIPELINE, config, checkpoint, log=lambda m: None)
    assert history[-1]["loss"] < 0.7 * history[0]["loss"], history
    messages = []
    resumed = VirtualPointNet(NetworkConfig.preset("cpu"))
    more = train_network(resumed, [sample], [], PIPELINE, config.model_copy(update={"steps": 50}),
                         checkpoint, log=messages.append)
    assert messages[0] == "resumed from step 40"
    assert [h["step"] for h in more] == [10, 20, 30, 40, 50]
    # Time counts over both runs: the resumed run's entries continue from the first run's.
    seconds = [h["seconds"] for h in more]
    assert seconds == sorted(seconds) and seconds[3] == history[-1]["seconds"]
    assert checkpoint_seconds(checkpoint) >= seconds[-1] > history[-1]["seconds"]


def test_the_best_validated_network_is_kept(tmp_path):
    torch.manual_seed(0)
    full = small_sample()
    config = TrainConfig(steps=30, lr=3e-3, validate_every=10, checkpoint_every=10)
    network = VirtualPointNet(NetworkConfig.preset("cpu"))
    messages = []
    history = train_network(network, [network_sample(full)], [full], PIPELINE, config, tmp_path / "s.ckpt",
                            log=messages.append)
    best = max(history, key=lambda entry: entry["f1"])
    assert messages[-1].startswith(f"keeping the network of step {best['step']}")
    from model.training import validate
    assert validate(network, [full], PIPELINE)["f1"] == best["f1"]


def test_the_learning_rate_follows_a_cosine_from_lr_to_its_final_share():
    cosine = TrainConfig(steps=101, lr=1e-3, lr_final_ratio=0.1)
    rates = [learning_rate(cosine, step) for step in range(101)]
    assert rates[0] == pytest.approx(1e-3) and rates[-1] == pytest.approx(1e-4)
    assert rates[50] == pytest.approx(0.5 * (1e-3 + 1e-4))
    assert all(a > b for a, b in zip(rates, rates[1:]))
    constant = cosine.model_copy(update={"lr_schedule": "constant"})
    assert {learning_rate(constant, step) for step in range(101)} == {1e-3}


def test_a_resumed_run_continues_the_schedule_where_it_stopped(tmp_path):
    torch.manual_seed(0)
    sample = network_sample(small_sample())
    config = TrainConfig(steps=6, lr=1e-3, validate_every=3, checkpoint_every=3)
    checkpoint = tmp_path / "state.ckpt"
    train_network(VirtualPointNet(NetworkConfig.preset("cpu")), [sample], [], PIPELINE,
                  config.model_copy(update={"steps": 3}), checkpoint, log=lambda m: None)
    # Resumed with the full budget: the rate of step 6 is the full schedule's, not a restart's.
    train_network(VirtualPointNet(NetworkConfig.preset("cpu")), [sample], [], PIPELINE, config, checkpoint,
                  log=lambda m: None)
    state = torch.load(checkpoint, weights_only=True)
    assert state["step"] == 6
    assert state["optimizer"]["param_groups"][0]["lr"] == pytest.approx(learning_rate(config, 5))
    assert learning_rate(config, 5) == pytest.approx(config.lr * config.lr_final_ratio)


def test_a_run_stopped_early_keeps_the_longer_schedule_and_goes_on_when_run_again(tmp_path):
    torch.manual_seed(0)
    val = [small_sample()]
    sample = network_sample(val[0])
    config = TrainConfig(steps=8, lr=1e-3, validate_every=2, checkpoint_every=2, snapshot_every=2)
    checkpoint = tmp_path / "state.ckpt"
    history = train_network(VirtualPointNet(NetworkConfig.preset("cpu")), [sample], val, PIPELINE,
                            config.model_copy(update={"stop_after": 4}), checkpoint, log=lambda m: None)
    state = torch.load(checkpoint, weights_only=True)
    # Four steps done, at the rates of an 8-step cosine (not a 4-step one, which ends at the final rate).
    assert state["step"] == 4 and [entry["step"] for entry in history] == [2, 4]
    assert state["optimizer"]["param_groups"][0]["lr"] == pytest.approx(learning_rate(config, 3))
    assert learning_rate(config, 3) > 2 * config.lr * config.lr_final_ratio
    assert sorted(p.name for p in (tmp_path / "state.snapshots").glob("step_*.pt")) == ["step_000002.pt", "step_000004.pt"]
    # Run again without the stop: it goes on from step 4 to the end of the schedule.
    history = train_network(VirtualPointNet(NetworkConfig.preset("cpu")), [sample], val, PIPELINE, config,
                            checkpoint, log=lambda m: None)
    assert torch.load(checkpoint, weights_only=True)["step"] == 8 and [e["step"] for e in history] == [2, 4, 6, 8]
    assert config.model_copy(update={"stop_after": 20}).last_step == 8
    # A stop the checkpoint has passed trains nothing and says so.
    messages = []
    train_network(VirtualPointNet(NetworkConfig.preset("cpu")), [sample], val, PIPELINE,
                  config.model_copy(update={"stop_after": 4}), checkpoint, log=messages.append)
    assert torch.load(checkpoint, weights_only=True)["step"] == 8
    assert any("past --stop-after 4: nothing to train" in message for message in messages)


def test_refinement_data_samples_both_classes_and_weights_them_to_the_scans_balance(tmp_path):
    from model.refinement import GEOMETRY_FEATURES, MIRROR_FEATURES
    from model.training import refinement_data

    points, labels = mirror_room()
    path = tmp_path / "room.npy"
    np.save(path, np.column_stack([points, labels]).astype(np.float32))
    per_scan = 200   # fewer than the room's ghosts: real points must still be drawn
    assert labels.sum() > per_scan
    torch.manual_seed(0)
    network = VirtualPointNet(NetworkConfig.preset("cpu"))
    feats, target = refinement_data(network, [path], PIPELINE, per_scan, np.random.default_rng(0))
    drawn, weight = target[:, 0].numpy(), target[:, 1].numpy()
    # Heads trained now read the mirror features too.
    assert feats.shape == (per_scan, GEOMETRY_FEATURES + MIRROR_FEATURES + network.config.channels[-1])
    assert (drawn == 1).sum() == per_scan // 2 and (drawn == 0).sum() == per_scan - per_scan // 2
    kept_labels = labels[prepare(points, PIPELINE, LEVELS).layer_map.order]   # the points the map keeps
    assert weight[drawn == 1].sum() == pytest.approx(kept_labels.sum())
    assert weight[drawn == 0].sum() == pytest.approx(kept_labels.size - kept_labels.sum())


def network_and_head_on_a_room(tmp_path, **config):
    """A seeded untrained network, a head trained 5 steps on it (TrainConfig `config`) on
    mirror_room, and the room's (points, labels) and labelled file."""
    from model.training import train_refinement
    points, labels = mirror_room()
    path = tmp_path / "room.npy"
    np.save(path, np.column_stack([points, labels]).astype(np.float32))
    torch.manual_seed(0)
    network = VirtualPointNet(NetworkConfig.preset("cpu")).eval()
    head = train_refinement(network, [path], PIPELINE, TrainConfig(refine_steps=5, refine_hidden=8, **config),
                            log=lambda line: None)
    return network, head, (points, labels), path


def test_a_head_on_the_wall_mirror_columns_is_saved_with_its_version_and_scores_a_scan(tmp_path):
    from model.checkpoint import ModelBundle, load_bundle, save_bundle
    from model.inference import predict_cells, score_points
    from model.refinement import GEOMETRY_FEATURES, MIRROR_COLUMNS

    network, head, (points, labels), _ = network_and_head_on_a_room(tmp_path, refine_mirror=3)
    assert head.mirror == 3 and head.in_features == GEOMETRY_FEATURES + MIRROR_COLUMNS[3] + network.config.channels[-1]
    bundle = ModelBundle("wall-mirror-head", PIPELINE.model_copy(update={"unprojection": "refined"}), network, head)
    save_bundle(bundle, tmp_path / "model.pt")
    loaded = load_bundle(tmp_path / "model.pt")
    assert loaded.refinement.mirror == 3
    prepared = prepare(points, PIPELINE, LEVELS)
    prob, cell_feats = predict_cells(loaded, prepared)
    scores = score_points(loaded, prepared, prob, cell_feats)
    assert scores.shape == (len(points),) and np.isfinite(scores).all() and ((scores >= 0) & (scores <= 1)).all()


def test_snapshots_keep_the_network_every_so_many_steps_and_one_is_chosen_by_the_validation_groups(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from model.checkpoint import ModelBundle, load_bundle, save_bundle
    from model.training import snapshot_dir

    torch.manual_seed(0)
    network = VirtualPointNet(NetworkConfig.preset("cpu"))
    config = TrainConfig(steps=6, lr=3e-3, checkpoint_every=3, snapshot_every=2)
    checkpoint = tmp_path / "run.ckpt"
    train_network(network, [network_sample(small_sample())], [], PIPELINE, config, checkpoint, log=lambda m: None)
    snapshots = sorted(p.name for p in snapshot_dir(checkpoint).iterdir())
    assert snapshots == ["step_000002.pt", "step_000004.pt", "step_000006.pt"]
    last = torch.load(snapshot_dir(checkpoint) / "step_000006.pt", weights_only=True)
    assert all(torch.equal(last[k], v) for k, v in network.state_dict().items())

    save_bundle(ModelBundle("run", PIPELINE, network.eval()), tmp_path / "run.pt")
    for group, seed in (("a", 1), ("b", 2)):
        points, labels = mirror_room(seed)
        (tmp_path / group).mkdir()
        np.save(tmp_path / group / "room.npy", np.column_stack([points, labels]).astype(np.float32))
    out = tmp_path / "kept.pt"
    root = Path(__file__).resolve().parents[1]

    def select(*options: str):
        """scripts/select_snapshot.py on the run with groups a and b, and these options."""
        out.unlink(missing_ok=True)
        return subprocess.run([sys.executable, "scripts/select_snapshot.py", str(tmp_path / "run.pt"), "-o", str(out),
                               "--group", f"a={tmp_path / 'a'}", "--group", f"b={tmp_path / 'b'}", *options],
                              cwd=root, env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
                              capture_output=True, text=True, timeout=600)

    result = select()
    assert result.returncode == 0, result.stderr
    kept = load_bundle(out).metadata["kept_snapshot"]
    assert [s["step"] for s in kept["snapshots"]] == [2, 4, 6]
    best = max(kept["snapshots"], key=lambda s: s["mean_f1"])
    assert kept["step"] == best["step"]
    assert best["mean_f1"] == np.mean([best["groups"]["a"], best["groups"]["b"]])
    chosen = torch.load(snapshot_dir(checkpoint) / f"step_{kept['step']:06d}.pt", weights_only=True)
    assert all(torch.equal(chosen[k], v) for k, v in load_bundle(out).network.state_dict().items())

    # --with-run-best: the run file's own network joins, at the best step of its validation
    # history (here step 3, which no snapshot holds; its weights are step 6's, so are its scores).
    history = [{"step": 3, "f1": 0.7}, {"step": 6, "f1": 0.6}]
    save_bundle(ModelBundle("run", PIPELINE, network.eval(), metadata={"history": history}), tmp_path / "run.pt")
    result = select("--with-run-best")
    assert result.returncode == 0, result.stderr
    scored = {s["step"]: s["groups"] for s in load_bundle(out).metadata["kept_snapshot"]["snapshots"]}
    assert sorted(scored) == [2, 3, 4, 6] and scored[3] == scored[6]

    # --average 2: the mean weights of each two consecutive snapshots join as candidates, scored
    # like the rest; the kept network is the weights of the entry the rule picked.
    from model.weight_average import mean_weights
    result = select("--average", "2")
    assert result.returncode == 0, result.stderr
    kept = load_bundle(out).metadata["kept_snapshot"]
    assert [(s["step"], s.get("averaged_steps")) for s in kept["snapshots"]] == [
        (2, None), (4, None), (6, None), (4, [2, 4]), (6, [4, 6])]
    best = max(kept["snapshots"], key=lambda s: s["mean_f1"])
    assert (kept["step"], kept["averaged_steps"]) == (best["step"], best.get("averaged_steps"))
    steps = best.get("averaged_steps") or [best["step"]]
    expected = mean_weights([torch.load(snapshot_dir(checkpoint) / f"step_{s:06d}.pt", weights_only=True) for s in steps])
    assert all(torch.equal(expected[k], v) for k, v in load_bundle(out).network.state_dict().items())
    assert "--average 1" in select("--average", "1").stderr

    # --score best-f1: each group at its best threshold in 0.30-0.90, which 0.5 is one of, so no
    # group scores below its F1 at 0.5; the rule is recorded.
    result = select("--with-run-best", "--score", "best-f1")
    assert result.returncode == 0, result.stderr
    kept = load_bundle(out).metadata["kept_snapshot"]
    assert kept["rule"] == "mean of the validation groups' best F1 over thresholds 0.30-0.90"
    best_scored = {s["step"]: s["groups"] for s in kept["snapshots"]}
    assert sorted(best_scored) == sorted(scored)
    assert all(best_scored[step][g] >= scored[step][g] for step in scored for g in ("a", "b"))

    # --reflector-free: each snapshot's share removed of a group without ghosts is recorded, and
    # only those within --max-removed may be kept; where none is, nothing is written.
    points, _ = mirror_room(3)
    (tmp_path / "clean").mkdir()
    np.save(tmp_path / "clean" / "room.npy", np.column_stack([points, np.zeros(len(points))]).astype(np.float32))
    def select_clean(limit: str):
        return select("--reflector-free", f"clean={tmp_path / 'clean'}", "--max-removed", limit)

    result = select_clean("100")
    assert result.returncode == 0, result.stderr
    kept = load_bundle(out).metadata["kept_snapshot"]
    removed = {s["step"]: s["removed_percent"]["clean"] for s in kept["snapshots"]}
    assert all(0.0 <= v <= 100.0 for v in removed.values()) and all(s["eligible"] for s in kept["snapshots"])
    lowest = min(removed.values())
    result = select_clean(repr(lowest))
    assert result.returncode == 0, result.stderr
    kept = load_bundle(out).metadata["kept_snapshot"]
    eligible = [s for s in kept["snapshots"] if s["removed_percent"]["clean"] <= lowest]
    assert [s["step"] for s in kept["snapshots"] if s["eligible"]] == [s["step"] for s in eligible]
    assert all((s["mean_f1"] is None) == (not s["eligible"]) for s in kept["snapshots"])  # only eligible ones scored
    assert kept["step"] == max(eligible, key=lambda s: s["mean_f1"])["step"] and kept["max_removed_percent"] == lowest
    result = select_clean("-1")
    assert result.returncode != 0 and "no snapshot removes at most -1.0 %" in result.stderr and not out.exists()
    # --if-none least-removed: with none within the limit, the snapshot losing the least is kept,
    # scored on the groups, and the rule says so.
    result = select("--reflector-free", f"clean={tmp_path / 'clean'}", "--max-removed", "-1", "--if-none", "least-removed")
    assert result.returncode == 0, result.stderr
    kept = load_bundle(out).metadata["kept_snapshot"]
    least = min(kept["snapshots"], key=lambda s: s["removed_percent"]["clean"])
    assert kept["step"] == least["step"] and least["mean_f1"] is not None and "none within the limit" in kept["rule"]
    assert sum(s["mean_f1"] is not None for s in kept["snapshots"]) == 1


def test_a_training_file_with_a_sensor_pose_is_read_in_the_sensor_frame(tmp_path):
    from model.training import load_labelled

    points, labels = mirror_room()
    sensor = np.array([12.0, -5.0, 2.0])
    rows = "\n".join(f"{x:.4f} {y:.4f} {z:.4f} {label}" for (x, y, z), label in zip(points + sensor, labels))
    pcd = tmp_path / "room.pcd"
    pcd.write_text("VERSION 0.7\nFIELDS x y z label\nSIZE 4 4 4 1\nTYPE F F F U\nCOUNT 1 1 1 1\n"
                   f"WIDTH {len(points)}\nHEIGHT 1\nVIEWPOINT 12 -5 2 1 0 0 0\nPOINTS {len(points)}\nDATA ascii\n"
                   + rows + "\n")
    local, read_labels = load_labelled(pcd)
    assert np.allclose(local, points, atol=1e-3)   # the map is projected from the scanner, not the file's origin
    assert np.array_equal(read_labels, labels)


def test_a_georeferenced_training_file_is_refused_with_what_to_do(tmp_path):
    from model.errors import ScanInputError
    from model.training import load_labelled

    points, labels = mirror_room()
    path = tmp_path / "site.npy"
    np.save(path, np.column_stack([points + np.array([3000.0, -2000.0, 100.0]), labels]))
    with pytest.raises(ScanInputError, match=r"site.npy: the points' centroid is 3.6 km from \(0, 0, 0\).*"
                                             r"relative to the scanner.*site.npy.origin"):
        load_labelled(path)
    (tmp_path / "site.npy.origin").write_text("3000 -2000 100\n")   # the registration's station position
    local, read_labels = load_labelled(path)
    assert np.allclose(local, points, atol=1e-6) and np.array_equal(read_labels, labels)


def test_a_changed_origin_file_is_a_new_map_cache_entry(tmp_path):
    from model.map_cache import entry_key

    points, labels = mirror_room()
    path = tmp_path / "site.npy"
    np.save(path, np.column_stack([points, labels]))
    keys = [entry_key(path, PIPELINE, LEVELS, "sample")]
    for text in ("1 2 3", "1 2 4"):
        (tmp_path / "site.npy.origin").write_text(text)
        keys.append(entry_key(path, PIPELINE, LEVELS, "sample"))
    assert len(set(keys)) == 3   # a map projected from another place is never read back stale


def test_set_map_size_writes_the_same_weights_at_another_erp_size_and_refuses_one_the_network_cannot_take(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from model.checkpoint import DEFAULT_MODEL, load_bundle

    root = Path(__file__).resolve().parents[1]

    def set_size(height: int, width: int):
        return subprocess.run([sys.executable, "scripts/set_map_size.py", str(DEFAULT_MODEL), "-o", str(tmp_path / "copy.pt"),
                               "--height", str(height), "--width", str(width), "--name", "copy"],
                              cwd=root, env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
                              capture_output=True, text=True, timeout=300)

    result = set_size(256, 512)
    assert result.returncode == 0, result.stderr
    original, copy = load_bundle(DEFAULT_MODEL), load_bundle(tmp_path / "copy.pt")
    assert (copy.pipeline.height, copy.pipeline.width, copy.name) == (256, 512, "copy")
    assert copy.pipeline.model_dump(exclude={"height", "width"}) == original.pipeline.model_dump(exclude={"height", "width"})
    assert all(torch.equal(a, b) for a, b in zip(original.network.state_dict().values(), copy.network.state_dict().values()))
    assert copy.metadata["map_size_from"]["sha256"] == original.sha256

    (tmp_path / "copy.pt").unlink()
    refused = set_size(250, 512)
    assert refused.returncode != 0
    assert "250 x 512 must be divisible" in refused.stderr
    assert not (tmp_path / "copy.pt").exists()


@pytest.mark.parametrize("columns_of", ["evidence", "intensity"])
def test_a_head_trained_with_evidence_dropout_reads_the_geometry_where_the_network_is_wrong(columns_of):
    """Column 0 plays the network or the intensity (always right on the head's rows), column 1 the
    geometry (right most of the time). Where the two disagree (a network's false positive on a scan
    unlike its training, an intensity no layout had), a head trained with 60 % of the rows' column 0
    swapped sides with the geometry; one trained without dropout does not: it has never seen column
    0 wrong. The network's columns and an intensity head's intensity columns are swapped alike."""
    from model.training import fit_head
    rng = np.random.default_rng(0)
    label = rng.integers(0, 2, 20000).astype(np.float32)
    geometry = label + rng.normal(0, 0.35, label.size)
    feats = torch.from_numpy(np.column_stack([label, geometry]).astype(np.float32))
    target = torch.from_numpy(np.column_stack([label, np.ones_like(label)]).astype(np.float32))
    disagree = torch.tensor([[1.0, -0.2], [0.0, 1.2]])   # column 0 says the opposite of the geometry

    def belief_in_the_geometry(dropout):
        torch.manual_seed(0)
        swap = {f"{columns_of}_dropout": dropout, f"{columns_of}_columns": np.array([0])}
        head = fit_head(feats, target, hidden=8, steps=300, rng=np.random.default_rng(1), log=lambda line: None,
                        **swap)
        with torch.no_grad():
            virtual = torch.sigmoid(head(disagree))
        return float(1 - virtual[0] + virtual[1]) / 2    # the mean probability of the geometry's answer

    without, with_dropout = belief_in_the_geometry(0.0), belief_in_the_geometry(0.6)
    assert with_dropout > 0.8 and with_dropout > without + 0.1
    with pytest.raises(ValueError, match=f"{columns_of}_columns"):
        fit_head(feats, target, hidden=8, steps=1, rng=rng, **{f"{columns_of}_dropout": 0.5})


def test_select_default_rule_with_an_output_writes_the_candidate_there_and_leaves_the_default_alone(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from model.checkpoint import DEFAULT_MODEL, ModelBundle, load_bundle, save_bundle
    from model.file_hash import file_sha256

    network, head, _, scan = network_and_head_on_a_room(tmp_path)
    save_bundle(ModelBundle("candidate", PIPELINE, network, head), tmp_path / "candidate.pt")
    default_before = file_sha256(DEFAULT_MODEL)
    out = tmp_path / "with_rule.pt"
    root = Path(__file__).resolve().parents[1]
    run = subprocess.run([sys.executable, "scripts/select_default_rule.py", str(tmp_path / "candidate.pt"),
                          "-o", str(out), "--val", str(scan)], cwd=root, env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    chosen = load_bundle(out)
    assert chosen.metadata["selection"]["rule"] == chosen.pipeline.unprojection
    assert chosen.metadata["selection"]["threshold"] == chosen.pipeline.threshold
    assert set(chosen.metadata["selection"]["validation_best"]) == set(chosen.available_rules())
    assert file_sha256(DEFAULT_MODEL) == default_before
