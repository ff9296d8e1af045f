#!/usr/bin/env bash
# `make demo`: clean the bundled sample scan with the installed model and show what was removed.
# The sample is a held-out ray-traced street (seed 2000, never used in training) in the 3DRN layout:
# N x 4 float32 x, y, z, label; vpr clean ignores the label column, the demo uses it to score.
set -euo pipefail
cd "$(dirname "$0")/.."
out=out/demo
mkdir -p "$out"
.venv/bin/vpr clean samples/street_demo.npy -o "$out/street_clean.npy" \
    --labels-out "$out/labels.npy" --scores-out "$out/scores.npy" --report "$out/report.json"
.venv/bin/python - "$out" <<'PY'
import json, sys
import numpy as np
out = sys.argv[1]
report = json.load(open(f"{out}/report.json"))
truth = np.load("samples/street_demo.npy")[:, 3] > 0.5
labels = np.load(f"{out}/labels.npy").astype(bool)
tp = int((truth & labels).sum()); fp = int((~truth & labels).sum()); fn = int((truth & ~labels).sum())
precision = tp / max(tp + fp, 1); recall = tp / max(tp + fn, 1)
print(f"\nmodel      {report['model']['name']} ({report['model']['sha256'][:12]})")
print(f"points     {report['points_in']:,} in, {report['points_removed']:,} removed, {report['points_out']:,} out")
print(f"seconds    " + ", ".join(f"{k} {v:.2f}" for k, v in report['seconds'].items()))
print(f"truth      {int(truth.sum()):,} virtual points in the sample")
print(f"accuracy   precision {precision:.3f}, recall {recall:.3f}, "
      f"F1 {2 * precision * recall / max(precision + recall, 1e-9):.3f}")
print(f"\nwritten    {out}/street_clean.npy, labels.npy, scores.npy, report.json")
PY
