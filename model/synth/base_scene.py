"""The paper's own procedure on a user's scene: a base mesh (or point cloud) with random planar
reflectors inserted in view of the scanner.

`load_base` reads a PLY once (or any scan file `vpr clean` reads: E57, LAS/LAZ, PTX, PCD, PTS, XYZ,
NPY, as a point cloud): a triangle mesh is used as is; a point cloud is turned into tiny square
splats (two triangles per point, sized from the local point spacing, oriented by the file's
normals or else facing the scanner). `from_base(base, rng)` then inserts 1-4 random rectangles of
glass, tinted glass, mirror or polished metal (or a horizontal water sheet) where the scanner sees
them (`reflector_placement`), and returns the `Scene`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from model.errors import ScanInputError
from model.synth.materials import Material
from model.synth.reflector_placement import insert_reflectors
from model.synth.scene import Scene, SceneBuilder

SCANNER_HEIGHT = 1.6          # metres above the guessed ground when the origin is chosen for the user
MAX_SPLAT_POINTS = 3_000_000  # larger clouds are voxel-downsampled first


@dataclass(frozen=True)
class BaseGeometry:
    """A user's scene in the scanner frame (scanner at the origin): vertices (V, 3), triangles (T, 3)."""

    vertices: np.ndarray
    triangles: np.ndarray
    source: str
    from_points: bool
    origin: tuple[float, float, float]   # where the scanner stands, in the file's coordinates


def load_base(path: str | Path, origin=None) -> BaseGeometry:
    """Read a triangle-mesh or point-cloud PLY, or any scan file as a point cloud, and move it into
    the scanner frame.

    origin: the scanner position in the file's coordinates. By default, for a scan file of one
    station, where its sensor stood; else the file's own origin when it lies inside the scene's
    horizontal extent (a scan in its sensor frame), else the horizontal centre of the scene,
    SCANNER_HEIGHT above the ground found there.
    """
    path = Path(path)
    if not path.is_file():
        raise ScanInputError(f"base scene {str(path)!r} does not exist or is not a file; "
                             "give a triangle-mesh or point-cloud .ply, or a scan file")
    if path.suffix.lower() == ".ply":
        mesh, points, normals = _read_ply(path)
    else:
        mesh, normals = None, None
        points, sensor = _read_scan_points(path)
        origin = sensor if origin is None else origin
    if mesh is None:
        points, normals = _thin(points, normals)
    coordinates = points if mesh is None else mesh[0]
    if not np.all(np.isfinite(coordinates)):
        raise ScanInputError(f"base scene {path.name!r} has non-finite coordinates")
    origin = np.asarray(_default_origin(coordinates) if origin is None else origin, np.float64)
    if mesh is None:
        vertices, triangles = splat_points(points - origin, normals)
    else:
        vertices, triangles = mesh[0] - origin, mesh[1]
    return BaseGeometry(vertices=vertices, triangles=triangles, source=path.name,
                        from_points=mesh is None, origin=tuple(float(c) for c in origin))


def _read_ply(path: Path):
    """((vertices, triangles) or None, points, normals) of a mesh or point-cloud PLY."""
    mesh = o3d.io.read_triangle_mesh(str(path)) if _ply_face_count(path) > 0 else None
    if mesh is not None and len(mesh.triangles) > 0:
        return (np.asarray(mesh.vertices, np.float64), np.asarray(mesh.triangles, np.int64)), None, None
    cloud = o3d.io.read_point_cloud(str(path))
    if len(cloud.points) == 0:
        raise ScanInputError(f"base scene {path.name!r} holds neither triangles nor points "
                             "(unreadable or empty PLY); give a mesh or point-cloud .ply")
    normals = np.asarray(cloud.normals, np.float64) if cloud.has_normals() else None
    return None, np.asarray(cloud.points, np.float64), normals


def _read_scan_points(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """The points every station of a scan file holds (E57, LAS/LAZ, PTX, ...; the readers' own
    errors name what is wrong with the file), and the sensor's position if there is one station."""
    from model.scan_io.formats import read_scan, seen_index

    scan = read_scan(path)
    stations = scan.station_list()
    sensor = np.asarray(stations[0].translation, np.float64) if len(stations) == 1 else None
    return np.asarray(scan.points[seen_index(scan)], np.float64), sensor


def _thin(points: np.ndarray, normals: np.ndarray | None):
    """Clouds above MAX_SPLAT_POINTS are voxel-downsampled: every point becomes two triangles."""
    if len(points) <= MAX_SPLAT_POINTS:
        return points, normals
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if normals is not None:
        cloud.normals = o3d.utility.Vector3dVector(normals)
    extent = cloud.get_max_bound() - cloud.get_min_bound()
    voxel = float(np.sqrt(np.prod(np.sort(extent)[1:]) / MAX_SPLAT_POINTS)) or 0.01
    cloud = cloud.voxel_down_sample(voxel)
    return np.asarray(cloud.points, np.float64), (np.asarray(cloud.normals, np.float64) if normals is not None else None)


def splat_points(points: np.ndarray, normals: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Each point as a small square (two triangles) of side 2x its 3rd-nearest-neighbour distance.

    The square is perpendicular to the point's normal, or, without normals, to its line of sight
    from the origin (the scanner).
    """
    count = len(points)
    if count >= 4:
        distance, _ = cKDTree(points).query(points, k=4, workers=-1)
        size = np.clip(2.0 * distance[:, 3], 0.005, 0.5)
    else:
        size = np.full(count, 0.05)
    if normals is None or len(normals) != count:
        normals = -points
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(length > 1e-12, normals / np.maximum(length, 1e-12), [0.0, 0.0, 1.0])
    helper = np.where(np.abs(normals[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(normals, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(normals, u)
    half = (size / 2.0)[:, None]
    corners = np.stack([points - half * u - half * v, points + half * u - half * v,
                        points + half * u + half * v, points - half * u + half * v], axis=1)
    first = 4 * np.arange(count)[:, None]
    triangles = np.concatenate([first + [0, 1, 2], first + [0, 2, 3]])
    return corners.reshape(-1, 3), triangles


def from_base(base: BaseGeometry | str | Path, rng: np.random.Generator,
              palette: dict[str, Material] | None = None, reflectors: tuple[int, int] = (1, 4)) -> Scene:
    """The base scene with reflectors (count uniform in `reflectors`) inserted in view of the scanner."""
    if not isinstance(base, BaseGeometry):
        base = load_base(base)
    builder = SceneBuilder("from_base", palette) if palette else SceneBuilder("from_base")
    builder.add((base.vertices, base.triangles), "base")
    return insert_reflectors(builder.build(), rng, palette, reflectors)


def _default_origin(coordinates: np.ndarray) -> np.ndarray:
    low, high = coordinates.min(axis=0), coordinates.max(axis=0)
    if np.all(low[:2] <= 0.0) and np.all(high[:2] >= 0.0):
        return np.zeros(3)
    center = (low + high) / 2.0
    near = np.hypot(coordinates[:, 0] - center[0], coordinates[:, 1] - center[1]) < 5.0
    ground = np.percentile(coordinates[near, 2], 5) if near.any() else low[2]
    return np.array([center[0], center[1], ground + SCANNER_HEIGHT])


def _ply_face_count(path: Path) -> int:
    """The number of faces a PLY header declares (0 for a point cloud); checks it is a PLY."""
    with open(path, "rb") as handle:
        head = handle.read(65536)
    if not head.startswith(b"ply"):
        raise ScanInputError(f"base scene {path.name!r} is not a PLY file (no 'ply' header); "
                             "give a triangle-mesh or point-cloud .ply")
    end = head.find(b"end_header")
    if end < 0:
        raise ScanInputError(f"base scene {path.name!r} has no complete PLY header")
    for line in head[:end].decode("ascii", errors="replace").splitlines():
        words = line.split()
        if len(words) == 3 and words[0] == "element" and words[1] == "face":
            return int(words[2]) if words[2].isdigit() else 0
    return 0
