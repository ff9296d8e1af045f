"""Cleaning a file with several stations: each station from its own sensor frame, joined back into
the file's point order; unseen points untouched; the georeferenced-file warning."""
import numpy as np
import pytest

from model.checkpoint import load_bundle
from model.clean import clean_points, clean_scan, clean_station, join_station_results
from model.scan_io import Scan, Station
from model.scan_io.pose import quaternion_matrix
from tests.conftest import mirror_room


@pytest.fixture(scope="module")
def bundle(plumbing_model):
    return load_bundle(plumbing_model)


def two_station_scan():
    """The same room seen from two poses, the second rotated and moved, plus 5 invalid points."""
    local_a, _ = mirror_room(seed=1, n_box=800, n_wall=1200)
    local_b, _ = mirror_room(seed=2, n_box=800, n_wall=1200)
    rotation = quaternion_matrix([np.cos(0.4), 0.0, 0.0, np.sin(0.4)])
    translation = np.array([250.0, -40.0, 3.0])
    world_b = local_b @ rotation.T + translation
    junk = np.zeros((5, 3))
    points = np.concatenate([local_a, junk, world_b])
    a = np.arange(len(local_a))
    b = len(local_a) + 5 + np.arange(len(local_b))
    stations = [Station(index=a, name="a", pose_known=True),
                Station(index=b, rotation=rotation, translation=translation, name="b", pose_known=True)]
    return Scan(points=points, format="npy", stations=stations), local_a, local_b


def test_each_station_is_cleaned_in_its_own_frame(bundle):
    scan, local_a, local_b = two_station_scan()
    result = clean_scan(scan, bundle, threshold=0.5)
    a, b = (s.index for s in scan.stations)
    assert np.allclose(result.scores[a], clean_points(local_a, bundle, threshold=0.5).scores, atol=1e-5)
    assert np.allclose(result.scores[b], clean_points(local_b, bundle, threshold=0.5).scores, atol=1e-5)
    unseen = np.setdiff1d(np.arange(len(scan)), np.concatenate([a, b]))
    assert unseen.size == 5 and not result.labels[unseen].any() and not result.scores[unseen].any()
    assert [s["name"] for s in result.stations] == ["a", "b"]
    assert [s["points"] for s in result.stations] == [len(a), len(b)]
    assert sum(s["removed"] for s in result.stations) == result.removed


def test_station_tasks_join_to_the_same_result(bundle):
    scan, _, _ = two_station_scan()
    whole = clean_scan(scan, bundle)
    parts = [clean_station(scan, k, bundle) for k in range(2)]
    assert len(parts[1].labels) == len(scan.stations[1].index)
    joined = join_station_results(scan, parts)
    assert np.array_equal(joined.labels, whole.labels) and np.allclose(joined.scores, whole.scores)
    with pytest.raises(ValueError):
        join_station_results(scan, parts[:1])


def test_origin_applies_to_stations_without_a_pose(bundle):
    points, _ = mirror_room(seed=3, n_box=800, n_wall=1200)
    origin = np.array([100.0, 200.0, 5.0])
    scan = Scan(points=points + origin, format="npy")
    moved = clean_scan(scan, bundle, origin=origin)
    assert np.allclose(moved.scores, clean_points(points, bundle).scores, atol=1e-5)
    assert not moved.warnings


def test_far_points_without_an_origin_are_warned_about(bundle):
    points, _ = mirror_room(seed=4, n_box=800, n_wall=1200)
    scan = Scan(points=points + [500000.0, 4000000.0, 100.0], format="npy")
    result = clean_scan(scan, bundle)
    assert len(result.warnings) == 1 and "km from (0, 0, 0)" in result.warnings[0]
    assert scan.info["warnings"] == result.warnings
    assert not clean_scan(Scan(points=scan.points, format="npy"), bundle, origin=(0, 0, 0)).warnings
