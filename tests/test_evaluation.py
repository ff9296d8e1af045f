"""Metrics, PR curves, the baselines and `vpr evaluate` on labelled files."""
import json
import subprocess
import sys

import numpy as np
import pytest

from model.baselines.symmetry import symmetry_scores
from model.evaluation import bootstrap_f1_difference, metrics_from_counts, point_metrics, pr_curve
from tests.conftest import mirror_room


def test_point_metrics_by_hand():
    labels = np.array([1, 1, 1, 0, 0, 0, 0, 0])
    predicted = np.array([1, 1, 0, 1, 0, 0, 0, 0])
    m = point_metrics(labels, predicted)
    assert (m["tp"], m["fp"], m["fn"]) == (2, 1, 1)
    assert m["precision"] == pytest.approx(2 / 3) and m["recall"] == pytest.approx(2 / 3)
    assert m["f1"] == pytest.approx(2 / 3) and m["real_removed_share"] == pytest.approx(1 / 5)
    clean = point_metrics(np.zeros(5), np.zeros(5))
    assert clean["precision"] == 1.0 and clean["recall"] == 1.0 and clean["real_removed_share"] == 0.0


def test_pr_curve_matches_thresholding():
    rng = np.random.default_rng(0)
    labels = rng.random(2000) < 0.2
    scores = np.clip(labels * 0.4 + rng.random(2000) * 0.6, 0, 1)
    for point in pr_curve(labels, scores, np.array([0.2, 0.5, 0.8])):
        direct = point_metrics(labels, scores >= point["threshold"])
        assert point["precision"] == pytest.approx(direct["precision"])
        assert point["recall"] == pytest.approx(direct["recall"])


def test_bootstrap_f1_difference_is_the_pooled_gap_with_an_interval_around_it():
    rng = np.random.default_rng(1)
    tp = rng.integers(50, 200, size=12)
    better = np.stack([tp, tp // 10, tp // 10], axis=1)
    worse = np.stack([tp, tp // 2, tp // 2], axis=1)
    gap, low, high = bootstrap_f1_difference(better, worse)
    pooled = [metrics_from_counts(*c.sum(0), 10**6)["f1"] for c in (better, worse)]
    assert gap == pytest.approx(pooled[0] - pooled[1])
    assert 0 < low <= gap <= high          # better on every scan: the interval excludes 0
    same_gap, same_low, same_high = bootstrap_f1_difference(better, better)
    assert same_gap == same_low == same_high == 0.0
    # One scan decides the gap: the interval must reach across 0.
    mixed = better.copy()
    mixed[0] = [tp[0], 40 * tp[0], 0]
    _, mixed_low, mixed_high = bootstrap_f1_difference(mixed, worse)
    assert mixed_low < 0 < mixed_high
    with pytest.raises(ValueError, match="same scans"):
        bootstrap_f1_difference(better, worse[:5])


def test_symmetry_baseline_finds_the_mirrored_box():
    # A glass wall dense enough that most rays to the virtual box also return from the glass.
    points, labels = mirror_room(n_box=6000, n_wall=80000)
    m = point_metrics(labels, symmetry_scores(points) > 0.5)
    # Real floor seen through the glass mirrors onto real floor: the symmetry trap costs precision.
    assert m["recall"] > 0.8 and m["precision"] > 0.6, m


def test_symmetry_baseline_removes_nothing_without_reflection():
    points, labels = mirror_room()
    real_only = points[labels == 0]
    assert symmetry_scores(real_only).sum() == 0


def test_vpr_evaluate_on_text_and_npy(tmp_path):
    points, labels = mirror_room()
    npy = tmp_path / "room.npy"
    np.save(npy, np.column_stack([points, labels]).astype(np.float32))
    txt = tmp_path / "room.txt"
    np.savetxt(txt, np.column_stack([points, labels]), fmt="%.4f %.4f %.4f %d")
    out = tmp_path / "eval.json"
    result = subprocess.run([sys.executable, "-m", "cli.main", "evaluate", str(npy), str(txt),
                             "--method", "symmetry", "--json", str(out), "--pr-curve", str(tmp_path / "pr.png")],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    figures = json.loads(out.read_text())
    assert set(figures["per_scan"]["symmetry"]) == {"room.npy", "room.txt"}
    assert figures["pooled"]["symmetry"]["points"] == 2 * len(points)
    assert (tmp_path / "pr.png").read_bytes()[:4] == b"\x89PNG"


def test_vpr_evaluate_keeps_apart_scans_of_the_same_name_in_different_folders(tmp_path):
    points, labels = mirror_room()
    for folder in ("base_a", "base_b"):
        (tmp_path / folder).mkdir()
        np.save(tmp_path / folder / "scan.npy", np.column_stack([points, labels]).astype(np.float32))
    np.save(tmp_path / "other.npy", np.column_stack([points, labels]).astype(np.float32))
    out = tmp_path / "eval.json"
    result = subprocess.run([sys.executable, "-m", "cli.main", "evaluate", str(tmp_path / "base_a"), str(tmp_path / "base_b"),
                             str(tmp_path / "other.npy"), "--method", "symmetry", "--json", str(out)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    figures = json.loads(out.read_text())
    assert set(figures["per_scan"]["symmetry"]) == {"base_a/scan.npy", "base_b/scan.npy", "other.npy"}


def test_symmetry_baseline_gives_the_same_scores_on_every_run():
    # RANSAC samples at random: unseeded, two runs on this office scan differed in 533 points.
    import open3d as o3d

    from model.synth import generate_scan

    points = generate_scan("office", 1001).points.astype(np.float64)
    first = symmetry_scores(points)
    o3d.utility.random.seed(12345)   # whatever the global generator did before
    assert np.array_equal(symmetry_scores(points), first)


def test_vpr_evaluate_of_a_georeferenced_file_warns_and_takes_the_sensor_position(tmp_path):
    from model.synth import generate_scan

    scan = generate_scan("office", 1001)   # the shipped model finds its ghosts from the scanner's place
    sensor = np.array([3000.0, -2000.0, 100.0])
    local, site = tmp_path / "local.txt", tmp_path / "site.txt"
    np.savetxt(local, np.column_stack([scan.points, scan.labels]), fmt="%.4f %.4f %.4f %d")
    np.savetxt(site, np.column_stack([scan.points + sensor, scan.labels]), fmt="%.4f %.4f %.4f %d")

    def evaluate(*extra):
        out = tmp_path / "eval.json"
        result = subprocess.run([sys.executable, "-m", "cli.main", "evaluate", *map(str, extra), "--json", str(out)],
                                capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        return result.stderr, json.loads(out.read_text())

    _, reference = evaluate(local)
    stderr, unplaced = evaluate(site)
    assert "site.txt" in stderr and "3.6 km from (0, 0, 0)" in stderr and "--origin" in stderr
    assert any("3.6 km" in warning for warning in unplaced["warnings"]["site.txt"])
    _, placed = evaluate(site, "--origin", "3000,-2000,100")
    assert placed["warnings"] == {}
    expected = reference["pooled"]["model"]["f1"]
    assert expected > 0.5
    assert placed["pooled"]["model"]["f1"] == pytest.approx(expected, abs=0.01)
    (tmp_path / "site.txt.origin").write_text("3000 -2000 100")   # each file its own station position
    _, beside = evaluate(site)
    assert beside["warnings"] == {} and beside["pooled"]["model"]["f1"] == pytest.approx(expected, abs=0.01)
    assert unplaced["pooled"]["model"]["f1"] < expected - 0.3   # projected from 3.6 km away


def labelled_npy_with_intensity(tmp_path, kind: str, seed: int, name: str):
    """A ray-traced scan as a labelled 3DRN .npy (N x 4) with NAME.intensity.npy beside it."""
    from model.synth import ScannerParams, generate_scan

    scan = generate_scan(kind, seed, ScannerParams(step_deg=0.4), randomize_scanner=False)
    np.save(tmp_path / f"{name}.npy", np.column_stack([scan.points, scan.labels]).astype(np.float32))
    np.save(tmp_path / f"{name}.intensity.npy", scan.intensity.astype(np.float32))
    return scan


def evaluate_with_and_without(tmp_path, name: str, flag: str, *args: str) -> dict:
    """{flag given: the JSON} of `vpr evaluate NAME.npy ARGS` run without and with `flag`."""
    figures = {}
    for extra in ([], [flag]):
        out = tmp_path / "eval.json"
        result = subprocess.run([sys.executable, "-m", "cli.main", "evaluate", str(tmp_path / f"{name}.npy"),
                                 *args, "--json", str(out), *extra], capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        figures[bool(extra)] = json.loads(out.read_text())
    return figures


def test_vpr_evaluate_reads_the_intensity_beside_a_scan_and_names_the_scans_it_read(tmp_path):
    labelled_npy_with_intensity(tmp_path, "office", 1002, "office")
    figures = evaluate_with_and_without(tmp_path, "office", "--no-intensity", "--method", "model,refined")
    assert figures[False]["intensity_read"] == ["office.npy"] and figures[True]["intensity_read"] == []
    with_intensity, geometry = figures[False]["pooled"], figures[True]["pooled"]
    # The default (vpr-cpu-v44, v31's weights) reads it with its second refinement head and with its vote.
    assert with_intensity["refined"] != geometry["refined"]
    assert with_intensity["model"] != geometry["model"]


def test_vpr_evaluate_scores_the_model_as_vpr_clean_removes_with_its_region_gate_or_without(tmp_path):
    from model.checkpoint import load_bundle
    from model.clean import clean_points
    scan = labelled_npy_with_intensity(tmp_path, "symmetric", 7010, "street")
    figures = evaluate_with_and_without(tmp_path, "street", "--no-region-gate")
    bundle = load_bundle()
    for gate in (True, False):
        removed = clean_points(scan.points, bundle, intensity=scan.intensity, region_gate=gate).removed
        share = figures[not gate]["pooled"]["model"]["real_removed_share"]
        assert share == pytest.approx(removed / len(scan.points))
    assert figures[True]["pooled"]["model"]["real_removed_share"] > 0
    assert figures[False]["region_gate"]["applied_at"] == figures[False]["threshold"]
    assert figures[True]["region_gate"] is None


def test_vpr_evaluate_names_the_points_outside_the_models_elevations(tmp_path):
    from bench.empty_room import bare_room

    points = bare_room(30_000, low_deg=-85.0)
    scan = tmp_path / "corridor.npy"
    np.save(scan, np.column_stack([points, np.zeros(len(points))]).astype(np.float32))
    out = tmp_path / "eval.json"
    result = subprocess.run([sys.executable, "-m", "cli.main", "evaluate", str(scan), "--json", str(out)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    warnings = json.loads(out.read_text())["warnings"]["corridor.npy"]
    assert any("outside the elevations" in warning and "unjudged" in warning for warning in warnings)
