"""Bad scan files: truncated, mislabelled, empty, NaN, over-promising headers, over the point limit,
and random bytes. Each gets ScanInputError with a one-line message, never another exception."""
import subprocess
import sys

import laspy
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from model.errors import ScanInputError
from model.scan_io import detect_format, probe_scan, read_scan
from tests.conftest import real_fixtures_dir

REAL = real_fixtures_dir()
SAMPLES = ["simple.las", "simple.laz", "bunnyFloat.e57", "pdal_simple_binary.ply", "pdal_autzen-utm.pcd",
           "pdal_utm17_space.pcd", "pdal_1.2-with-color.ptx", "pdal_test.pts"]


def refused(path, *fragments):
    """Both the probe and the reader refuse `path`, naming it and each fragment, in one line."""
    for action in (probe_scan, read_scan):
        with pytest.raises(ScanInputError) as error:
            action(path)
        message = str(error.value)
        assert path.name in message and "\n" not in message, message
        for fragment in fragments:
            assert fragment in message, message


@pytest.mark.parametrize("name", SAMPLES)
def test_truncated_files(tmp_path, name):
    raw = (REAL / name).read_bytes()
    path = tmp_path / name
    path.write_bytes(raw[: int(len(raw) * 0.6)])
    refused(path)


def test_truncated_npy(tmp_path):
    path = tmp_path / "cut.npy"
    np.save(path, np.ones((100, 3)))
    path.write_bytes(path.read_bytes()[:500])
    refused(path, "NPY")


def test_wrong_extension_is_read_by_content(tmp_path):
    disguised = tmp_path / "scan.ply"
    disguised.write_bytes((REAL / "simple.las").read_bytes())
    assert detect_format(disguised) == "las" and len(read_scan(disguised)) == 1065
    garbage = tmp_path / "scan.las"
    garbage.write_bytes(bytes(range(256)) * 8)
    refused(garbage, "unrecognised scan format")


def _empty_las(path):
    laspy.LasData(laspy.LasHeader(point_format=3, version="1.2")).write(str(path))


@pytest.mark.parametrize("name, make", [
    ("zero.las", _empty_las),
    ("zero.ply", lambda p: p.write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                                        "property float y\nproperty float z\nend_header\n")),
    ("zero.pcd", lambda p: p.write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                                        "WIDTH 0\nHEIGHT 1\nPOINTS 0\nDATA ascii\n")),
    ("zero.pts", lambda p: p.write_text("0\n")),
    ("zero.npy", lambda p: np.save(p, np.zeros((0, 3)))),
])
def test_zero_points(tmp_path, name, make):
    path = tmp_path / name
    make(path)
    refused(path, "no points")


@pytest.mark.parametrize("name, content", [
    ("nan.pts", "2\n1 2 3\nnan 2 3\n"),
    ("nan.xyz", "1 2 3\n4 nan 6\n"),
    ("nan.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                "property float z\nend_header\n1 2 3\n1 nan 3\n"),
])
def test_nan_coordinates(tmp_path, name, content):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(ScanInputError, match="NaN"):
        read_scan(path)


def test_pcd_of_only_missing_points(tmp_path):
    path = tmp_path / "nan.pcd"  # NaN is PCL's "no point": unseen, and a cloud of only those is empty
    path.write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
                    "POINTS 2\nDATA ascii\nnan nan nan\nnan nan nan\n")
    with pytest.raises(ScanInputError, match="every point is marked invalid"):
        read_scan(path)


def _las_promising_more(path):
    raw = bytearray((REAL / "simple.las").read_bytes())
    raw[107:111] = (5000).to_bytes(4, "little")  # legacy point count of a LAS 1.2 header
    path.write_bytes(bytes(raw))


@pytest.mark.parametrize("name, make", [
    ("more.las", _las_promising_more),
    ("more.pts", lambda p: p.write_text("5\n1 2 3\n4 5 6\n")),
    ("more.ptx", lambda p: p.write_text("2\n2\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n"
                                        "0 0 0 1\n1 2 3 0.5\n4 5 6 0.5\n")),
    ("more.pcd", lambda p: p.write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                                        "WIDTH 9\nHEIGHT 1\nPOINTS 9\nDATA ascii\n1 2 3\n")),
    ("more.ply", lambda p: p.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 100\n"
                                         b"property float x\nproperty float y\nproperty float z\n"
                                         b"end_header\n" + b"\0" * 120)),
])
def test_header_promising_more_points_than_the_file_holds(tmp_path, name, make):
    path = tmp_path / name
    make(path)
    refused(path)


def test_point_limit(tmp_path):
    with pytest.raises(ScanInputError, match="over the limit of 1,000 points"):
        read_scan(REAL / "simple.las", max_points=1000)
    assert len(read_scan(REAL / "simple.las", max_points=1065)) == 1065


def test_cli_gives_one_line_and_exit_2(tmp_path, plumbing_model):
    bad = tmp_path / "cut.laz"
    bad.write_bytes((REAL / "simple.laz").read_bytes()[:9000])
    for source in (bad, REAL / "corrupt_crc.e57"):
        result = subprocess.run([sys.executable, "-m", "cli.main", "clean", str(source), "-o",
                                 str(tmp_path / ("out" + source.suffix)), "--model", str(plumbing_model), "-q"],
                                capture_output=True, text=True, timeout=300)
        assert result.returncode == 2 and "Traceback" not in result.stderr
        assert result.stderr.count("\n") == 1 and source.name in result.stderr, result.stderr
        assert not (tmp_path / ("out" + source.suffix)).exists()


def _mutate(data: bytes, edits: list[tuple[int, int]], cut: int | None) -> bytes:
    raw = bytearray(data)
    for position, value in edits:
        raw[position % len(raw)] = value
    return bytes(raw[:cut] if cut is not None else raw)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(sample=st.sampled_from(SAMPLES),
       edits=st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 255)), max_size=12),
       cut=st.one_of(st.none(), st.integers(0, 70000)))
def test_mutated_files_give_scan_input_error_or_a_scan(tmp_path, sample, edits, cut):
    path = tmp_path / f"fuzz{REAL.joinpath(sample).suffix}"
    path.write_bytes(_mutate((REAL / sample).read_bytes(), edits, cut))
    for action in (probe_scan, read_scan):
        try:
            action(path)
        except ScanInputError as error:
            assert "\n" not in str(error)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(magic=st.sampled_from([b"", b"ASTM-E57", b"LASF", b"ply\n", b"VERSION 0.7\nFIELDS x y z\n",
                              b"\x93NUMPY", b"3\n", b"2\n2\n"]),
       body=st.binary(max_size=2000))
def test_random_bytes_give_scan_input_error_or_a_scan(tmp_path, magic, body):
    path = tmp_path / "random.bin"
    path.write_bytes(magic + body)
    for action in (probe_scan, read_scan):
        try:
            action(path)
        except ScanInputError as error:
            assert "\n" not in str(error)


def test_a_laz_decompressor_crash_is_a_clear_error_not_an_abort(tmp_path, monkeypatch):
    # lazrs aborts the process on some corrupt streams (seen in CI's fuzzing): the records are
    # decompressed by a child process, and a child that dies is reported as a corrupt file.
    from model.errors import ScanInputError
    from model.scan_io import laz_isolated, read_scan

    source = real_fixtures_dir() / "simple.laz"
    monkeypatch.setattr(laz_isolated, "_CHILD", ["-c", "import os; os.abort()"])
    with pytest.raises(ScanInputError, match="corrupt"):
        read_scan(source)
