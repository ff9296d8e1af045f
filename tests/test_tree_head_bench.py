"""bench.tree_head's scoring: precision, recall and F1 weighted as the head's rows are (each class
drawn, then weighted back to its share of the scan)."""
import numpy as np

from bench.tree_head import scores_table


def test_rows_count_by_their_weight():
    prob = np.array([0.9, 0.9, 0.2, 0.9, 0.1])
    # label, weight: two virtual rows standing for 1 point each, three real rows for 10 each
    target = np.array([[1, 1.0], [1, 1.0], [0, 10.0], [0, 10.0], [0, 10.0]])
    at_half = scores_table(prob, target)["at"]["0.50"]
    # flagged: both virtual rows (2 points) and one real row (10 points); no virtual point kept
    assert np.isclose(at_half["precision"], 2 / 12) and np.isclose(at_half["recall"], 1.0)
    assert np.isclose(at_half["f1"], 2 * (2 / 12) / (2 / 12 + 1))


def test_the_best_threshold_is_the_one_with_the_best_f1():
    prob = np.array([0.32, 0.6, 0.1, 0.28])
    target = np.array([[1, 1.0], [1, 1.0], [0, 1.0], [0, 1.0]])
    table = scores_table(prob, target)
    assert table["best_threshold"] == 0.30          # the one threshold with both ghosts and no real row
    assert table["at"]["0.30"]["f1"] == 1.0 and table["at"]["0.25"]["precision"] == 2 / 3
    assert table["at"]["0.50"]["recall"] == 0.5
