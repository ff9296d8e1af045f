"""The validation limit rule for a model's threshold (model/threshold_rule.py) and
scripts/select_threshold.py, which applies it to a model file."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from model.threshold_rule import choose, threshold_rows

ROOT = Path(__file__).resolve().parent.parent


def test_the_rule_takes_the_best_f1_among_thresholds_that_keep_every_reflector_free_scan_within_the_limit():
    labels = np.array([1, 1, 1, 0, 0, 0, 0, 0], bool)
    scores = np.array([0.9, 0.6, 0.37, 0.1, 0.1, 0.1, 0.1, 0.1], np.float32)
    clean = np.full(1000, 0.1, np.float32)
    one_bad = clean.copy()
    one_bad[:3] = 0.37                      # 0.3 % of this scan's points at 0.35, none at 0.4
    rows = threshold_rows([(labels, scores)], [clean, one_bad], [0.35, 0.4, 0.5])
    assert [round(r["worst_free_removed_percent"], 3) for r in rows] == [0.3, 0.0, 0.0]
    assert rows[0]["f1"] == 1.0 and rows[1]["f1"] < 1.0    # 0.35 finds every ghost, 0.4 misses one
    assert choose(rows, 0.2) is rows[1]
    assert choose(rows, 0.3) is rows[0]
    # A scan's own share counts, not the pooled one (the two scans together lose 0.15 % at 0.35).
    assert choose(threshold_rows([(labels, scores)], [one_bad], [0.35]), 0.2) is None


def test_on_a_tie_the_lower_threshold_is_kept():
    rows = [{"threshold": 0.4, "f1": 0.8, "worst_free_removed_percent": 0.1},
            {"threshold": 0.35, "f1": 0.8, "worst_free_removed_percent": 0.1}]
    assert choose(rows, 0.2)["threshold"] == 0.35


def test_the_script_scores_labelled_scans_with_a_shipped_model_and_writes_its_table(tmp_path):
    from model.synth import ScannerParams, generate_scan
    for kind, seed in [("office", 7100), ("no_reflector", 7101)]:
        scan = generate_scan(kind, seed, ScannerParams(step_deg=0.6), randomize_scanner=False)
        folder = tmp_path / ("val" if kind == "office" else "free")
        folder.mkdir()
        np.save(folder / f"{kind}.npy", np.column_stack([scan.points, scan.labels]).astype(np.float32))
    out = tmp_path / "table.json"
    run = subprocess.run([sys.executable, str(ROOT / "scripts" / "select_threshold.py"),
                          str(ROOT / "model" / "weights" / "v14.pt"), "--val", str(tmp_path / "val"),
                          "--reflector-free", str(tmp_path / "free"), "--thresholds", "0.35", "0.5",
                          "--max-removed", "100", "--json", str(out)],
                         capture_output=True, text=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert run.returncode == 0, run.stderr
    table = json.loads(out.read_text())
    assert [r["threshold"] for r in table["rows"]] == [0.35, 0.5]
    assert table["chosen"] in (0.35, 0.5) and table["model"] == "vpr-cpu-v14"
    assert table["rows"][0]["recall"] >= table["rows"][1]["recall"]
    assert "<- chosen" in run.stdout
    missing = subprocess.run([sys.executable, str(ROOT / "scripts" / "select_threshold.py"),
                              str(ROOT / "model" / "weights" / "v14.pt"), "--val", str(tmp_path / "val"),
                              "--reflector-free", str(tmp_path / "nothing_here")],
                             capture_output=True, text=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert missing.returncode != 0 and "nothing_here" in missing.stderr


def test_the_script_refuses_a_gated_model_unless_told_to_choose_without_its_gate(tmp_path):
    run = subprocess.run([sys.executable, str(ROOT / "scripts" / "select_threshold.py"),
                          str(ROOT / "model" / "weights" / "default.pt"), "--val", str(tmp_path),
                          "--reflector-free", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert run.returncode != 0
    assert "has a region gate" in run.stderr and "bench.region_growth" in run.stderr
