"""`vpr clean` and `vpr evaluate` on the surveying formats, as a user runs them."""
import json
import subprocess
import sys

import laspy
import numpy as np
import pye57

from model.scan_io import read_scan, write_scan
from tests.conftest import real_fixtures_dir

REAL = real_fixtures_dir()


def vpr(*args):
    return subprocess.run([sys.executable, "-m", "cli.main", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


def test_clean_e57_reports_each_station_and_splits_virtual_points(tmp_path, plumbing_model):
    out, virtual, report, labels = (tmp_path / n for n in ("out.e57", "virtual.e57", "r.json", "l.npy"))
    result = vpr("clean", REAL / "pdal_A_B.e57", "-o", out, "--virtual-out", virtual, "--report", report,
                 "--labels-out", labels, "--model", plumbing_model, "--threshold", "0.5", "-q")
    assert result.returncode == 0, result.stderr
    info = json.loads(report.read_text())
    assert [s["name"] for s in info["stations"]] == ["B2 - Cloud", "A4 - Cloud"]
    assert [s["points"] for s in info["stations"]] == [2, 4]
    labels = np.load(labels)
    with pye57.E57(str(out)) as kept, pye57.E57(str(virtual)) as ghosts:
        assert kept.scan_count == ghosts.scan_count == 2  # both files keep the file's two scans
        counts = [kept.get_header(i).point_count + ghosts.get_header(i).point_count for i in range(2)]
        assert counts == [2, 4] and sum(ghosts.get_header(i).point_count for i in range(2)) == labels.sum()


def test_clean_las_with_mark_and_another_output_format(tmp_path, plumbing_model):
    marked, ply, report, labels = (tmp_path / n for n in ("marked.las", "out.ply", "r.json", "l.npy"))
    result = vpr("clean", REAL / "simple.las", "-o", marked, "--mark", "--report", report, "--labels-out", labels,
                 "--model", plumbing_model, "--threshold", "0.3", "-q")
    assert result.returncode == 0, result.stderr
    labels = np.load(labels)
    classes = np.asarray(laspy.read(marked).classification)
    assert len(classes) == 1065 and np.array_equal(classes == 7, labels == 1)
    info = json.loads(report.read_text())
    assert info["marked"] and info["points_out"] == 1065
    assert any("km from (0, 0, 0)" in w for w in info["warnings"])  # a georeferenced file, no --origin
    result = vpr("clean", REAL / "simple.las", "-o", ply, "--output-format", "ply", "--model", plumbing_model, "-q")
    assert result.returncode == 0, result.stderr
    assert read_scan(ply).format == "ply"


def test_evaluate_reads_labels_from_las_classification_and_ply(tmp_path):
    scan = read_scan(REAL / "simple.las")
    mark = (np.arange(len(scan)) % 4 == 0).astype(np.uint8)
    write_scan(scan, np.ones(len(scan), bool), tmp_path / "marked.las", mark=mark)
    write_scan(scan, np.ones(len(scan), bool), tmp_path / "marked.ply", output_format="ply", mark=mark)
    result = vpr("evaluate", tmp_path / "marked.las", tmp_path / "marked.ply", "--method", "statistical",
                 "--json", tmp_path / "e.json")
    assert result.returncode == 0, result.stderr
    figures = json.loads((tmp_path / "e.json").read_text())
    assert set(figures["per_scan"]["statistical"]) == {"marked.las", "marked.ply"}


def test_clean_takes_the_sensor_position_from_the_file_beside_a_georeferenced_las(tmp_path, plumbing_model):
    import shutil

    scan = tmp_path / "site.las"
    shutil.copy(REAL / "simple.las", scan)
    centre = read_scan(scan).points.mean(axis=0)
    (tmp_path / "site.las.origin").write_text(f"# station position from the registration\n{centre[0]:.3f}, {centre[1]:.3f} {centre[2]:.3f}\n")
    report = tmp_path / "r.json"
    result = vpr("clean", scan, "-o", tmp_path / "out.las", "--report", report, "--model", plumbing_model, "-q")
    assert result.returncode == 0, result.stderr
    info = json.loads(report.read_text())
    assert not any("km from (0, 0, 0)" in w for w in info["warnings"])
    assert np.allclose(info["origin"], centre, atol=1e-3)
    (tmp_path / "site.las.origin").write_text("north wall\n")
    result = vpr("clean", scan, "-o", tmp_path / "out2.las", "--model", plumbing_model, "-q")
    assert result.returncode == 2 and "site.las.origin: expected the sensor position as three numbers" in result.stderr
