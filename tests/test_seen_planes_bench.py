"""bench.seen_planes' split of the points behind a first surface by label and decision."""
import numpy as np

from bench.seen_planes import group_shares


def test_each_group_gets_its_own_points_and_the_share_of_each_column_among_them():
    labels = np.array([0, 0, 0, 1, 1, 1], dtype=bool)
    removed = np.array([1, 0, 0, 1, 1, 0], dtype=bool)
    in_plane = np.array([1, 1, 0, 0, 1, 1], dtype=bool)
    rows = {row["group"]: row for row in group_shares(labels, removed, {"near": in_plane})}
    assert {name: row["points"] for name, row in rows.items()} == {
        "real removed": 1, "real kept": 2, "ghost removed": 2, "ghost kept": 1}
    assert rows["real removed"]["near"] == 1.0 and rows["real kept"]["near"] == 0.5
    assert rows["ghost removed"]["near"] == 0.5 and rows["ghost kept"]["near"] == 1.0


def test_an_empty_group_has_no_share():
    rows = group_shares(np.zeros(3, dtype=bool), np.zeros(3, dtype=bool), {"near": np.ones(3, dtype=bool)})
    empty = [row for row in rows if row["points"] == 0]
    assert len(empty) == 3 and all(np.isnan(row["near"]) for row in empty)
