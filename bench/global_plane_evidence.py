"""Would whole-scan reflector planes make the mirror features' free-space evidence cleaner?

    .venv/bin/python -m bench.global_plane_evidence data/test/street_00100?.npy data/test/office_00100?.npy

The refinement head reflects a point that lies behind its pixel's first return in that return's
plane (model/refinement.py, version 2), and the street's first returns are often not on the glass
(poles, trees and cars in front: bench.mirror_evidence's `off plane`). Here the plane is instead
the nearest of up to PLANES planes found by RANSAC (Open3D segment_plane) among the first returns
of pixels with returns a metre or more apart, as the symmetry baseline finds them, whose inliers
lie within SUPPORT_M of where the point's ray crosses it. For points more than 0.5 m behind their
pixel's first return, real and virtual apart, the table gives the share whose image the scanner
saw through (free space of 0.5 m or more at the image's own pixel: then it is no ghost's original)
or found a return near (within 0.25 m), with each plane source, and how many the shipped model
removes. A cleaner source would give fewer ghosts with free space and more real points with it.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from model.checkpoint import load_bundle
from model.clean import set_cpu_threads
from model.inference import score_points, predict_cells
from model.refinement import MIRROR_MIN_DEPTH, MirrorGeometry, _image_values, mirror_columns
from model.training import SampleLoader
from model.unprojection import sorted_point_layers

PLANES = 12
RANSAC_POINTS = 60000      # candidates RANSAC draws from (a random subset beyond that)
SUPPORT_M = 0.5
FREE = np.tanh(0.5 / 2.0)      # _image_values squashes free space at 2 m
NEAR = np.tanh(0.25 / 0.25)    # and the gap to the nearest return at 0.25 m


def scan_planes(points: np.ndarray, layer_map, rng: np.random.Generator) -> list[tuple[np.ndarray, float, cKDTree]]:
    """(unit normal, offset, KD-tree of inliers) of each plane RANSAC finds among the first returns
    of pixels whose returns span a metre or more."""
    import open3d as o3d

    pixel = layer_map.sorted_pixel
    first = np.ones(pixel.size, bool)
    first[1:] = pixel[1:] != pixel[:-1]
    span = (layer_map.t_max - layer_map.t_min).reshape(-1)[pixel]
    candidates = points[first & (span >= 1.0)].astype(np.float64)
    if len(candidates) > RANSAC_POINTS:
        candidates = candidates[rng.choice(len(candidates), RANSAC_POINTS, replace=False)]
    planes = []
    o3d.utility.random.seed(0)
    for _ in range(PLANES):
        if len(candidates) < 200:
            break
        plane, inliers = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(candidates)).segment_plane(0.05, 3, 300)
        if len(inliers) < 150:
            break
        normal, scale = np.asarray(plane[:3]), np.linalg.norm(plane[:3])
        planes.append((normal / scale, plane[3] / scale, cKDTree(candidates[inliers])))
        candidates = np.delete(candidates, inliers, axis=0)
    return planes


def global_plane_images(points: np.ndarray, planes) -> tuple[np.ndarray, np.ndarray]:
    """Per point, whether a supported plane crosses its ray before it, and its image in the
    nearest such plane (rows without one: the point itself)."""
    nearest = np.full(len(points), np.inf)
    chosen = np.full(len(points), -1)
    ranges = np.linalg.norm(points, axis=1)
    for k, (normal, offset, inliers) in enumerate(planes):
        along = points @ normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -offset / along
        ahead = np.flatnonzero((t > 0) & (t < 1 - MIRROR_MIN_DEPTH / ranges) & (t < nearest))
        if ahead.size:
            gap, _ = inliers.query(points[ahead] * t[ahead, None], distance_upper_bound=SUPPORT_M)
            supported = ahead[np.isfinite(gap)]
            nearest[supported], chosen[supported] = t[supported], k
    images = points.copy()
    has = chosen >= 0
    if has.any():
        normals = np.stack([planes[k][0] for k in chosen[has]])
        offsets = np.array([planes[k][1] for k in chosen[has]])
        side = np.einsum("ij,ij->i", points[has], normals) + offsets
        images[has] = points[has] - 2 * side[:, None] * normals
    return has, images


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("scans", type=Path, nargs="+")
    parser.add_argument("--model", type=Path, default=Path("model/weights/default.pt"))
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model).eval()
    loader = SampleLoader(bundle.pipeline, bundle.network.config.path_levels, None)
    counts: dict[tuple[str, str, str], list[int]] = {}
    for path in args.scans:
        sample = loader.load(path)
        prepared, layer_map = sample.prepared, sample.prepared.layer_map
        prob, cell_feats = predict_cells(bundle, prepared)
        removed = (score_points(bundle, prepared, prob, cell_feats) >= bundle.pipeline.threshold)[layer_map.order]
        labels = sample.labels[layer_map.order]
        layers = sorted_point_layers(layer_map, np.arange(labels.size))
        behind = np.flatnonzero(layers.range - layer_map.t_min.reshape(-1)[layers.pixel] > MIRROR_MIN_DEPTH)
        geometry = MirrorGeometry.of(prepared, 2)
        pixel_columns = np.stack(mirror_columns(layer_map, layers, geometry), axis=1)[behind]
        points = prepared.points[behind].astype(np.float64)
        has, images = global_plane_images(points, scan_planes(prepared.points, layer_map, np.random.default_rng(0)))
        global_columns = np.zeros_like(pixel_columns)
        if has.any():
            global_columns[has] = np.stack(_image_values(layer_map, geometry, images[has]), axis=1)
        for source, columns in (("pixel's first return", pixel_columns), ("scan's RANSAC planes", global_columns)):
            for group, members in (("real", labels[behind] == 0), ("virtual", labels[behind] == 1)):
                for evidence, where in (("with a plane", columns[:, 0] > 0),
                                        ("image seen through", (columns[:, 0] > 0) & (columns[:, 4] >= FREE)),
                                        ("return near image", (columns[:, 0] > 0) & (np.abs(columns[:, 2]) < NEAR))):
                    tally = counts.setdefault((source, group, evidence), [0, 0, 0])
                    tally[0] += int(members.sum())
                    tally[1] += int((members & where).sum())
                    tally[2] += int((members & where & removed[behind]).sum())
        print(path.name, flush=True)
    print(f"{'plane source':<24}{'points behind':<20}{'evidence':<22}{'share':>8}{'of them removed':>17}")
    for (source, group, evidence), (total, share, gone) in counts.items():
        print(f"{source:<24}{group + f' ({total:,})':<20}{evidence:<22}{share / max(total, 1):>8.3f}"
              f"{gone / max(share, 1):>17.3f}")


if __name__ == "__main__":
    main()
