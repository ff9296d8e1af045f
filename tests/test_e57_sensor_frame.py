"""An E57 scan's double-precision x, y, z are held once: the writer's fields and the sensor-frame
points the method reads are one array, read-only; the file's frame is made from it under the pose.
What the method sees is the file's own sensor-frame numbers, and the output keeps them exactly."""
import numpy as np
import pytest

from model.checkpoint import load_bundle
from model.clean import clean_points, clean_scan, station_points
from model.scan_io import Station, read_scan, write_scan
from model.scan_io.e57 import CARTESIAN, write_e57_table
from model.scan_io.pose import quaternion_matrix
from model.scan_io.table import Table
from tests.conftest import mirror_room

ROTATION = quaternion_matrix([np.cos(0.4), 0.0, 0.0, np.sin(0.4)])
TRANSLATION = np.array([500123.25, 4000456.5, 101.75])   # a site frame, as registered projects have


@pytest.fixture(scope="module")
def two_stations(tmp_path_factory):
    """An E57 of two scans of a room: one at the site origin unrotated, one rotated and moved."""
    local_a, _ = mirror_room(seed=1, n_box=800, n_wall=1200)
    local_b, _ = mirror_room(seed=2, n_box=800, n_wall=1200)
    points = np.concatenate([local_a, local_b @ ROTATION.T + TRANSLATION])
    stations = [Station(index=np.arange(len(local_a)), name="a", pose_known=True),
                Station(index=len(local_a) + np.arange(len(local_b)), rotation=ROTATION, translation=TRANSLATION,
                        name="b", pose_known=True)]
    path = tmp_path_factory.mktemp("e57") / "two.e57"
    write_e57_table(Table(points=points, columns={"intensity": np.arange(len(points)) % 4096}, stations=stations),
                    path)
    return path, points


def fields_of(scan, number):
    key = scan.source["scans"][number][0]
    return scan.source["data"][key]


def test_the_sensor_frame_is_the_files_fields_shared_and_read_only(two_stations):
    path, written = two_stations
    scan = read_scan(path)
    moved = scan.station_list()[1]
    fields = fields_of(scan, 1)
    local, _ = station_points(scan, moved)
    assert all(np.shares_memory(local, fields[c]) for c in CARTESIAN)   # one copy, not two
    assert np.array_equal(local, np.column_stack([fields[c] for c in CARTESIAN]))
    assert np.allclose(local, (written[moved.index] - TRANSLATION) @ ROTATION, atol=1e-6)
    assert np.allclose(scan.points, written, atol=1e-6)                  # the file's frame under the pose
    with pytest.raises(ValueError):
        fields["cartesianX"][0] = 0.0                                    # the writer's data cannot change
    with pytest.raises(ValueError):
        local[0, 0] = 0.0


def test_a_station_with_invalid_records_reads_its_own_rows():
    frame = np.arange(30, dtype=np.float64).reshape(10, 3)
    station = Station(index=np.array([100, 102, 109]), pose_known=True, rotation=ROTATION,
                      translation=TRANSLATION, sensor_frame=frame, sensor_first=100)
    local, _ = station_points(None, station)
    assert np.array_equal(local, frame[[0, 2, 9]])


def test_cleaning_judges_the_files_sensor_frame(two_stations, plumbing_model):
    path, written = two_stations
    bundle = load_bundle(plumbing_model)
    scan = read_scan(path)
    result = clean_scan(scan, bundle, threshold=0.5)
    for number, station in enumerate(scan.station_list()):
        fields = fields_of(scan, number)
        own = clean_points(np.column_stack([fields[c] for c in CARTESIAN]), bundle, threshold=0.5)
        assert np.array_equal(result.labels[station.index], own.labels)
        assert np.allclose(result.scores[station.index], own.scores, atol=1e-6)


def test_the_cleaned_file_keeps_the_coordinates_exactly(two_stations, tmp_path):
    path, _ = two_stations
    scan = read_scan(path)
    keep = np.arange(len(scan)) % 3 != 0
    write_scan(scan, keep, tmp_path / "out.e57", output_format="e57")
    again = read_scan(tmp_path / "out.e57")
    for number in range(2):
        before, after = fields_of(scan, number), fields_of(again, number)
        offset, count = scan.source["scans"][number][1:]
        kept = keep[offset:offset + count]
        for c in CARTESIAN:
            assert np.array_equal(after[c], before[c][kept])
    assert np.array_equal(again.points, scan.points[keep])


def test_a_scan_without_a_pose_is_its_fields_and_converts_to_every_format(tmp_path, plumbing_model):
    points, _ = mirror_room(seed=3, n_box=800, n_wall=1200)
    write_e57_table(Table(points=points, columns={}), tmp_path / "one.e57")
    scan = read_scan(tmp_path / "one.e57")
    fields = fields_of(scan, 0)
    assert all(np.shares_memory(scan.points, fields[c]) for c in CARTESIAN) and not scan.points.flags.writeable
    result = clean_scan(scan, load_bundle(plumbing_model), threshold=0.5)
    assert np.array_equal(result.labels, clean_points(np.array(points), load_bundle(plumbing_model),
                                                      threshold=0.5).labels)
    keep = result.labels == 0
    for suffix in ("e57", "las", "ply", "pcd", "pts", "npy", "xyz"):
        write_scan(scan, keep, tmp_path / f"out.{suffix}", output_format=suffix)
        assert np.allclose(read_scan(tmp_path / f"out.{suffix}").points, points[keep], atol=1e-3), suffix
