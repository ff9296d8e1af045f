"""Every file other tools wrote (shared/fixtures/real): read, cleaned, written back, and the output
read with an independent reader (laspy, pye57 and the raw XML, plyfile, the PCD and text specs).

The plumbing model is untrained: nothing here looks at which points it calls virtual. The keep mask
is its labels with every other point the method saw also removed, so every file loses points.
"""
import io

import laspy
import numpy as np
import pye57
import pytest
from plyfile import PlyData

from model.checkpoint import load_bundle
from model.clean import clean_scan
from model.errors import ScanInputError
from model.scan_io import probe_scan, read_scan, seen_index, write_scan
from tests.conftest import real_fixtures_dir
from tests.independent import (e57_prototype, e57_record_count, e57_scans, e57_text, e57_xml, pcd_read,
                               ptx_scans)

REAL = real_fixtures_dir()
LAS = ["simple.las", "simple.laz", "extrabytes.las", "test1_4.las"]
E57 = ["bunnyFloat.e57", "pdal_A_B.e57", "pumpAVisualReferenceImage.e57", "testWithNormals.e57",
       "tinyCartesianFloatRgb.e57", "tiny_spherical.e57", "translationWithoutRotation.e57"]
PLY = ["pdal_simple_binary.ply", "pdal_simple_text.ply", "pdal_text_extradim.ply"]
PCD = ["pdal_autzen-utm.pcd", "pdal_utm17_space.pcd"]
PTX = ["pdal_1.2-with-color.ptx", "pdal_multiple-and-transform.ptx", "pdal_no-color.ptx"]
PTS = ["pdal_test.pts"]
REFUSED = {"corrupt_crc.e57": "checksum mismatch", "empty.e57": "holds no scans",
           "empty_pc.e57": "holds no points"}


@pytest.fixture(scope="module")
def bundle(plumbing_model):
    return load_bundle(plumbing_model)


def cleaned_keep(scan, bundle) -> np.ndarray:
    """Cleans the scan and returns what to keep: its labels == 0, minus every other seen point."""
    result = clean_scan(scan, bundle)
    assert result.labels.shape == (len(scan),) and result.scores.shape == (len(scan),)
    assert sum(s["points"] for s in result.stations) == seen_index(scan).size
    keep = result.labels == 0
    seen = seen_index(scan)
    assert keep[np.setdiff1d(np.arange(len(scan)), seen)].all()  # unseen points are never removed
    keep[seen[::2]] = False
    keep[seen[-1]] = True  # at least one point stays, so the output is a scan
    return keep


def test_every_fixture_is_covered():
    names = {p.name for p in REAL.iterdir() if p.name != "SOURCES.md"}
    assert names == set(LAS + E57 + PLY + PCD + PTX + PTS) | set(REFUSED)


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_corrupt_and_empty_files_are_refused_clearly(name):
    for action in (read_scan, probe_scan):
        with pytest.raises(ScanInputError, match=REFUSED[name]) as error:
            action(REAL / name)
        assert str(error.value).startswith(name) and "\n" not in str(error.value)


@pytest.mark.parametrize("name", LAS + E57 + PLY + PCD + PTX + PTS)
def test_probe_agrees_with_the_reader(name):
    summary, scan = probe_scan(REAL / name), read_scan(REAL / name)
    assert summary == {"format": scan.format, "points": len(scan), "stations": len(scan.station_list())}


def _vlrs(header):
    return [(v.user_id, v.record_id, v.description, v.record_data_bytes()) for v in header.vlrs
            if v.user_id != "laszip encoded"]


@pytest.mark.parametrize("name", LAS)
def test_las_keeps_header_vlrs_scales_and_records(tmp_path, bundle, name):
    scan = read_scan(REAL / name)
    keep = cleaned_keep(scan, bundle)
    write_scan(scan, keep, tmp_path / name)
    before, after = laspy.read(REAL / name), laspy.read(tmp_path / name)
    h0, h1 = before.header, after.header
    assert (h1.version, h1.point_format.id, h1.are_points_compressed) == \
           (h0.version, h0.point_format.id, h0.are_points_compressed)
    assert np.array_equal(h1.scales, h0.scales) and np.array_equal(h1.offsets, h0.offsets)
    for attribute in ("system_identifier", "generating_software", "creation_date", "file_source_id", "uuid"):
        assert getattr(h1, attribute) == getattr(h0, attribute), attribute
    assert h1.global_encoding.value == h0.global_encoding.value
    assert _vlrs(h1) == _vlrs(h0)
    assert list(after.point_format.extra_dimension_names) == list(before.point_format.extra_dimension_names)
    assert h1.point_count == keep.sum()
    assert np.array_equal(after.points.array, before.points.array[keep])  # every field, byte for byte
    assert np.allclose(h1.mins, before.xyz[keep].min(axis=0)) and np.allclose(h1.maxs, before.xyz[keep].max(axis=0))


def _same(a: str | None, b: str | None) -> bool:
    """Equal XML values: numbers by value (libE57 versions print exponents differently)."""
    try:
        return float(a) == float(b)
    except (TypeError, ValueError):
        return a == b


@pytest.mark.parametrize("name", E57)
def test_e57_keeps_scans_poses_prototypes_and_fields(tmp_path, bundle, name):
    scan = read_scan(REAL / name)
    keep = cleaned_keep(scan, bundle)
    write_scan(scan, keep, tmp_path / name)
    scans_in, scans_out = e57_scans(e57_xml(REAL / name)), e57_scans(e57_xml(tmp_path / name))
    assert len(scans_out) == len(scans_in)
    offset = 0
    for a, b in zip(scans_in, scans_out):
        count = e57_record_count(a)
        assert e57_record_count(b) == keep[offset:offset + count].sum()
        assert e57_prototype(b) == e57_prototype(a)  # names, extension namespaces included
        for field in ("name", "guid", "description", "pose/rotation/w", "pose/rotation/x", "pose/rotation/y",
                      "pose/rotation/z", "pose/translation/x", "pose/translation/y", "pose/translation/z",
                      "cartesianBounds/xMinimum", "indexBounds/rowMaximum", "intensityLimits/intensityMaximum"):
            assert _same(e57_text(b, field), e57_text(a, field)), field
        offset += count
    # point values through pye57, which shares nothing with model/scan_io but libE57
    with pye57.E57(str(REAL / name)) as e0, pye57.E57(str(tmp_path / name)) as e1:
        offset = 0
        for i in range(e0.scan_count):
            d0 = e0.read_scan_raw(i, ignore_unsupported_fields=True)
            d1 = e1.read_scan_raw(i, ignore_unsupported_fields=True)
            count = e0.get_header(i).point_count
            kept = keep[offset:offset + count]
            assert set(d1) == set(d0)
            for field, values in d0.items():
                assert np.array_equal(d1[field], values[kept]), field
            offset += count


def test_e57_structured_scan_keeps_its_image_and_line_groups(tmp_path, bundle):
    name = "pumpAVisualReferenceImage.e57"
    scan = read_scan(REAL / name)
    keep = cleaned_keep(scan, bundle)
    write_scan(scan, keep, tmp_path / name)
    with pye57.E57(str(REAL / name)) as e0, pye57.E57(str(tmp_path / name)) as e1:
        images = [e.root["images2D"][0]["visualReferenceRepresentation"]["jpegImage"].read_buffer() for e in (e0, e1)]
        assert images[0].size == 1504576 and np.array_equal(images[0], images[1])
        groups = e1.get_header(0)["pointGroupingSchemes"]["groupingByLine"]["groups"]
        columns = e1.read_scan_raw(0)["columnIndex"]
        n = groups.childCount()
        arrays = {k: np.zeros(n, np.float64) for k in ("startPointIndex", "pointCount", "idElementValue")}
        buffers = pye57.libe57.VectorSourceDestBuffer()
        for k, a in arrays.items():
            buffers.append(pye57.libe57.SourceDestBuffer(e1.image_file, k, a, n, True, True))
        reader = groups.reader(buffers)
        reader.read()
        reader.close()
    assert n == 345 and arrays["pointCount"].sum() == keep.sum()
    for start, count, column in zip(arrays["startPointIndex"], arrays["pointCount"], arrays["idElementValue"]):
        assert np.all(columns[int(start):int(start + count)] == column)  # each group is still its line


def test_e57_stations_and_poses_come_from_the_file():
    two = read_scan(REAL / "pdal_A_B.e57")
    assert [len(s.index) for s in two.stations] == [2, 4]
    assert [s.name for s in two.stations] == ["B2 - Cloud", "A4 - Cloud"]
    moved = read_scan(REAL / "translationWithoutRotation.e57")
    station = moved.stations[0]
    assert station.pose_known and np.array_equal(station.translation, [4, 5, 6])
    with pye57.E57(str(REAL / "translationWithoutRotation.e57")) as e:
        raw = e.read_scan_raw(0)
    local = np.column_stack([raw["cartesianX"], raw["cartesianY"], raw["cartesianZ"]])
    assert np.allclose(moved.points, local + [4, 5, 6])  # Scan.points are in the file's frame
    spherical = read_scan(REAL / "tiny_spherical.e57")
    assert len(spherical) == 360 and len(spherical.stations[0].index) == 180  # invalid returns unseen


@pytest.mark.parametrize("name", PLY)
def test_ply_keeps_encoding_comments_and_properties(tmp_path, bundle, name):
    scan = read_scan(REAL / name)
    keep = cleaned_keep(scan, bundle)
    write_scan(scan, keep, tmp_path / name)
    raw = (REAL / name).read_bytes()  # plyfile refuses PDAL's space after "ply": normalise it
    original = PlyData.read(io.BytesIO(b"ply\n" + raw.split(b"\n", 1)[1]))
    written = PlyData.read(str(tmp_path / name))
    assert (written.text, written.byte_order, written.comments) == (original.text, original.byte_order,
                                                                   original.comments)
    assert np.array_equal(written["vertex"].data, original["vertex"].data[keep])


@pytest.mark.parametrize("name", PCD)
def test_pcd_keeps_header_fields_and_values(tmp_path, bundle, name):
    scan = read_scan(REAL / name)
    keep = cleaned_keep(scan, bundle)
    write_scan(scan, keep, tmp_path / name)
    h0, r0 = pcd_read(REAL / name)
    h1, r1 = pcd_read(tmp_path / name)
    for key in ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "HEIGHT", "VIEWPOINT", "DATA"):
        assert h1[key] == h0[key], key
    assert h1["WIDTH"] == h1["POINTS"] == [str(keep.sum())]
    assert r1.dtype == r0.dtype and np.array_equal(r1, r0[keep])


@pytest.mark.parametrize("name", PTX)
def test_ptx_keeps_every_scan_header_and_its_grid(tmp_path, bundle, name):
    scan = read_scan(REAL / name)
    keep = cleaned_keep(scan, bundle)
    write_scan(scan, keep, tmp_path / name)
    before, after = ptx_scans(REAL / name), ptx_scans(tmp_path / name)
    assert [s["header"] for s in after] == [s["header"] for s in before]  # sizes, positions, transforms
    lines_in = [line for s in before for line in s["points"]]
    lines_out = [line for s in after for line in s["points"]]
    assert len(lines_out) == len(lines_in)  # the grid stays: a removed point is a no-return line
    for line_in, line_out, kept in zip(lines_in, lines_out, keep):
        if kept:
            assert line_out == line_in
        else:
            values = line_out.split()
            assert values[:3] == ["0", "0", "0"] and len(values) == len(line_in.split())


def test_ptx_scans_are_stations_with_their_transforms():
    scan = read_scan(REAL / "pdal_multiple-and-transform.ptx")
    assert len(scan.stations) == 2 and all(s.pose_known for s in scan.stations)
    assert np.array_equal(scan.stations[0].translation, [600000, 800000, 400])
    # PDAL's file holds the same 4 points twice: once transformed (z scaled by 2), once registered
    assert np.allclose(scan.points[:4], scan.points[4:])
    assert any("not a rigid motion" in w for w in scan.info["warnings"])


def test_pts_keeps_its_lines_and_rewrites_the_count(tmp_path, bundle):
    name = "pdal_test.pts"
    scan = read_scan(REAL / name)
    keep = cleaned_keep(scan, bundle)
    write_scan(scan, keep, tmp_path / name)
    lines_in = (REAL / name).read_text().splitlines()
    lines_out = (tmp_path / name).read_text().splitlines()
    assert int(lines_out[0]) == keep.sum() == len(lines_out) - 1
    assert lines_out[1:] == [line for line, k in zip(lines_in[1:], keep) if k]
