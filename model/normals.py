"""Surface normals of the first surface each ray hits (layer 1 of the map), oriented to the sensor.

The reflected ray of Eq. 4 leaves the first surface hit, so the normals are taken there: for every
pixel, the return at t_min. That is the return layer 1 (d_1 = 5 m) samples except where a pixel has
two returns nearer than about 7.5 m; the first return is the physically right start of the path.

Two estimators, as in the paper's Table 2b:
- "pca": Open3D's PCA over the K nearest 3D neighbours (the paper's choice);
- "gradient": the cross product of range-image gradients (milliseconds, no neighbour search).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from model.projection import LayerMap

NORMAL_METHODS = ("pca", "gradient")


@dataclass(frozen=True)
class FirstSurface:
    """Per pixel: the first return's 3D point (sensor frame) and whether the pixel has one."""

    points: np.ndarray  # (H, W, 3) float64, 0 where invalid
    valid: np.ndarray   # (H, W) bool


def first_surface(layer_map: LayerMap, points: np.ndarray) -> FirstSurface:
    """The nearest return of every pixel, looked up through the map's sorted order."""
    h, w = layer_map.height, layer_map.width
    order = layer_map.order
    pixel = layer_map.sorted_pixel
    first = np.ones(order.size, dtype=bool)
    first[1:] = pixel[1:] != pixel[:-1]
    image = np.zeros((h * w, 3), dtype=np.float64)
    valid = np.zeros(h * w, dtype=bool)
    image[pixel[first]] = points[order[first]]
    valid[pixel[first]] = True
    return FirstSurface(points=image.reshape(h, w, 3), valid=valid.reshape(h, w))


def _orient_to_sensor(normals: np.ndarray, surface_points: np.ndarray) -> np.ndarray:
    """Flip normals so they face the scanner at the origin (n . p <= 0)."""
    facing_away = np.einsum("...i,...i->...", normals, surface_points) > 0
    normals[facing_away] *= -1.0
    return normals


def _unit(vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit rows of an (N, 3) array, and which rows had a usable length."""
    norm = np.linalg.norm(vectors, axis=1)
    ok = norm > 1e-12
    out = np.zeros_like(vectors)
    out[ok] = vectors[ok] / norm[ok][:, None]
    return out, ok


def gradient_normals(surface: FirstSurface, max_jump: float = 0.15) -> np.ndarray:
    """Normals from the cross product of image-space tangents of the first-return surface.

    Tangents are central differences, falling back to one-sided ones where a neighbour is missing or
    lies across a depth edge (relative range jump above `max_jump`): a tangent across an edge joins
    two different surfaces. Azimuth wraps around (column 0 and W-1 are neighbours). Pixels with no
    usable tangent get the normal facing straight back along the ray.
    """
    pts, valid = surface.points, surface.valid
    rng = np.linalg.norm(pts, axis=-1)

    def tangent(axis: int) -> np.ndarray:
        def shifted(step: int):
            if axis == 1:  # azimuth: circular
                return np.roll(pts, -step, axis=1), np.roll(valid, -step, axis=1), np.roll(rng, -step, axis=1)
            p = np.zeros_like(pts)
            ok = np.zeros_like(valid)
            r = np.zeros_like(rng)
            if step > 0:
                p[:-step], ok[:-step], r[:-step] = pts[step:], valid[step:], rng[step:]
            else:
                p[-step:], ok[-step:], r[-step:] = pts[:step], valid[:step], rng[:step]
            return p, ok, r

        (p_next, ok_next, r_next), (p_prev, ok_prev, r_prev) = shifted(1), shifted(-1)
        near = lambda r_other: np.abs(r_other - rng) <= max_jump * np.maximum(rng, 1e-6)  # noqa: E731
        ok_next &= valid & near(r_next)
        ok_prev &= valid & near(r_prev)
        t = np.zeros_like(pts)
        both = ok_next & ok_prev
        t[both] = p_next[both] - p_prev[both]
        only_next = ok_next & ~ok_prev
        t[only_next] = p_next[only_next] - pts[only_next]
        only_prev = ok_prev & ~ok_next
        t[only_prev] = pts[only_prev] - p_prev[only_prev]
        return t

    normals = np.cross(tangent(1), tangent(0))
    flat = normals.reshape(-1, 3)
    unit, ok = _unit(flat)
    ray, _ = _unit(pts.reshape(-1, 3))
    unit[~ok] = -ray[~ok]
    unit[~valid.reshape(-1)] = 0.0
    return _orient_to_sensor(unit, pts.reshape(-1, 3)).reshape(pts.shape)


def pca_normals(surface: FirstSurface, neighbours: int = 16) -> np.ndarray:
    """Open3D PCA normals over the K nearest first-return points, oriented toward the sensor."""
    import open3d as o3d  # imported here: the gradient path and the tests of geometry need no Open3D

    pts, valid = surface.points, surface.valid
    flat_valid = valid.reshape(-1)
    chosen = pts.reshape(-1, 3)[flat_valid]
    normals = np.zeros((flat_valid.size, 3), dtype=np.float64)
    if chosen.shape[0] >= 3:
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(chosen))
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=min(neighbours, chosen.shape[0])))
        estimated = np.asarray(cloud.normals)
        normals[flat_valid] = _orient_to_sensor(estimated.copy(), chosen)
    return normals.reshape(pts.shape)


def estimate_normals(surface: FirstSurface, method: str = "pca") -> np.ndarray:
    """(H, W, 3) unit normals of the first-return surface (zero where a pixel has no return)."""
    if method == "pca":
        return pca_normals(surface)
    if method == "gradient":
        return gradient_normals(surface)
    raise ValueError(f"unknown normal method {method!r}; choose one of {NORMAL_METHODS}")


def perturb_normals(normals: np.ndarray, max_noise_deg: float, outlier_share: float,
                    rng: np.random.Generator) -> np.ndarray:
    """The paper's robustness study: tilt each normal by an angle uniform in [0, max_noise_deg]
    about a random perpendicular axis, and a share of them by 30-50 degrees (outliers)."""
    flat = normals.reshape(-1, 3).copy()
    present = np.linalg.norm(flat, axis=1) > 0
    angle = np.radians(rng.uniform(0.0, max_noise_deg, flat.shape[0]))
    outlier = rng.random(flat.shape[0]) < outlier_share
    angle[outlier] = np.radians(rng.uniform(30.0, 50.0, int(outlier.sum())))
    helper = rng.normal(size=flat.shape)
    axis = np.cross(flat, helper)
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    # Rodrigues' rotation about an axis perpendicular to n: n cos(a) + (axis x n) sin(a).
    tilted = flat * np.cos(angle)[:, None] + np.cross(axis, flat) * np.sin(angle)[:, None]
    flat[present] = tilted[present]
    return flat.reshape(normals.shape)
