"""bench.error_sources: each final error goes to the first stage that explains it."""
import numpy as np

from bench.error_sources import add_scan, empty_row, error_groups, summary


def _bools(text: str) -> np.ndarray:
    return np.array([c == "1" for c in text])


def test_each_error_goes_to_the_first_stage_that_explains_it():
    labels = _bools("11110000")
    removed = _bools("01011010")    # errors at 0, 2 (ghosts kept), 4, 6 (real removed)
    ceiling = _bools("01110000")    # the map is wrong at 0 only
    network = _bools("11011100")    # the network is wrong at 2, 4, 5 (and right at 0, 6)
    groups = error_groups(labels, removed, network, ceiling)
    assert np.flatnonzero(groups["map"]).tolist() == [0]
    assert np.flatnonzero(groups["network"]).tolist() == [2, 4]
    assert np.flatnonzero(groups["point stage"]).tolist() == [6]
    assert np.flatnonzero(groups["fixed"]).tolist() == [5]     # network wrong, final right
    errors = groups["map"] | groups["network"] | groups["point stage"]
    assert (errors == (removed != labels)).all()


def test_summary_sets_one_groups_errors_right_and_nothing_else():
    labels = _bools("11110000")
    removed = _bools("01011010")
    row = empty_row()
    add_scan(row, labels, removed, _bools("11011100"), _bools("01110000"))
    assert (row["tp"], row["fp"], row["fn"]) == (2, 2, 2)
    assert (row["network fp"], row["network fn"], row["point stage fp"], row["map fn"]) == (1, 1, 1, 1)
    out = summary(row)
    assert out["metrics"]["f1"] == 0.5
    # The network's errors set right: tp 3, fp 1, fn 1 -> F1 0.75.
    assert out["f1 without network errors"] == 0.75
    # The point stage's: one real point no longer removed, tp 2, fp 1, fn 2 -> P 2/3, R 1/2.
    assert abs(out["f1 without point stage errors"] - 2 * (2 / 3) * 0.5 / (2 / 3 + 0.5)) < 1e-12


def test_the_networks_verdict_overrules_the_point_stage_only_outside_its_bounds():
    from bench.error_sources import overruled_counts, prob_bins

    labels = _bools("1100")
    removed = _bools("0110")
    prob = np.array([0.97, 0.5, 0.02, 0.5])
    row = empty_row()
    add_scan(row, labels, removed, prob >= 0.5, labels, prob)
    table = row["by_network_prob"]
    assert table.sum() == 4 and table[prob_bins(np.array([0.97]))[0], 1, 0] == 1
    # The point stage alone: tp 1, fp 1, fn 1.
    assert overruled_counts(table, 0.0, 1.0) == (1, 1, 1, 4)
    # From 0.95 up the network removes the ghost the point stage kept; below 0.05 it keeps the
    # real point the point stage removed; the two points at 0.5 stay the point stage's.
    assert overruled_counts(table, 0.05, 0.95) == (2, 0, 0, 4)
    assert overruled_counts(table, 0.0, 0.95) == (2, 1, 0, 4)


def test_the_point_stages_errors_go_to_the_step_that_made_them():
    labels = _bools("1100")
    removed = _bools("0011")          # every point wrong at the end
    right = labels                     # the map and the network right everywhere
    head = _bools("0110")             # wrong at 0 and 2
    voted = _bools("0101")            # wrong at 0 and 3
    groups = error_groups(labels, removed, right, right, head, voted)
    assert np.flatnonzero(groups["head"]).tolist() == [0]      # the head, and nothing mended it
    assert np.flatnonzero(groups["vote"]).tolist() == [3]      # the head right, the vote not
    assert np.flatnonzero(groups["gate"]).tolist() == [1, 2]   # the vote right, the gate not
    assert (groups["head"] | groups["vote"] | groups["gate"]).tolist() == groups["point stage"].tolist()


def test_the_networks_own_metrics_come_from_its_probability_table():
    from bench.error_sources import network_alone

    labels = _bools("1100")
    prob = np.array([0.97, 0.3, 0.6, 0.1])      # the network: tp 1, fn 1, fp 1
    row = empty_row()
    add_scan(row, labels, labels, prob >= 0.5, labels, prob)
    alone = network_alone(row["by_network_prob"], 0.5)
    assert (alone["tp"], alone["fp"], alone["fn"], alone["points"]) == (1, 1, 1, 4)
    assert network_alone(row["by_network_prob"], 0.25)["tp"] == 2


def test_the_heads_score_table_counts_the_final_decisions_by_the_heads_score():
    labels = _bools("10")
    row = empty_row()
    add_scan(row, labels, _bools("00"), labels, labels, np.array([0.9, 0.1]), labels, labels,
             np.array([0.97, 0.02]))
    table = row["by_head_score"]
    assert table[19, 1, 0] == 1 and table[0, 0, 0] == 1 and table.sum() == 2
