"""What the installed model removes from the real plant-room scan, with a picture.

    .venv/bin/python -m bench.real_scan [E57] [--out docs/results]

The scan (../shared/fixtures/real/pumpAVisualReferenceImage.e57, 155,201 points, identity pose)
has no ground truth: this reports counts and draws the scan in ERP (azimuth x elevation) with the
points the model removes in red, so a person can judge them. The model reads the scan's intensity
as `vpr clean` does (where it has an intensity vote); the count by geometry alone is reported beside.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from model.checkpoint import load_bundle
from model.clean import clean_points, set_cpu_threads

DEFAULT_SCAN = next((p / "shared/fixtures/real/pumpAVisualReferenceImage.e57" for p in Path(__file__).resolve().parents
                     if (p / "shared/fixtures/real").is_dir()),
                    Path("/work/shared/fixtures/real/pumpAVisualReferenceImage.e57"))


def read_e57_scan(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points of the first scan in its sensor frame (E57 poses map sensor to file frame, so the
    file's points are already relative to the pose's translation once it is subtracted), intensity."""
    import pye57

    e57 = pye57.E57(str(path))
    data = e57.read_scan_raw(0)
    header = e57.get_header(0)
    points = np.column_stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]]).astype(np.float64)
    intensity = np.asarray(data.get("intensity", np.ones(len(points))), dtype=np.float32)
    return points, np.asarray(header.translation, dtype=np.float64), intensity


def draw(points: np.ndarray, labels: np.ndarray, intensity: np.ndarray, path: Path, title: str,
         band: tuple[float, float] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = np.linalg.norm(points, axis=1)
    azimuth = np.degrees(np.arctan2(points[:, 1], points[:, 0]))
    elevation = np.degrees(np.arcsin(points[:, 2] / np.maximum(r, 1e-9)))
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), dpi=110, sharex=True)
    grey = np.clip(intensity / max(np.percentile(intensity, 99), 1e-9), 0, 1)
    axes[0].scatter(azimuth, elevation, c=grey, cmap="gray", s=0.3, linewidths=0)
    axes[0].set_title("input (intensity)")
    kept = labels == 0
    axes[1].scatter(azimuth[kept], elevation[kept], c=grey[kept], cmap="gray", s=0.3, linewidths=0)
    axes[1].scatter(azimuth[~kept], elevation[~kept], c="red", s=0.6, linewidths=0)
    axes[1].set_title(f"{title}: removed points in red")
    for ax in axes:
        for edge in band or ():   # the elevations the model judges (model/elevation_band.py)
            ax.axhline(edge, color="tab:blue", linestyle="--", linewidth=0.8)
        ax.set_ylabel("elevation (deg)")
        ax.invert_xaxis()
    axes[1].set_xlabel("azimuth (deg)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("scan", nargs="?", type=Path, default=DEFAULT_SCAN)
    parser.add_argument("--out", type=Path, default=Path("docs/results"))
    parser.add_argument("--model", type=Path)
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model)
    points, origin, intensity = read_e57_scan(args.scan)
    result = clean_points(points, bundle, origin, intensity=intensity)
    geometry_only = clean_points(points, bundle, origin)
    args.out.mkdir(parents=True, exist_ok=True)
    picture = args.out / f"{args.scan.stem}_removed.png"
    band = bundle.pipeline.elevation_band_deg
    draw(points - origin, result.labels, intensity, picture, bundle.name, band)
    summary = {"scan": args.scan.name, "points": len(points), "removed": result.removed,
               "removed_share": result.removed / len(points), "max_range_m": float(np.linalg.norm(points - origin, axis=1).max()),
               "model": bundle.name, "sha256": bundle.sha256, "threshold": result.threshold,
               "intensity_used": result.intensity_used, "removed_by_geometry_alone": geometry_only.removed,
               "elevation_band_deg": band, "outside_band_kept": result.outside_band,
               "seconds": result.seconds, "picture": str(picture)}
    (args.out / f"{args.scan.stem}_removed.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
