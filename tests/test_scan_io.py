"""Scan files in and out: the same file back with only the removed points missing."""
import io
from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData

from model.errors import ScanInputError
from model.scan_io import detect_format, read_scan, write_scan
from tests.conftest import real_fixtures_dir

REAL = real_fixtures_dir()


@pytest.mark.parametrize("name", ["pdal_simple_binary.ply", "pdal_simple_text.ply", "pdal_text_extradim.ply"])
def test_real_ply_files_round_trip(tmp_path, name):
    source = REAL / name
    # plyfile (the independent reader) refuses the space PDAL's file has after "ply"; normalise it.
    raw = source.read_bytes()
    original = PlyData.read(io.BytesIO(b"ply\n" + raw.split(b"\n", 1)[1]))
    scan = read_scan(source)
    assert scan.format == "ply" and len(scan) == original["vertex"].count
    keep = np.ones(len(scan), dtype=bool)
    keep[0] = len(scan) == 1  # drop the first point unless it is the only one
    out = tmp_path / name
    write_scan(scan, keep, out)
    written = PlyData.read(str(out))  # read back with an independent reader
    assert written.text == original.text and written.byte_order == original.byte_order
    assert written.comments == original.comments and written.obj_info == original.obj_info
    assert written["vertex"].data.dtype == original["vertex"].data.dtype
    assert np.array_equal(written["vertex"].data, original["vertex"].data[keep])


def test_text_file_keeps_header_comments_and_columns(tmp_path):
    src = tmp_path / "scan.pts"
    src.write_text("# exported\nx y z i r g b\n1 2 3 10 1 2 3\n4 5 6 20 4 5 6\n7 8 9 30 7 8 9\n")
    scan = read_scan(src)
    assert scan.points.tolist() == [[1, 2, 3], [4, 5, 6], [7, 8, 9]]
    write_scan(scan, np.array([True, False, True]), tmp_path / "out.pts")
    assert (tmp_path / "out.pts").read_text() == "# exported\nx y z i r g b\n1 2 3 10 1 2 3\n7 8 9 30 7 8 9\n"


def test_format_comes_from_content_not_extension(tmp_path):
    disguised = tmp_path / "scan.ply"
    disguised.write_text("1,2,3\n4,5,6\n")
    assert detect_format(disguised) == "text"
    npy_named_txt = tmp_path / "scan.txt"
    with open(npy_named_txt, "wb") as handle:
        np.save(handle, np.ones((3, 3)))
    assert detect_format(npy_named_txt) == "npy"


def test_3drn_labels_are_read_from_npy_and_text(tmp_path):
    data = np.array([[1, 2, 3, 0], [4, 5, 6, 1]], dtype=np.float32)
    np.save(tmp_path / "a.npy", data)
    np.savetxt(tmp_path / "a.txt", data, fmt="%g")
    for name in ("a.npy", "a.txt"):
        assert read_scan(tmp_path / name).labels.tolist() == [0, 1]


def test_failed_write_leaves_no_partial_file(tmp_path):
    scan = read_scan(REAL / "pdal_simple_text.ply")
    with pytest.raises(ValueError):
        write_scan(scan, np.ones(len(scan) + 1, dtype=bool), tmp_path / "out.ply")
    assert list(tmp_path.iterdir()) == []


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_scan(tmp_path / "absent.npy")
    with pytest.raises(IsADirectoryError):
        read_scan(tmp_path)
    (tmp_path / "e.npy").write_bytes(b"")
    with pytest.raises(ScanInputError, match="empty"):
        read_scan(tmp_path / "e.npy")


def test_a_fourth_column_that_is_not_0_1_is_no_label_and_the_error_says_why(tmp_path):
    from model.training import load_labelled

    points = np.random.default_rng(0).uniform(-5, 5, (50, 3))
    column = np.zeros(50)
    column[:3] = [2, 7, 2]                       # class ids or intensities, not the 3DRN label
    np.save(tmp_path / "ids.npy", np.column_stack([points, column]))
    np.savetxt(tmp_path / "ids.txt", np.column_stack([points, column]), fmt="%.4f")
    for name in ("ids.npy", "ids.txt"):
        assert read_scan(tmp_path / name).labels is None
        with pytest.raises(ScanInputError, match=rf"{name}: no label column .* its 4th column is not a 0/1 label: "
                                                 r"3 of 50 values are neither 0 nor 1 \(2, 7\)"):
            load_labelled(tmp_path / name)
