#!/usr/bin/env bash
# `make demo`: the real service end to end. Starts it (make up: Redis, S3 server, a worker, beat,
# the API), uploads the bundled sample scan with `vpr submit` (a real HTTP client), waits for the
# job, downloads the cleaned cloud, labels, report and preview, and scores the labels.
# The sample is a held-out ray-traced street (seed 2000, never used in training) in the 3DRN layout:
# N x 4 float32 x, y, z, label; the service ignores the label column, the demo uses it to score.
set -euo pipefail
cd "$(dirname "$0")/.."
out=out/demo
rm -rf "$out" && mkdir -p "$out"
.venv/bin/python scripts/local_stack.py up
export VPR_URL="http://${VPR_API_HOST:-127.0.0.1}:${VPR_API_PORT:-8000}"
export VPR_KEY="${VPR_DEMO_KEY:-demo-key}"
.venv/bin/vpr submit samples/street_demo.npy --wait --out "$out"
.venv/bin/python - "$out" <<'PY'
import json, sys
from pathlib import Path
import numpy as np
out = Path(sys.argv[1])
report = json.loads(next(out.glob("*_report.json")).read_text())
truth = np.load("samples/street_demo.npy")[:, 3] > 0.5
labels = np.load(next(out.glob("*_labels.npy"))).astype(bool)
tp = int((truth & labels).sum()); fp = int((~truth & labels).sum()); fn = int((truth & ~labels).sum())
precision = tp / max(tp + fp, 1); recall = tp / max(tp + fn, 1)
print(f"\nmodel      {report['model']['name']} ({report['model']['sha256'][:12]})")
print(f"points     {report['points_in']:,} in, {report['points_removed']:,} removed, {report['points_out']:,} out")
print(f"seconds    " + ", ".join(f"{k} {v:.2f}" for k, v in report['seconds'].items()))
print(f"truth      {int(truth.sum()):,} virtual points in the sample")
print(f"accuracy   precision {precision:.3f}, recall {recall:.3f}, "
      f"F1 {2 * precision * recall / max(precision + recall, 1e-9):.3f}")
print(f"\nwritten    {', '.join(sorted(p.name for p in out.iterdir()))} in {out}/")
print("the service is still running (make down stops it)")
PY
