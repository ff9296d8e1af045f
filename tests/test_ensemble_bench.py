"""bench.ensemble: how several models' scores are combined, thresholded and counted."""
import numpy as np
import pytest

from bench.ensemble import choose_threshold, combined, limit_rule_threshold, set_figures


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
    assert "reflector_free_scans_over_limit" not in figures
    # Named, only the reflector-free scans over the target count: a scan with a ghost losing 0.5 %
    # of its real points is judged by its F1, not by the limit.
    ghostly = np.zeros(1000, bool)
    ghostly[-1] = True
    named = set_figures(labels + [ghostly], [first, second, second], 0.5, ["a", "b", "c"])
    assert named["reflector_free_scans_over_limit"] == {"b": pytest.approx(0.5)}
    assert figures["worst_scan_removed_percent"] == pytest.approx(0.5)
    assert figures["real_removed_share"] == pytest.approx(6 / 2000)


def test_the_limit_rule_holds_a_combination_to_the_reflector_free_scans_as_a_single_model():
    # Validation: ghosts at 0.37 and 0.9, real at 0.32 and 0.1: only 0.35 is perfect (0.30 removes a
    # real point, 0.40 misses a ghost).
    select = {"val": ([np.array([1, 1, 0, 0], bool)],
                      [[np.array([0.37, 0.9, 0.32, 0.1])], [np.array([0.37, 0.9, 0.32, 0.1])]])}
    # A reflector-free scan on which member 0 puts 0.3 % of the points at 0.37, member 1 none.
    lossy, clean = np.full(1000, 0.1), np.full(1000, 0.1)
    lossy[:3] = 0.37
    limit = {"free": ([np.zeros(1000, bool)], [[lossy], [clean]])}
    assert limit_rule_threshold(select, limit, (1,))[0] == 0.35
    assert limit_rule_threshold(select, limit, (0,))[0] == 0.40       # 0.35 would lose 0.3 % of a scan
    # Their mean puts those points at 0.235: below every threshold of the rule, so 0.35 again.
    threshold, f1 = limit_rule_threshold(select, limit, (0, 1), "mean")
    assert threshold == 0.35 and f1 == pytest.approx(1.0)
    # Where every threshold loses too much the rule refuses the combination.
    lossy[:10] = 0.9
    assert limit_rule_threshold(select, limit, (0,)) == (None, None)
