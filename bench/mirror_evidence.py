"""How often the mirror features' evidence exists: is there a real return where a ghost's
original should be?

    .venv/bin/python -m bench.mirror_evidence --kinds office,street --seeds 1000-1002

The refinement head's mirror features (model/refinement.py, `mirror_columns`) reflect a point
behind its pixel's first return in that return's plane and look for a sampled return there. A
ghost's real original should be found; a real point seen through glass should find air. This
regenerates the held-out test scans (deterministic, so they are data/test's) to know, per return,
its pulse and echo number, and reports for ghosts behind a surface and for real returns through
glass the share whose image has a return near it:
- `map`: as the head sees it: a sampled map return within 0.2 m of the image's range in the 27
  cells `mirror_columns` reads (3 x 3 pixels, the 3 layers bracketing the range);
- `3d`: any input point within 0.2 m of the image, in 3D (a KD-tree; the map's sampling aside);
- `best geometry` (ghosts only): the image taken in the plane the ghost was really reflected in,
  as near as the returns show it: through its own pulse's first echo (the reflector's surface
  return), with the normal of the 30 nearest first echoes of multi-echo pulses (the reflector's
  other surface returns); near = within 0.1 m + two angular steps of the scanner at the image's
  range (the spacing of the returns there).
The last one is an upper bound for any reflection-geometry feature built from the points.
`off plane`: for ghosts after their pulse's first echo, the median distance of that echo (on the
reflector) from the plane the head reflects in (its pixel's first return and normal).
"""
from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial import cKDTree

from bench.error_breakdown import seed_range
from model.checkpoint import load_bundle
from model.clean import set_cpu_threads
from model.prepare import prepare
from model.refinement import MirrorGeometry, mirror_columns, reflect_points
from model.synth import generate_scan
from model.unprojection import sorted_point_layers

NEAR_M = 0.2


def pulse_first_echoes(scan) -> np.ndarray:
    """Input index of every return's pulse's first echo."""
    first_echo = np.full(int(scan.pulse.max()) + 1, -1)
    firsts = np.flatnonzero(scan.echo == 0)
    first_echo[scan.pulse[firsts]] = firsts
    return first_echo[scan.pulse]


def best_geometry_share(scan, ghosts: np.ndarray, tree: cKDTree) -> float:
    """Share of `ghosts` (input indices, echo > 0) with a return near their best-geometry image."""
    pulses = int(scan.pulse.max()) + 1
    echoes = np.bincount(scan.pulse, minlength=pulses)
    surface_returns = np.flatnonzero((scan.echo == 0) & (echoes[scan.pulse] > 1))
    points = scan.points.astype(np.float64)
    on_reflector = points[pulse_first_echoes(scan)[ghosts]]
    _, neighbours = cKDTree(points[surface_returns]).query(on_reflector, k=30)
    patch = points[surface_returns][neighbours]
    centred = patch - patch.mean(axis=1, keepdims=True)
    normals = np.linalg.eigh(np.einsum("nki,nkj->nij", centred, centred))[1][:, :, 0]
    image = reflect_points(points[ghosts], on_reflector, normals)
    distance, _ = tree.query(image, k=1, distance_upper_bound=5.0)
    tolerance = 0.1 + 2.0 * np.radians(scan.scanner.step_deg) * np.linalg.norm(image, axis=1)
    return float(np.mean(distance < tolerance))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--kinds", default="office,street")
    parser.add_argument("--seeds", type=seed_range, default=seed_range("1000-1002"))
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle()
    print("| kind | seed | group | returns | map | 3d | best geometry | off plane (m) |")
    print("|---|---|---|---|---|---|---|---|")
    for kind in args.kinds.split(","):
        for seed in args.seeds:
            scan = generate_scan(kind, seed)
            points = scan.points.astype(np.float64)
            prepared = prepare(points, bundle.pipeline, bundle.network.config.path_levels)
            layer_map = prepared.layer_map
            layers = sorted_point_layers(layer_map)
            geometry = MirrorGeometry.of(prepared, 2)
            has_image, gap, *_ = mirror_columns(layer_map, layers, geometry)
            order = layer_map.order
            label, echo = scan.labels[order], scan.echo[order]
            sorted_points = points[order]
            tree = cKDTree(sorted_points)
            image = reflect_points(sorted_points, geometry.surface[layers.pixel], geometry.normals[layers.pixel])
            groups = {"ghosts behind a surface": (label == 1) & (has_image > 0),
                      "real returns through glass": (label == 0) & (echo > 0) & (has_image > 0)}
            for group, mask in groups.items():
                if not mask.any():
                    continue
                distance, _ = tree.query(image[mask], k=1, distance_upper_bound=1.0)
                # gap column: tanh(gap / 1 m), so < tanh(0.2) is a return within 0.2 m
                in_map = float(np.mean(gap[mask] < np.tanh(NEAR_M)))
                best = off_plane = "-"
                after_first = mask & (echo > 0)
                if group.startswith("ghosts") and after_first.any():
                    ghosts = order[after_first]
                    best = f"{best_geometry_share(scan, ghosts, cKDTree(points)):.2f}"
                    on_reflector = points[pulse_first_echoes(scan)[ghosts]]
                    pixel = layers.pixel[after_first]
                    offset = np.einsum("ij,ij->i", on_reflector - geometry.surface[pixel], geometry.normals[pixel])
                    off_plane = f"{float(np.median(np.abs(offset))):.2f}"
                print(f"| {kind} | {seed} | {group} | {int(mask.sum()):,} | {in_map:.2f} | "
                      f"{float(np.mean(distance < NEAR_M)):.2f} | {best} | {off_plane} |", flush=True)


if __name__ == "__main__":
    main()
