"""What the representation allows: perfect cell labels unprojected to points, per ERP size, layer
spacing and rule.

    .venv/bin/python -m bench.ceiling [DIR]   (default data/test: held-out ray-traced scans)

Each valid cell takes the label of the point it sampled; every input point then takes a cell's
label by Eq. 5 or by the nearest sampled range. Pooled point-level P / R / F1 (virtual = positive).
Layer spacings: the paper's uniform 5 m (d_i = 5 ... 160 m) and the geometric 2 ... 160 m of
`vpr train --layers geometric`, both with L = 32.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from model.config import PipelineConfig
from model.evaluation import point_metrics
from model.projection import layerwise_nearest_map
from model.training import load_labelled
from model.unprojection import cell_labels_from_points, unproject_eq5, unproject_nearest_sampled

SCHEMES = {"uniform 5 m": PipelineConfig(layer_scheme="uniform"),
           "geometric 2-160 m": PipelineConfig(layer_scheme="geometric")}


def main() -> None:
    directory = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("data/test")
    scans = [load_labelled(p) for p in sorted(directory.glob("*.npy")) if not p.name.endswith(".intensity.npy")]
    labels = np.concatenate([lab for _, lab in scans])
    print(f"{len(scans)} scans, {labels.size:,} points, {labels.mean():.1%} virtual\n")
    print("| ERP size | layers | Eq. 5 P / R / F1 | nearest sampled range P / R / F1 |\n|---|---|---|---|")
    for h, w in ((128, 256), (256, 512), (512, 1024)):
        for scheme, config in SCHEMES.items():
            cells = {"eq5": [], "nearest": []}
            for points, lab in scans:
                m = layerwise_nearest_map(points, h, w, config.ref_dists)
                perfect = cell_labels_from_points(m, lab)
                cells["eq5"].append(unproject_eq5(m, perfect) >= 0.5)
                cells["nearest"].append(unproject_nearest_sampled(m, perfect) >= 0.5)
            row = [point_metrics(labels, np.concatenate(cells[k])) for k in ("eq5", "nearest")]
            print(f"| {h} x {w} | {scheme} | "
                  + " | ".join(f"{r['precision']:.3f} / {r['recall']:.3f} / {r['f1']:.3f}" for r in row) + " |",
                  flush=True)


if __name__ == "__main__":
    main()
