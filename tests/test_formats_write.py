"""Writing: --mark in every format, --output-format conversions, and the parts of each format the
real fixtures do not exercise (EVLRs, compressed and organised PCD, several PTS blocks)."""
import laspy
import numpy as np
import pye57
import pytest
from plyfile import PlyData

from model.errors import ScanInputError
from model.scan_io import read_scan, write_scan
from model.scan_io.e57 import VPR_URI
from tests.conftest import real_fixtures_dir
from tests.independent import e57_prototype, e57_scans, e57_text, e57_xml, pcd_read

REAL = real_fixtures_dir()


def every_third(n: int) -> np.ndarray:
    mark = np.zeros(n, dtype=np.uint8)
    mark[::3] = 1
    return mark


@pytest.mark.parametrize("name", ["simple.las", "test1_4.las", "simple.laz"])
def test_las_mark_is_classification_7_and_nothing_else(tmp_path, name):
    scan = read_scan(REAL / name)
    mark = every_third(len(scan))
    write_scan(scan, np.ones(len(scan), bool), tmp_path / name, mark=mark)
    before, after = laspy.read(REAL / name), laspy.read(tmp_path / name)
    classes = np.asarray(after.classification)
    assert np.all(classes[mark == 1] == 7)
    assert np.array_equal(classes[mark == 0], np.asarray(before.classification)[mark == 0])
    for field in ("X", "Y", "Z", "intensity", "gps_time", "point_source_id"):
        assert np.array_equal(after[field], before[field]), field
    assert np.array_equal(read_scan(tmp_path / name).labels, mark)  # what `vpr evaluate` reads


def test_las_evlrs_survive(tmp_path):
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales, header.offsets = np.array([0.001] * 3), np.array([500000.0, 4000000.0, 0.0])
    data = laspy.LasData(header)
    rng = np.random.default_rng(0)
    data.x, data.y, data.z = (rng.uniform(0, 50, 200) + o for o in header.offsets)
    data.evlrs = laspy.vlrs.vlrlist.VLRList([laspy.VLR("vpr_test", 42, "an evlr", b"payload " * 100)])
    source = tmp_path / "evlr.las"
    data.write(str(source))
    scan = read_scan(source)
    keep = np.arange(len(scan)) % 2 == 0
    write_scan(scan, keep, tmp_path / "out.las")
    after = laspy.read(tmp_path / "out.las")
    assert [(v.user_id, v.record_id, v.record_data_bytes()) for v in after.evlrs] == \
           [("vpr_test", 42, b"payload " * 100)]
    assert np.array_equal(after.points.array, laspy.read(source).points.array[keep])


def test_laz_to_las_is_the_same_records_uncompressed(tmp_path):
    scan = read_scan(REAL / "simple.laz")
    keep = np.arange(len(scan)) % 3 != 0
    write_scan(scan, keep, tmp_path / "out.las", output_format="las")
    after = laspy.read(tmp_path / "out.las")
    assert not after.header.are_points_compressed
    assert np.array_equal(after.points.array, laspy.read(REAL / "simple.laz").points.array[keep])


def test_las_to_ply_keeps_coordinates_and_attributes(tmp_path):
    scan = read_scan(REAL / "simple.las")
    keep = np.arange(len(scan)) % 2 == 1
    write_scan(scan, keep, tmp_path / "out.ply", output_format="ply")
    vertex = PlyData.read(str(tmp_path / "out.ply"))["vertex"].data
    source = laspy.read(REAL / "simple.las")
    assert np.array_equal(np.column_stack([vertex["x"], vertex["y"], vertex["z"]]), source.xyz[keep])
    for field in ("intensity", "classification", "red", "gps_time", "return_number"):
        assert np.array_equal(vertex[field], np.asarray(source[field])[keep]), field


def test_ply_pcd_and_text_mark_add_a_virtual_column(tmp_path):
    scan = read_scan(REAL / "pdal_autzen-utm.pcd")
    mark = every_third(len(scan))
    keep = np.ones(len(scan), bool)
    write_scan(scan, keep, tmp_path / "m.pcd", mark=mark)
    header, records = pcd_read(tmp_path / "m.pcd")
    assert header["FIELDS"][-1] == "virtual" and np.array_equal(records["virtual"], mark)
    _, original = pcd_read(REAL / "pdal_autzen-utm.pcd")
    assert all(np.array_equal(records[n], original[n]) for n in original.dtype.names)
    write_scan(scan, keep, tmp_path / "m.ply", output_format="ply", mark=mark)
    assert np.array_equal(PlyData.read(str(tmp_path / "m.ply"))["vertex"]["virtual"], mark)
    text = tmp_path / "in.xyz"
    text.write_text("x,y,z,i\n1,2,3,4\n5,6,7,8\n9,10,11,12\n")
    small = read_scan(text)
    write_scan(small, np.ones(3, bool), tmp_path / "m.xyz", mark=np.array([0, 1, 0]))
    assert (tmp_path / "m.xyz").read_text() == "x,y,z,i,virtual\n1,2,3,4,0\n5,6,7,8,1\n9,10,11,12,0\n"
    assert read_scan(tmp_path / "m.xyz").labels.tolist() == [0, 1, 0]


def test_pts_mark_appends_a_label_column(tmp_path):
    scan = read_scan(REAL / "pdal_test.pts")
    mark = every_third(len(scan))
    write_scan(scan, np.ones(len(scan), bool), tmp_path / "m.pts", mark=mark)
    lines_in = (REAL / "pdal_test.pts").read_text().splitlines()
    lines_out = (tmp_path / "m.pts").read_text().splitlines()
    assert lines_out[0] == lines_in[0]
    assert lines_out[1:] == [f"{a} {m}" for a, m in zip(lines_in[1:], mark)]


def test_e57_mark_is_an_extension_field(tmp_path):
    scan = read_scan(REAL / "pdal_A_B.e57")
    mark = np.array([1, 0, 0, 1, 1, 0], dtype=np.uint8)
    write_scan(scan, np.ones(len(scan), bool), tmp_path / "m.e57", mark=mark)
    for xml_scan in e57_scans(e57_xml(tmp_path / "m.e57")):
        assert e57_prototype(xml_scan)[-1] == "{%s}virtual" % VPR_URI
    with pye57.E57(str(tmp_path / "m.e57")) as e:  # pye57 skips the field it does not know
        assert e.read_scan_raw(0, ignore_unsupported_fields=True)["cartesianX"].size == 2
    assert np.array_equal(read_scan(tmp_path / "m.e57").labels, mark)


def test_ptx_refuses_mark_and_other_formats_cannot_become_ptx(tmp_path):
    scan = read_scan(REAL / "pdal_no-color.ptx")
    with pytest.raises(ScanInputError, match="--mark cannot be written in PTX"):
        write_scan(scan, np.ones(len(scan), bool), tmp_path / "m.ptx", mark=every_third(len(scan)))
    las = read_scan(REAL / "simple.las")
    with pytest.raises(ScanInputError, match="PTX output needs the scanner's grid"):
        write_scan(las, np.ones(len(las), bool), tmp_path / "m2.ptx", output_format="ptx")
    assert list(tmp_path.iterdir()) == []  # nothing partial left behind


def test_ptx_to_e57_keeps_every_scan_and_its_pose(tmp_path):
    scan = read_scan(REAL / "pdal_multiple-and-transform.ptx")
    keep = np.array([1, 1, 0, 1, 1, 0, 1, 1], dtype=bool)
    write_scan(scan, keep, tmp_path / "out.e57", output_format="e57")
    scans = e57_scans(e57_xml(tmp_path / "out.e57"))
    assert len(scans) == 2
    assert [float(e57_text(scans[0], f"pose/translation/{k}")) for k in "xyz"] == [600000, 800000, 400]
    with pye57.E57(str(tmp_path / "out.e57")) as e:  # pye57 applies the pose itself
        world = np.concatenate([np.column_stack([d["cartesianX"], d["cartesianY"], d["cartesianZ"]])
                                for d in (e.read_scan(i, ignore_missing_fields=True) for i in range(2))])
    assert np.allclose(world, scan.points[keep], atol=1e-6)


def test_e57_to_las_is_georeferenced_world_coordinates(tmp_path):
    scan = read_scan(REAL / "translationWithoutRotation.e57")
    write_scan(scan, np.ones(4, bool), tmp_path / "out.laz", output_format="laz")
    after = laspy.read(tmp_path / "out.laz")
    assert after.header.are_points_compressed
    assert np.allclose(after.xyz, scan.points, atol=1e-3)  # millimetre scales


def test_pcd_binary_compressed_reads_and_writes(tmp_path):
    o3d = pytest.importorskip("open3d")
    xyz = np.tile(np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], dtype=np.float32), (50, 1))
    raw = xyz[:, 0].tobytes() + xyz[:, 1].tobytes() + xyz[:, 2].tobytes()  # fields one after another
    # An LZF stream with back-references: 8 literal bytes, then copies of the 8 bytes before.
    stream = bytearray()
    for k in range(0, len(raw), 8):
        block = raw[k:k + 8]
        if k and block == raw[k - 8:k]:
            stream += bytes([(6 << 5) | 0, 7])  # length 6 + 2 = 8, distance 7 + 1 = 8
        else:
            stream += bytes([7]) + block
    header = ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 100\nHEIGHT 1\n"
              "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 100\nDATA binary_compressed\n").encode()
    source = tmp_path / "c.pcd"
    source.write_bytes(header + len(stream).to_bytes(4, "little") + len(raw).to_bytes(4, "little") + stream)
    scan = read_scan(source)
    assert np.array_equal(scan.points, xyz.astype(np.float64))
    keep = np.arange(100) < 30
    write_scan(scan, keep, tmp_path / "out.pcd")
    cloud = o3d.io.read_point_cloud(str(tmp_path / "out.pcd"))  # Open3D decodes PCL's LZF itself
    assert np.array_equal(np.asarray(cloud.points), xyz[keep].astype(np.float64))


def test_organised_pcd_keeps_its_grid_and_nan_points_are_unseen(tmp_path):
    xyz = np.arange(24, dtype=np.float32).reshape(8, 3) + 1
    xyz[5] = np.nan  # PCL's missing point
    header = ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4\nHEIGHT 2\n"
              "VIEWPOINT 10 20 30 1 0 0 0\nPOINTS 8\nDATA binary\n").encode()
    (tmp_path / "o.pcd").write_bytes(header + xyz.tobytes())
    scan = read_scan(tmp_path / "o.pcd")
    station = scan.stations[0]
    assert station.pose_known and np.array_equal(station.translation, [10, 20, 30])  # VIEWPOINT
    assert 5 not in station.index and len(station.index) == 7
    keep = np.ones(8, bool)
    keep[2] = False
    write_scan(scan, keep, tmp_path / "out.pcd")
    header_out, records = pcd_read(tmp_path / "out.pcd")
    assert header_out["WIDTH"] == ["4"] and header_out["HEIGHT"] == ["2"] and header_out["POINTS"] == ["8"]
    assert np.isnan(records["x"][[2, 5]]).all() and np.array_equal(records["x"][keep & ~np.isnan(xyz[:, 0])],
                                                                   xyz[keep & ~np.isnan(xyz[:, 0]), 0])


def test_pts_with_several_blocks(tmp_path):
    source = tmp_path / "two.pts"
    source.write_text("2\n1 2 3 10\n4 5 6 20\n3\n7 8 9 30\n1 1 1 40\n2 2 2 50\n")
    scan = read_scan(source)
    assert len(scan) == 5
    write_scan(scan, np.array([1, 0, 1, 0, 1], bool), tmp_path / "out.pts")
    assert (tmp_path / "out.pts").read_text() == "1\n1 2 3 10\n2\n7 8 9 30\n2 2 2 50\n"


def test_write_reports_what_a_target_cannot_hold(tmp_path):
    scan = read_scan(REAL / "pumpAVisualReferenceImage.e57")
    notes = write_scan(scan, np.ones(len(scan), bool), tmp_path / "out.npy", output_format="npy")
    assert notes and "intensity" in notes[0] and notes[0] in scan.info["warnings"]
    assert np.load(tmp_path / "out.npy").shape == (len(scan), 3)


@pytest.mark.parametrize("point_format, version", [(0, "1.2"), (1, "1.2"), (2, "1.2"), (3, "1.2"), (4, "1.3"),
                                                   (5, "1.3"), (6, "1.4"), (7, "1.4"), (8, "1.4"), (9, "1.4"),
                                                   (10, "1.4")])
def test_every_las_point_format_round_trips(tmp_path, point_format, version):
    header = laspy.LasHeader(point_format=point_format, version=version)
    header.add_extra_dim(laspy.ExtraBytesParams(name="reflectance", type=np.float32))
    data = laspy.LasData(header)
    rng = np.random.default_rng(point_format)
    data.x, data.y, data.z = rng.uniform(-20, 20, (3, 300))
    data.intensity = rng.integers(0, 65535, 300)
    data.reflectance = rng.normal(size=300).astype(np.float32)
    source = tmp_path / "in.laz"
    data.write(str(source))
    scan = read_scan(source)
    keep = rng.random(300) < 0.7
    write_scan(scan, keep, tmp_path / "out.laz", mark=np.zeros(300, np.uint8))
    after = laspy.read(tmp_path / "out.laz")
    assert after.header.point_format.id == point_format and str(after.header.version) == version
    assert np.array_equal(after.points.array, laspy.read(source).points.array[keep])
