"""A classical multi-stage detector in the spirit of Yun and Sim (PAMI 2019); needs no weights.

1. Rays with several returns far apart mark where the beam met a reflector: their first returns
   are candidate glass/mirror points.
2. RANSAC finds planes among those candidates (Open3D segment_plane, repeatedly).
3. Every later return whose ray crossed a plane, near that plane's inliers, is mirrored across it;
   it is virtual when a real surface point lies within `match_distance` of the mirrored position.
It relies on the symmetry heuristic the paper sets out to replace; it is our baseline and the
fallback when no model is installed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from model.projection import layerwise_nearest_map


@dataclass
class SymmetryConfig:
    grid_height: int = 512
    grid_width: int = 1024
    min_gap: float = 1.0          # metres between first and last return for a multi-return ray
    max_planes: int = 8
    plane_distance: float = 0.05  # RANSAC inlier distance
    min_inliers: int = 200
    support_radius: float = 0.3   # a crossing counts only this close to a plane's inliers
    match_distance: float = 0.15  # a mirrored return is virtual if a real point lies this close
    seed: int = 0                 # RANSAC's sampling: the same scan gives the same scores


def symmetry_scores(points: np.ndarray, config: SymmetryConfig = SymmetryConfig()) -> np.ndarray:
    """1.0 for points judged virtual, 0.0 otherwise, in input order (sensor at the origin)."""
    import open3d as o3d

    points = np.asarray(points, dtype=np.float64)
    scores = np.zeros(len(points), dtype=np.float32)
    layer_map = layerwise_nearest_map(points, config.grid_height, config.grid_width)
    order = layer_map.order
    pixel = layer_map.sorted_pixel
    first = np.ones(order.size, dtype=bool)
    first[1:] = pixel[1:] != pixel[:-1]
    span = (layer_map.t_max - layer_map.t_min).reshape(-1)
    multi_pixel = span[pixel] >= config.min_gap
    candidates = order[first & multi_pixel]
    later = order[~first & multi_pixel]
    if candidates.size < config.min_inliers or later.size == 0:
        return scores

    first_returns = order[first]
    real_tree = cKDTree(points[first_returns])
    remaining = points[candidates]
    o3d.utility.random.seed(config.seed)   # unseeded, two runs on one scan differed by 0.01 pooled F1
    for _ in range(config.max_planes):
        if len(remaining) < config.min_inliers:
            break
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(remaining))
        plane, inliers = cloud.segment_plane(config.plane_distance, 3, 200)
        if len(inliers) < config.min_inliers:
            break
        normal, offset = np.asarray(plane[:3]), float(plane[3])
        scale = np.linalg.norm(normal)
        normal, offset = normal / scale, offset / scale
        inlier_tree = cKDTree(remaining[inliers])
        _mirror_and_match(points, later, normal, offset, inlier_tree, real_tree, config, scores)
        remaining = np.delete(remaining, inliers, axis=0)
    return scores


def _mirror_and_match(points, later, normal, offset, inlier_tree, real_tree, config, scores) -> None:
    p = points[later]
    side = p @ normal + offset          # signed distance of each later return
    origin_side = offset                # the sensor at the origin
    behind = np.sign(side) != np.sign(origin_side)
    if not behind.any():
        return
    p, idx, side = p[behind], later[behind], side[behind]
    # Where the ray from the origin to p crosses the plane: t with (t p) . n + offset = 0.
    t = -offset / (p @ normal)
    crossing = p * t[:, None]
    near, _ = inlier_tree.query(crossing, distance_upper_bound=config.support_radius)
    supported = np.isfinite(near)
    mirrored = p[supported] - 2.0 * side[supported, None] * normal
    distance, _ = real_tree.query(mirrored, distance_upper_bound=config.match_distance)
    scores[idx[supported][np.isfinite(distance)]] = 1.0
