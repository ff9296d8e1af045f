"""`vpr clean` as a user runs it: a real process, files in and out, clear one-line errors."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData, PlyElement

from model import checkpoint
from model.errors import ModelNotInstalledError
from tests.conftest import mirror_room

VPR = [sys.executable, "-m", "cli.main"]


def run_vpr(*args, cwd=None):
    return subprocess.run([*VPR, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


def assert_clean_error(result, *fragments):
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    # Progress lines may come first; the error is one line, the last.
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and result.stderr.rstrip().endswith(errors[0]), result.stderr
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


def test_no_installed_model_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setattr(checkpoint, "DEFAULT_MODEL", tmp_path / "absent.pt")
    with pytest.raises(ModelNotInstalledError, match="no model is installed"):
        checkpoint.load_bundle(None)


def test_missing_model_file(tmp_path):
    scan = tmp_path / "scan.npy"
    np.save(scan, np.ones((10, 3)))
    assert_clean_error(run_vpr("clean", scan, "-o", tmp_path / "out.npy", "--model", tmp_path / "nope.pt"),
                       "model file not found")


@pytest.mark.parametrize("name, make, fragment", [
    ("nan.npy", lambda p: np.save(p, np.array([[1.0, np.nan, 2.0], [1.0, 2.0, 3.0]])), "NaN"),
    ("flat.npy", lambda p: np.save(p, np.ones((5, 2))), "N x 3 or N x 4"),
    ("empty.xyz", lambda p: p.write_text(""), "empty"),
    ("comments.xyz", lambda p: p.write_text("# nothing here\n"), "no points"),
    ("short.txt", lambda p: p.write_text("1 2 3\n4 5\n"), "fewer than 3 columns"),
    ("words.txt", lambda p: p.write_text("1 2 3\n4 five 6\n"), "not a number"),
    ("truncated.ply", lambda p: p.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 100\n"
                                               b"property float x\nproperty float y\nproperty float z\n"
                                               b"end_header\n" + b"\0" * 40), "PLY"),
    ("binary.xyz", lambda p: p.write_bytes(bytes(range(256)) * 4), "unrecognised"),
])
def test_bad_inputs_get_one_line_and_exit_2(tmp_path, plumbing_model, name, make, fragment):
    path = tmp_path / name
    make(path)
    assert_clean_error(run_vpr("clean", path, "-o", tmp_path / ("out" + path.suffix), "--model", plumbing_model),
                       fragment)
    assert not (tmp_path / ("out" + path.suffix)).exists()


def test_bad_options_are_refused(tmp_path):
    scan = tmp_path / "scan.npy"
    np.save(scan, np.ones((10, 3)))
    result = run_vpr("clean", scan, "-o", tmp_path / "o.npy", "--origin", "1,2")
    assert result.returncode == 2 and "--origin must be three numbers" in result.stderr
    result = run_vpr("clean", scan, "-o", tmp_path / "o.npy", "--threshold", "1.5")
    assert result.returncode == 2 and "--threshold" in result.stderr
    assert_clean_error(run_vpr("clean", scan, "-o", scan), "overwrite the input")


def test_clean_npy_writes_labels_scores_and_report(tmp_path, plumbing_model):
    points, _ = mirror_room()
    scan = tmp_path / "room.npy"
    np.save(scan, points.astype(np.float32))
    before = scan.read_bytes()
    out, labels, scores, report = (tmp_path / n for n in ("clean.npy", "labels.npy", "scores.npy", "r.json"))
    result = run_vpr("clean", scan, "-o", out, "--labels-out", labels, "--scores-out", scores,
                     "--report", report, "--model", plumbing_model, "--threshold", "0.5")
    assert result.returncode == 0, result.stderr
    labels, scores, cleaned = np.load(labels), np.load(scores), np.load(out)
    assert labels.dtype == np.uint8 and labels.shape == (len(points),)
    assert scores.dtype == np.float32 and scores.shape == (len(points),)
    assert np.array_equal(labels, (scores >= 0.5).astype(np.uint8))
    assert np.array_equal(cleaned, points.astype(np.float32)[labels == 0])  # kept points, input order
    info = json.loads(report.read_text())
    assert info["points_in"] == len(points) and info["points_removed"] == int(labels.sum())
    assert info["model"]["name"] == "untrained-plumbing-fixture" and len(info["model"]["sha256"]) == 64
    assert info["threshold"] == 0.5 and {"projection", "inference", "unprojection"} <= set(info["seconds"])
    assert scan.read_bytes() == before  # the original is never modified


def test_origin_moves_the_scan_into_the_sensor_frame(tmp_path, plumbing_model):
    points, _ = mirror_room()
    shifted = points + np.array([1000.0, -500.0, 20.0])
    a, b = tmp_path / "a.npy", tmp_path / "b.npy"
    np.save(a, points)
    np.save(b, shifted)
    for src, extra in ((a, []), (b, ["--origin", "1000,-500,20"])):
        assert run_vpr("clean", src, "-o", tmp_path / f"o_{src.name}", "--scores-out",
                       tmp_path / f"s_{src.name}", "--model", plumbing_model, *extra).returncode == 0
    assert np.allclose(np.load(tmp_path / "s_a.npy"), np.load(tmp_path / "s_b.npy"), atol=1e-4)


def test_text_and_ply_keep_their_extra_columns(tmp_path, plumbing_model):
    points, _ = mirror_room()
    points = points[:3000]
    intensity = np.arange(len(points)) % 251
    text = tmp_path / "scan.xyz"
    text.write_text("x,y,z,intensity\n" + "".join(f"{x:.4f},{y:.4f},{z:.4f},{i}\n"
                                                 for (x, y, z), i in zip(points, intensity)))
    vertex = np.zeros(len(points), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("intensity", "u2")])
    vertex["x"], vertex["y"], vertex["z"] = points.T
    vertex["intensity"] = intensity
    ply = tmp_path / "scan.ply"
    PlyData([PlyElement.describe(vertex, "vertex")], comments=["scanner test"]).write(str(ply))

    for src in (text, ply):
        out, labels = tmp_path / f"clean{src.suffix}", tmp_path / f"labels{src.suffix}.npy"
        result = run_vpr("clean", src, "-o", out, "--labels-out", labels, "--model", plumbing_model)
        assert result.returncode == 0, result.stderr
        keep = np.load(labels) == 0
        if src is text:
            lines = out.read_text().splitlines()
            assert lines[0] == "x,y,z,intensity"
            assert lines[1:] == text.read_text().splitlines()[1:][: len(lines) - 1] if keep.all() else True
            kept = np.array([int(line.split(",")[3]) for line in lines[1:]])
        else:
            written = PlyData.read(str(out))
            assert "scanner test" in written.comments and not written.text
            kept = np.asarray(written["vertex"]["intensity"])
        assert np.array_equal(kept, intensity[keep])


def test_clean_with_another_unprojection_rule(tmp_path, plumbing_model):
    points, _ = mirror_room()
    scan = tmp_path / "room.npy"
    np.save(scan, points.astype(np.float32))
    report = tmp_path / "r.json"
    result = run_vpr("clean", scan, "-o", tmp_path / "o.npy", "--model", plumbing_model, "--rule", "eq5",
                     "--threshold", "0.55", "--report", report)
    assert result.returncode == 0, result.stderr
    info = json.loads(report.read_text())
    assert info["rule"] == "eq5" and info["threshold"] == 0.55
    result = run_vpr("clean", scan, "-o", tmp_path / "o.npy", "--model", plumbing_model, "--rule", "refined")
    assert result.returncode == 2 and "no refinement head" in result.stderr, result.stderr
    result = run_vpr("clean", scan, "-o", tmp_path / "o.npy", "--model", plumbing_model, "--rule", "voted",
                     "--threshold", "0.5")
    assert result.returncode == 2 and "no vote head" in result.stderr, result.stderr


def street_npy_with_intensity(tmp_path, kind: str, seed: int, step_deg: float):
    """A ray-traced scan as a 3DRN .npy with NAME.intensity.npy beside it."""
    from model.synth import ScannerParams, generate_scan

    synth = generate_scan(kind, seed, ScannerParams(step_deg=step_deg), randomize_scanner=False)
    scan = tmp_path / "street.npy"
    np.save(scan, synth.points.astype(np.float32))
    np.save(tmp_path / "street.intensity.npy", synth.intensity.astype(np.float32))
    return scan


def clean_with_and_without(tmp_path, scan, flag: str, output: str) -> dict:
    """{flag given: (report, the --OUTPUT-out array, stderr)} of `vpr clean` run without and with `flag`."""
    runs = {}
    for extra in ([], [flag]):
        report, array = tmp_path / f"r{len(extra)}.json", tmp_path / f"a{len(extra)}.npy"
        result = run_vpr("clean", scan, "-o", tmp_path / "out.npy", "--report", report, f"--{output}-out", array, *extra)
        assert result.returncode == 0, result.stderr
        runs[bool(extra)] = (json.loads(report.read_text()), np.load(array), result.stderr)
    return runs


def test_the_default_model_reads_the_intensity_beside_an_npy_unless_told_not_to(tmp_path):
    scan = street_npy_with_intensity(tmp_path, "street", 7002, 0.5)
    reports = clean_with_and_without(tmp_path, scan, "--no-intensity", "scores")
    (with_intensity, scores_with, _), (geometry, scores_without, _) = reports[False], reports[True]
    assert with_intensity["intensity_used"] and not geometry["intensity_used"]
    assert with_intensity["stations"][0]["intensity_used"]
    assert not np.array_equal(scores_with, scores_without)


def test_a_scan_without_reflectors_keeps_its_flagged_specks_unless_the_gate_is_turned_off(tmp_path):
    """The default model's region gate: a mirror-symmetric street without glass, whose scores put
    a few hundred points at or above the threshold in specks (docs/RESULTS.md, "The region gate")."""
    scan = street_npy_with_intensity(tmp_path, "symmetric", 7010, 0.4)
    runs = clean_with_and_without(tmp_path, scan, "--no-region-gate", "labels")
    (gated, gated_labels, gated_log), (ungated, ungated_labels, _) = runs[False], runs[True]
    gated_labels, ungated_labels = gated_labels.astype(bool), ungated_labels.astype(bool)
    assert ungated["points_removed"] > 0 and ungated["points_kept_by_region_gate"] == 0
    assert ungated["region_gate"] is None
    assert gated["points_removed"] == 0
    assert gated["points_kept_by_region_gate"] == ungated["points_removed"]
    assert "square degrees" in gated["region_gate"]
    assert gated["stations"][0]["region_gate_kept"] == ungated["points_removed"]
    assert "form no ghost region" in gated_log
    assert not (gated_labels & ~ungated_labels).any()


def test_points_outside_the_models_elevations_are_kept_and_reported(tmp_path):
    from bench.empty_room import bare_room
    from model.checkpoint import load_bundle

    points = bare_room(40_000, low_deg=-85.0)
    scan = tmp_path / "corridor.npy"
    np.save(scan, points.astype(np.float32))
    report, labels = tmp_path / "r.json", tmp_path / "labels.npy"
    result = run_vpr("clean", scan, "-o", tmp_path / "out.npy", "--report", report, "--labels-out", labels)
    assert result.returncode == 0, result.stderr
    info = json.loads(report.read_text())
    elevation = np.degrees(np.arcsin(points[:, 2] / np.linalg.norm(points, axis=1)))
    low, high = load_bundle().pipeline.elevation_band_deg
    outside = (elevation < low) | (elevation > high)
    assert info["points_outside_band_kept"] == info["stations"][0]["outside_band"] == int(outside.sum())
    assert np.all(np.load(labels)[outside] == 0)
    assert any("outside the elevations" in w and "kept, unjudged" in w for w in info["warnings"])
    assert "warning:" in result.stderr and "outside the elevations" in result.stderr


def test_console_entry_ends_clean_without_teardown_and_others_normally(monkeypatch):
    """`vpr clean`'s process ends with os._exit once main() has returned its code (the
    interpreter's teardown with torch loaded is a tenth of its time budget); other commands, and
    main() called in-process, return normally."""
    import cli.main as cli_main

    exits = []

    def fake_exit(code):
        exits.append(code)
        raise SystemExit(code)

    monkeypatch.setattr(cli_main.os, "_exit", fake_exit)
    monkeypatch.setattr(cli_main, "main", lambda argv: 3)
    monkeypatch.setattr(sys, "argv", ["vpr", "clean", "scan.npy"])
    with pytest.raises(SystemExit):
        cli_main.console_main()
    assert exits == [3]
    monkeypatch.setattr(sys, "argv", ["vpr", "evaluate", "data"])
    assert cli_main.console_main() == 3
    assert exits == [3]


def test_fast_exit_leaves_every_output_complete(tmp_path):
    """The process ends without teardown, so whatever it wrote must be flushed and closed by then:
    the cleaned scan, the labels, the scores and the report all read back whole."""
    scan = tmp_path / "room.npy"
    np.save(scan, mirror_room()[0])
    out, labels, scores, report = (tmp_path / name for name in ("out.npy", "labels.npy", "scores.npy", "r.json"))
    result = run_vpr("clean", scan, "-o", out, "--labels-out", labels, "--scores-out", scores, "--report", report)
    assert result.returncode == 0, result.stderr
    points = len(np.load(scan))
    assert len(np.load(labels)) == points and len(np.load(scores)) == points
    info = json.loads(report.read_text())
    assert info["points_in"] == points
    assert len(np.load(out)) == info["points_out"]
