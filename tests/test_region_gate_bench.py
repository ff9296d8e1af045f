"""bench.region_gate's choice among gates: least reflector-free loss among those level on F1."""
from bench.region_gate import choose_gate


def row(f1, worst):
    return {"f1": f1, "worst_free_removed_percent": worst, "threshold": 0.35}


def test_among_gates_level_on_f1_the_one_whose_worst_limit_scan_loses_least_is_chosen():
    allowed = {"none": row(0.8758, 0.162), "300/scan": row(0.8761, 0.119), "1000/scan": row(0.8759, 0.0),
               "30deg2/scan": row(0.8759, 0.0), "50deg2/scan": row(0.8759, 0.0), "1000/10": row(0.8266, 0.0)}
    # Level on both with 1000/scan and 50deg2/scan: square degrees first, then the first listed.
    assert choose_gate(allowed) == "30deg2/scan"


def test_a_gate_clean_on_the_limit_scans_but_worse_on_f1_is_not_chosen():
    allowed = {"none": row(0.8758, 0.162), "1000/scan": row(0.8717, 0.0)}
    assert choose_gate(allowed) == "none"


def test_among_drops_level_on_f1_the_one_of_higher_f1_then_the_smaller_drop_is_chosen():
    from bench.region_growth import choose_drop

    allowed = {0.0: row(0.8759, 0.0), 0.1: row(0.8764, 0.0), 0.15: row(0.8766, 0.0), 0.2: row(0.8770, 0.0)}
    assert choose_drop(allowed) == 0.2
    assert choose_drop({0.0: row(0.8759, 0.0), 0.2: row(0.8762, 0.1)}) == 0.0      # cleaner on the limit
    assert choose_drop({0.05: row(0.8760, 0.0), 0.1: row(0.8760, 0.0)}) == 0.05


def test_the_bench_grows_what_the_pipelines_gate_removes():
    """bench.region_growth's masks are model.ghost_regions.gate_scores' with the same core margin,
    also where pairs share a level (0.55 - 0.1 is the core 0.45; 0.45 - 0.1 and 0.55 - 0.2 are one)."""
    import numpy as np

    from bench.region_growth import grown_masks
    from model.config import RegionGate
    from model.ghost_regions import angular_step_deg, gate_scores
    from tests.test_ghost_regions import scored_scan

    points, scores, _, _ = scored_scan()
    gate = RegionGate(min_size=100, near_steps=None, unit="points")
    masks = grown_masks(points, scores, gate, cores=[0.45, 0.55], drops=[0.0, 0.1, 0.2])
    step = angular_step_deg(points)
    for core in (0.45, 0.55):
        for drop in (0.0, 0.1, 0.2):
            shipped = gate if drop == 0 else gate.model_copy(update={"core_margin": drop})
            threshold = round(core - drop, 3)
            gated_scores, _ = gate_scores(points, scores, threshold, shipped, step_deg=step)
            assert masks[(drop, core)].any()
            assert np.array_equal(masks[(drop, core)], gated_scores >= threshold)


def test_the_oracle_removes_a_region_whole_where_most_of_it_is_virtual():
    import numpy as np

    from bench.region_oracle import oracle_removed
    from tests.test_ghost_regions import scored_scan

    points, scores, b, g = scored_scan()
    labels = np.zeros(len(points), dtype=bool)
    labels[b:b + 600] = True             # the ghost's body is virtual, its fringe (300) is not
    removed = oracle_removed(points, scores, labels, 0.35, step_deg=0.3)
    assert removed[b:b + g].all()        # one region of 900, two thirds virtual: removed whole
    assert not removed[b + g:].any() and not removed[:b].any()


def test_pairs_below_the_lowest_threshold_are_left_out_and_the_rest_are_the_same_masks():
    import numpy as np

    from bench.region_growth import grown_masks
    from model.config import RegionGate
    from tests.test_ghost_regions import scored_scan

    points, scores, _, _ = scored_scan()
    gate = RegionGate(min_size=100, near_steps=None, unit="points")
    every = grown_masks(points, scores, gate, cores=[0.45, 0.55], drops=[0.0, 0.1, 0.2])
    some = grown_masks(points, scores, gate, cores=[0.45, 0.55], drops=[0.0, 0.1, 0.2], lowest=0.4)
    assert set(some) == {(0.0, 0.45), (0.0, 0.55), (0.1, 0.55)}
    for key, mask in some.items():
        assert np.array_equal(mask, every[key])
