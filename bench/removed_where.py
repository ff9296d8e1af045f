"""Where a model removes real points, scan by scan: how many, at what range and elevation, and
how many lie on the scan's floor (docs/RESULTS.md, "The finer map at half the rate").

    .venv/bin/python -m bench.removed_where runs/cpu_v18.pt --set bare_test=data/bare_test --top 4

The scores come from bench.ensemble's cache (scored as `vpr evaluate` does, computed once per
model and scan), the threshold is the model's own. A reflector-free scan's loss that is one
region (a far floor at grazing angles, one wall) points at a kind of geometry the training scans
lack; a loss spread thinly over the scan points at calibration.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bench.ensemble import cached_scores, own_threshold
from cli.evaluate_command import scan_files
from cli.inputs import scan_names, validation_group
from model.evaluation import point_metrics

# A point this close above the scan's lowest point counts as floor.
FLOOR_BAND_M = 0.5


def removed_where(xyz: np.ndarray, labels: np.ndarray, scores: np.ndarray, threshold: float) -> dict:
    """`xyz` relative to the scanner. The real points removed at `threshold`: their share (per
    cent of the real points, as point_metrics counts it), the 5th/50th/95th percentiles of their
    range and elevation (degrees), and the share of them on the floor; with the scan's largest
    horizontal range and the scanner's height above its lowest point for scale."""
    removed = ~labels.astype(bool) & (scores >= threshold)
    metrics = point_metrics(labels.astype(bool), scores >= threshold)
    above_floor = float(-xyz[:, 2].min()) if len(xyz) else 0.0
    figures = {"points": int(len(xyz)), "real_removed": int(removed.sum()),
               "real_removed_percent": 100.0 * metrics["real_removed_share"],
               "largest_horizontal_range_m": float(np.hypot(xyz[:, 0], xyz[:, 1]).max()) if len(xyz) else 0.0,
               "scanner_above_floor_m": above_floor}
    if removed.any():
        lost = xyz[removed]
        elevation = np.degrees(np.arctan2(lost[:, 2], np.hypot(lost[:, 0], lost[:, 1])))
        figures.update({"range_m_p5_p50_p95": np.percentile(np.linalg.norm(lost, axis=1), [5, 50, 95]).tolist(),
                        "elevation_deg_p5_p50_p95": np.percentile(elevation, [5, 50, 95]).tolist(),
                        "on_floor_share": float(np.mean(lost[:, 2] <= -above_floor + FLOOR_BAND_M))})
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path)
    parser.add_argument("--set", action="append", required=True, help="NAME=DIR or NAME=DIR/*")
    parser.add_argument("--cache", type=Path, default=Path("runs/ensemble"))
    parser.add_argument("--top", type=int, default=5, help="show the scans that lose the most (default 5)")
    args = parser.parse_args()
    from model.clean import set_cpu_threads
    from model.scan_io import read_scan
    from model.scan_io.origin import sidecar_origin

    set_cpu_threads()
    threshold = own_threshold(args.model)
    for spec in args.set:
        try:
            name, paths = validation_group(spec)
        except ValueError as error:
            raise SystemExit(f"error: {error}")
        labels, scores = cached_scores(args.model, name, paths, args.cache)
        files = scan_files(paths)
        rows = [(scan, removed_where(read_scan(path).points - np.asarray(sidecar_origin(path) or (0.0, 0.0, 0.0)),
                                     scan_labels, scan_scores, threshold))
                for path, scan, scan_labels, scan_scores in zip(files, scan_names(files), labels, scores)]
        rows.sort(key=lambda row: -row[1]["real_removed_percent"])
        print(f"{name}: {args.model.stem} at {threshold}, {len(rows)} scans, the {min(args.top, len(rows))} losing most")
        for scan, f in rows[:args.top]:
            line = (f"  {scan}: {f['real_removed_percent']:.3f} % of {f['points']:,} points "
                    f"(out to {f['largest_horizontal_range_m']:.1f} m, scanner "
                    f"{f['scanner_above_floor_m']:.1f} m above the floor)")
            if f["real_removed"]:
                r, e = f["range_m_p5_p50_p95"], f["elevation_deg_p5_p50_p95"]
                line += (f"; range {r[0]:.1f}/{r[1]:.1f}/{r[2]:.1f} m, elevation {e[0]:.0f}/{e[1]:.0f}/{e[2]:.0f} deg "
                         f"(5th/50th/95th), {100 * f['on_floor_share']:.0f} % on the floor")
            print(line, flush=True)


if __name__ == "__main__":
    main()
