"""bench.size_routing: small scans judged by one model, large ones by the other."""
import numpy as np

from bench.ensemble import set_figures
from bench.size_routing import routed_decisions


def test_each_scan_is_judged_by_the_model_its_size_picks_at_that_models_threshold():
    labels = [np.array([True, False, False]), np.array([True, True, False, False, False])]
    small = [np.array([0.5, 0.1, 0.1]), np.array([0.5, 0.5, 0.5, 0.1, 0.1])]   # removes at 0.4
    large = [np.array([0.1, 0.1, 0.7]), np.array([0.7, 0.7, 0.1, 0.1, 0.1])]   # removes at 0.6
    decided = routed_decisions(labels, small, large, 0.4, 0.6, min_points=4)
    # The 3-point scan goes to the first model, the 5-point scan to the second.
    assert [d.tolist() for d in decided] == [[1, 0, 0], [1, 1, 0, 0, 0]]
    figures = set_figures(labels, decided, 0.5)
    assert (figures["tp"], figures["fp"], figures["fn"]) == (3, 0, 0)
    # min_points 0: the second model alone, its false positive on the first scan counted.
    alone = set_figures(labels, routed_decisions(labels, small, large, 0.4, 0.6, min_points=0), 0.5)
    assert (alone["tp"], alone["fp"], alone["fn"]) == (2, 1, 1) and alone["scans_over_limit"] == 1
