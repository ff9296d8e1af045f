"""bench.ensemble: how several models' scores are combined, thresholded and counted."""
import numpy as np
import pytest

from bench.ensemble import choose_threshold, combined, set_figures


def test_members_scores_are_combined_point_by_point():
    # Two scans, three models.
    per_model = [[np.array([0.9, 0.1]), np.array([0.6])],
                 [np.array([0.3, 0.2]), np.array([0.0])],
                 [np.array([0.6, 0.6]), np.array([0.3])]]
    mean = combined((0, 1, 2), per_model, "mean")
    assert np.allclose(mean[0], [0.6, 0.3]) and np.allclose(mean[1], [0.3])
    assert np.allclose(combined((0, 1, 2), per_model, "median")[0], [0.6, 0.2])
    assert np.allclose(combined((0, 1, 2), per_model, "min")[0], [0.3, 0.1])
    # A subset reads only its members.
    assert np.allclose(combined((0, 2), per_model, "min")[1], [0.3])


def test_the_threshold_is_the_best_mean_f1_of_the_groups_weighed_alike():
    # Group a: ghosts at 0.7, real at 0.3: any threshold in (0.3, 0.7] is perfect.
    # Group b: ghosts at 0.45, real at 0.25: perfect only in (0.25, 0.45].
    a = ([np.array([1, 1, 0, 0], bool)], [[np.array([0.7, 0.7, 0.3, 0.3])]])
    b = ([np.array([1, 0], bool)], [[np.array([0.45, 0.25])]])
    threshold, mean_f1 = choose_threshold({"a": a, "b": b}, (0,))
    assert 0.3 < threshold <= 0.45
    assert mean_f1 == pytest.approx(1.0)


def test_a_reflector_free_set_counts_the_scans_that_lose_more_than_the_target():
    labels = [np.zeros(1000, bool), np.zeros(1000, bool)]
    first, second = np.zeros(1000), np.zeros(1000)
    first[:1] = 0.9      # 0.1 % removed: within 0.2 %
    second[:5] = 0.9     # 0.5 % removed: over
    figures = set_figures(labels, [first, second], 0.5)
    assert figures["scans_over_limit"] == 1
    assert figures["worst_scan_removed_percent"] == pytest.approx(0.5)
    assert figures["real_removed_share"] == pytest.approx(6 / 2000)
