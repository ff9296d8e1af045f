"""A synthetic scene: one triangle mesh whose every triangle carries a material, and its builder."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import open3d as o3d

from model.synth.materials import DIFFUSE_STAND_IN, Material, MaterialArrays, standard_palette
from model.synth.primitives import Mesh, rotate_z


@dataclass(frozen=True)
class Scene:
    """Triangles in the scanner frame (scanner at the origin), each tagged with a material index.

    vertices (V, 3) float32, triangles (T, 3) uint32, material_index (T,) int32 into `materials`.
    """

    kind: str
    vertices: np.ndarray
    triangles: np.ndarray
    material_index: np.ndarray
    materials: tuple[Material, ...]

    @property
    def triangle_count(self) -> int:
        return int(len(self.triangles))

    def material_arrays(self) -> MaterialArrays:
        return MaterialArrays.from_materials(self.materials)

    def has_reflectors(self) -> bool:
        used = np.unique(self.material_index)
        return any(self.materials[i].is_reflector for i in used)

    def raycaster(self) -> o3d.t.geometry.RaycastingScene:
        """An Open3D ray-casting scene holding the mesh as one geometry (primitive id = triangle)."""
        raycaster = o3d.t.geometry.RaycastingScene()
        raycaster.add_triangles(o3d.core.Tensor(np.ascontiguousarray(self.vertices, np.float32)),
                                o3d.core.Tensor(np.ascontiguousarray(self.triangles, np.uint32)))
        return raycaster

    def to_open3d(self) -> o3d.t.geometry.TriangleMesh:
        """The mesh as an Open3D tensor mesh, material index in triangle attribute 'material'."""
        mesh = o3d.t.geometry.TriangleMesh()
        mesh.vertex.positions = o3d.core.Tensor(np.ascontiguousarray(self.vertices, np.float32))
        mesh.triangle.indices = o3d.core.Tensor(np.ascontiguousarray(self.triangles, np.int32))
        mesh.triangle["material"] = o3d.core.Tensor(self.material_index.astype(np.int32)[:, None])
        return mesh

    def rotated(self, yaw: float) -> "Scene":
        """The scene turned by `yaw` radians about the scanner's vertical axis."""
        vertices = rotate_z(self.vertices.astype(np.float64), yaw).astype(np.float32)
        return replace(self, vertices=vertices)

    def without_reflectors(self, palette: dict[str, Material] | None = None) -> "Scene":
        """Every reflective material swapped for its diffuse stand-in (glass -> blind, ...)."""
        palette = palette or standard_palette()
        materials = tuple(palette[DIFFUSE_STAND_IN[m.name]] if m.is_reflector
                          else m for m in self.materials)
        return replace(self, materials=materials)


def combine(a: Scene, b: Scene) -> Scene:
    """Two scenes as one (b's materials re-indexed into a's table); kind is a's."""
    materials = list(a.materials)
    remap = []
    for material in b.materials:
        if material not in materials:
            materials.append(material)
        remap.append(materials.index(material))
    return replace(a, vertices=np.concatenate([a.vertices, b.vertices]),
                   triangles=np.concatenate([a.triangles, b.triangles + np.uint32(len(a.vertices))]),
                   material_index=np.concatenate(
                       [a.material_index, np.asarray(remap, np.int32)[b.material_index]]),
                   materials=tuple(materials))


@dataclass
class SceneBuilder:
    """Collects primitives with their material names and builds a `Scene`."""

    kind: str
    palette: dict[str, Material] = field(default_factory=standard_palette)
    _vertices: list = field(default_factory=list)
    _triangles: list = field(default_factory=list)
    _materials: list = field(default_factory=list)
    _vertex_count: int = 0
    _names: dict = field(default_factory=dict)

    def add(self, mesh: Mesh, material: str) -> "SceneBuilder":
        if material not in self.palette:
            raise KeyError(f"unknown material {material!r}; known: {sorted(self.palette)}")
        vertices, triangles = mesh
        if len(triangles) == 0:
            return self
        index = self._names.setdefault(material, len(self._names))
        self._vertices.append(np.asarray(vertices, np.float64))
        self._triangles.append(np.asarray(triangles, np.int64) + self._vertex_count)
        self._materials.append(np.full(len(triangles), index, np.int32))
        self._vertex_count += len(vertices)
        return self

    def add_all(self, meshes: list[Mesh], material: str) -> "SceneBuilder":
        for mesh in meshes:
            self.add(mesh, material)
        return self

    def build(self) -> Scene:
        if not self._triangles:
            raise ValueError(f"scene {self.kind!r} has no geometry")
        materials = tuple(self.palette[name] for name in sorted(self._names, key=self._names.get))
        return Scene(kind=self.kind,
                     vertices=np.concatenate(self._vertices).astype(np.float32),
                     triangles=np.concatenate(self._triangles).astype(np.uint32),
                     material_index=np.concatenate(self._materials),
                     materials=materials)
