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


class _FixedTrees:
    """Stands in for a fitted classifier: a fixed probability per row."""

    def __init__(self, prob):
        self.prob = np.asarray(prob)

    def predict_proba(self, feats):
        assert len(feats) == len(self.prob)
        return np.stack([1 - self.prob, self.prob], axis=1)


def test_the_distilled_target_is_the_trees_probability_with_the_rows_weights():
    from bench.tree_head import distilled_target

    target = np.array([[1, 1.0], [0, 10.0], [1, 2.0]], dtype=np.float32)
    taught = distilled_target(_FixedTrees([0.8, 0.1, 0.4]), np.zeros((3, 5), np.float32), target)
    assert taught.dtype == np.float32
    assert np.allclose(taught[:, 0], [0.8, 0.1, 0.4]) and np.array_equal(taught[:, 1], target[:, 1])
    assert np.array_equal(target[:, 0], [1, 0, 1])          # the rows' own labels are left alone


def test_binned_inputs_encode_each_column_piecewise_linearly_between_its_quantiles():
    import torch

    from bench.tree_head import BinnedInputs

    rows = np.column_stack([np.linspace(0, 1, 101), (np.arange(101) >= 50).astype(float)]).astype(np.float32)
    encode = BinnedInputs(rows, bins=2)   # column 0: bins 0-0.5 and 0.5-1; column 1: 0-1, then a step at 1
    out = encode(torch.tensor([[0.25, 0.0], [0.75, 1.0], [-3.0, 1.0]])).numpy()
    assert out.shape == (3, 4)
    assert np.allclose(out[:, :2], [[0.5, 0.0], [1.0, 0.5], [0.0, 0.0]])   # clipped below the first bin
    assert np.allclose(out[:, 2:], [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])   # nothing lies past the step


def test_the_training_subset_keeps_each_row_with_its_target():
    from bench.tree_head import training_subset

    feats = np.arange(40, dtype=np.float32).reshape(20, 2)
    target = np.stack([np.arange(20) % 2, np.arange(20) * 10.0], axis=1)
    sub_feats, sub_target = training_subset(feats, target, 7, seed=3)
    assert sub_feats.shape == (7, 2) and sub_target.shape == (7, 2)
    rows = (sub_feats[:, 0] // 2).astype(int)
    assert len(set(rows)) == 7 and np.all(np.diff(rows) > 0)        # no repeats, original order
    assert np.array_equal(sub_target[:, 1], rows * 10.0)              # each row's own weight
    all_feats, _ = training_subset(feats, target, 50, seed=3)
    assert all_feats is feats


def test_shuffling_a_group_costs_only_what_the_judge_reads_from_it():
    from bench.tree_head import shuffled_group_f1

    rng = np.random.default_rng(0)
    labels = rng.random(2000) < 0.3
    feats = np.stack([labels.astype(np.float32), rng.random(2000).astype(np.float32)], axis=1)
    target = np.stack([labels, np.ones(2000)], axis=1)
    lost = shuffled_group_f1(lambda rows: rows[:, 0], feats, target,
                             {"read": np.array([0]), "ignored": np.array([1])}, seed=1)
    assert lost["ignored"] == 1.0                  # the judge never looks at column 1
    assert lost["read"] < 0.6                      # without column 0 it is guessing
    assert np.array_equal(feats[:, 0], labels)     # the rows given are left as they were


def test_the_column_groups_cover_every_column_once():
    from bench.tree_head import column_groups

    groups = column_groups(88, 3)
    every = np.concatenate(list(groups.values()))
    assert sorted(every.tolist()) == list(range(88))
    assert len(groups["intensity"]) > 0 and len(groups["network"]) > 0
