"""Eq. 5 and the nearest-sampled-range rule: one value per input point, in input order."""
import numpy as np

from model.projection import layerwise_nearest_map
from model.unprojection import (
    cell_labels_from_points, eq5_layers, unproject_eq5, unproject_nearest_sampled)


def test_eq5_layer_is_nearest_reference():
    d = 5.0 * np.arange(1, 33)
    assert eq5_layers(np.array([0.1, 7.4, 7.6, 12.0, 200.0]), d).tolist() == [0, 0, 1, 1, 31]


def test_one_label_per_input_point_in_input_order():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(3000, 3)) * 30
    points[10] = 0.0  # a zero-range point: kept as real, still one value
    labels = (rng.random(3000) < 0.3).astype(np.float32)
    m = layerwise_nearest_map(points, 32, 64)
    cells = cell_labels_from_points(m, labels)
    scores = unproject_nearest_sampled(m, cells)
    assert scores.shape == (3000,) and scores[10] == 0.0
    # Every point the map sampled gets back exactly its own label.
    sampled = np.unique(m.index[m.valid])
    assert np.array_equal(scores[sampled], labels[sampled])
    # Shuffling the input shuffles the output the same way.
    perm = rng.permutation(3000)
    m2 = layerwise_nearest_map(points[perm], 32, 64)
    scores2 = unproject_nearest_sampled(m2, cell_labels_from_points(m2, labels[perm]))
    assert np.array_equal(scores2, scores[perm])


def test_nearest_sampled_fixes_what_eq5_gets_wrong():
    # One ray with a real return at 11 m and a virtual one at 12 m: layers d <= 11.5 sample 11 m,
    # the rest 12 m. Eq. 5 sends 12 m to layer d = 10, which sampled the real 11 m return.
    direction = np.array([0.0, 1.0, 0.0])
    points = np.stack([11.0 * direction, 12.0 * direction])
    labels = np.array([0.0, 1.0], dtype=np.float32)
    m = layerwise_nearest_map(points, 16, 32)
    cells = cell_labels_from_points(m, labels)
    assert unproject_eq5(m, cells).tolist() == [0.0, 0.0]
    assert unproject_nearest_sampled(m, cells).tolist() == [0.0, 1.0]


def test_hidden_point_takes_the_nearer_sampled_layer():
    # Returns at 10.0, 10.05 and 10.2 m: d = 10 samples 10.0, every later layer 10.2, so no layer
    # samples 10.05 m; it is nearer the return in front.
    direction = np.array([1.0, 0.0, 0.0])
    points = np.stack([10.0 * direction, 10.05 * direction, 10.2 * direction])
    m = layerwise_nearest_map(points, 16, 32)
    assert 1 not in set(m.index[m.valid].tolist())
    prob = np.zeros(m.ranges.shape, dtype=np.float32)
    prob[m.index == 2] = 1.0  # the layers that sampled 10.2 m say "virtual"
    scores = unproject_nearest_sampled(m, prob)
    assert scores.tolist() == [0.0, 0.0, 1.0]
