"""Open3D's statistical and radius outlier removal: what users reach for today. A point the filter
removes counts as "virtual" in the evaluation."""
from __future__ import annotations

import numpy as np


def _removed(points: np.ndarray, keep_index) -> np.ndarray:
    scores = np.ones(len(points), dtype=np.float32)
    scores[np.asarray(keep_index, dtype=np.int64)] = 0.0
    return scores


def statistical_scores(points: np.ndarray, neighbours: int = 20, std_ratio: float = 2.0) -> np.ndarray:
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    _, keep = cloud.remove_statistical_outlier(nb_neighbors=neighbours, std_ratio=std_ratio)
    return _removed(points, keep)


def radius_scores(points: np.ndarray, min_points: int = 8, radius: float = 0.25) -> np.ndarray:
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    _, keep = cloud.remove_radius_outlier(nb_points=min_points, radius=radius)
    return _removed(points, keep)
