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
