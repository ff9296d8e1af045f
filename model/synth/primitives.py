"""Triangle-mesh primitives as NumPy arrays: rectangles, boxes, cylinders, spheres.

Each function returns (vertices (V, 3) float64, triangles (T, 3) int64). Pure functions, no Open3D:
the scene builder (`scene.py`) gathers them into one Open3D mesh.
"""
from __future__ import annotations

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray]


def rectangle(corner, edge_u, edge_v) -> Mesh:
    """The planar rectangle corner + a * edge_u + b * edge_v, a, b in [0, 1] (two triangles)."""
    corner, edge_u, edge_v = (np.asarray(x, dtype=np.float64) for x in (corner, edge_u, edge_v))
    vertices = np.stack([corner, corner + edge_u, corner + edge_u + edge_v, corner + edge_v])
    return vertices, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)


def vertical_rectangle(start_xy, end_xy, z_low: float, z_high: float) -> Mesh:
    """A vertical rectangle standing on the segment start_xy -> end_xy between two heights."""
    start = np.array([start_xy[0], start_xy[1], z_low], dtype=np.float64)
    edge_u = np.array([end_xy[0] - start_xy[0], end_xy[1] - start_xy[1], 0.0])
    return rectangle(start, edge_u, [0.0, 0.0, z_high - z_low])


def horizontal_rectangle(x_low: float, x_high: float, y_low: float, y_high: float, z: float) -> Mesh:
    return rectangle([x_low, y_low, z], [x_high - x_low, 0.0, 0.0], [0.0, y_high - y_low, 0.0])


_BOX_CORNERS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                         [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.float64)
_BOX_TRIANGLES = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                           [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]],
                          dtype=np.int64)


def box(minimum, maximum) -> Mesh:
    """An axis-aligned closed box (12 triangles)."""
    minimum, maximum = np.asarray(minimum, np.float64), np.asarray(maximum, np.float64)
    return minimum + _BOX_CORNERS * (maximum - minimum), _BOX_TRIANGLES.copy()


def oriented_box(center, size, yaw: float = 0.0) -> Mesh:
    """A box of `size` (x, y, z extents) centred at `center`, turned by `yaw` radians about z."""
    size = np.asarray(size, np.float64)
    vertices, triangles = box(-size / 2.0, size / 2.0)
    return rotate_z(vertices, yaw) + np.asarray(center, np.float64), triangles


def cylinder(base_center, axis, radius: float, segments: int = 12, caps: bool = True) -> Mesh:
    """A closed (or open) cylinder from base_center along `axis` (its length is the height)."""
    base_center, axis = np.asarray(base_center, np.float64), np.asarray(axis, np.float64)
    u, v = _orthonormal_pair(axis)
    angles = 2.0 * np.pi * np.arange(segments) / segments
    ring = radius * (np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * v)
    vertices = [base_center + ring, base_center + axis + ring]
    i = np.arange(segments)
    j = (i + 1) % segments
    triangles = [np.stack([i, j, segments + j], 1), np.stack([i, segments + j, segments + i], 1)]
    if caps:
        vertices.append(np.stack([base_center, base_center + axis]))
        bottom, top = 2 * segments, 2 * segments + 1
        triangles.append(np.stack([np.full(segments, bottom), j, i], 1))
        triangles.append(np.stack([np.full(segments, top), segments + i, segments + j], 1))
    return np.concatenate(vertices), np.concatenate(triangles).astype(np.int64)


def sphere(center, radius, rings: int = 6, segments: int = 10) -> Mesh:
    """A UV sphere; `radius` may be a 3-vector for an ellipsoid (tree crowns)."""
    center = np.asarray(center, np.float64)
    radius = np.broadcast_to(np.asarray(radius, np.float64), (3,))
    polar = np.pi * np.arange(1, rings) / rings
    azimuth = 2.0 * np.pi * np.arange(segments) / segments
    polar, azimuth = np.meshgrid(polar, azimuth, indexing="ij")
    body = np.stack([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)],
                    axis=-1).reshape(-1, 3)
    vertices = np.concatenate([[[0.0, 0.0, 1.0]], body, [[0.0, 0.0, -1.0]]]) * radius + center
    top, bottom = 0, len(vertices) - 1
    triangles = []
    j = np.arange(segments)
    k = (j + 1) % segments
    triangles.append(np.stack([np.full(segments, top), 1 + j, 1 + k], 1))
    for ring in range(rings - 2):
        a, b = 1 + ring * segments + j, 1 + ring * segments + k
        c, d = a + segments, b + segments
        triangles.append(np.stack([a, c, d], 1))
        triangles.append(np.stack([a, d, b], 1))
    last = 1 + (rings - 2) * segments
    triangles.append(np.stack([np.full(segments, bottom), last + k, last + j], 1))
    return vertices, np.concatenate(triangles).astype(np.int64)


def rotate_z(vertices: np.ndarray, angle: float, about=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Vertices turned by `angle` radians about the vertical axis through `about`."""
    about = np.asarray(about, np.float64)
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return (vertices - about) @ rotation.T + about


def merge(meshes: list[Mesh]) -> Mesh:
    """Concatenate meshes into one (triangle indices shifted)."""
    if not meshes:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    offsets = np.cumsum([0] + [len(v) for v, _ in meshes[:-1]])
    vertices = np.concatenate([v for v, _ in meshes])
    triangles = np.concatenate([t + o for (_, t), o in zip(meshes, offsets)])
    return vertices, triangles


def _orthonormal_pair(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(w, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(w, u)
