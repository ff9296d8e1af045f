"""Pulse physics: trace every pulse through diffuse, glass and mirror surfaces, vectorized over rays.

Each pulse starts as one ray from the scanner. A ray is traced to its first hit; what happens there
depends on the material (see `materials.py`):

- diffuse: a return at the path length so far, the ray ends;
- glass: with probability surface_return_prob a weak surface return; a transmitted ray that goes
  on in the same direction (energy x transmittance); a reflected ray r_bar = r - 2 (r . n) n that
  leaves the hit point (energy x Fresnel reflectance);
- mirror (silvered mirror, polished metal, water): optional weak surface return, reflected ray only.

Every return is recorded ALONG THE ORIGINAL RAY at the total path length (t_1 + s_2 + ... for a
reflected path): that is what the scanner, which cannot know the beam turned, reports. A return
whose path went through at least one specular reflection is virtual (label 1), every other real
(label 0). Second and later bounces are followed up to `max_bounces`; rays weaker than
`min_path_energy` or beyond `max_range` are dropped. All rays of one bounce generation are cast in
one `RaycastingScene.cast_rays` call: no Python loop over rays.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from model.synth.materials import Behaviour, MaterialArrays, schlick_reflectance
from model.synth.scanner import ScannerParams

# A new ray starts this far along its direction from the surface it leaves (metres), so that it
# does not hit that surface again.
SURFACE_OFFSET = 1e-3
# Generations of rays (hits) followed at most per pulse, transmissions included.
EXTRA_SEGMENTS = 5


@dataclass(frozen=True)
class Returns:
    """Raw returns before echo formation, one row per return (several per pulse possible).

    pulse: index of the pulse; range: path length, reported along the pulse's original direction;
    intensity: received intensity before noise; label: 1 virtual, 0 real; bounces: specular
    reflections on the path.
    """

    pulse: np.ndarray
    range: np.ndarray
    intensity: np.ndarray
    label: np.ndarray
    bounces: np.ndarray

    @classmethod
    def concatenate(cls, parts: list["Returns"]) -> "Returns":
        if not parts:
            return cls(np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0, np.uint8),
                       np.zeros(0, np.uint8))
        return cls(*(np.concatenate([getattr(p, name) for p in parts])
                     for name in ("pulse", "range", "intensity", "label", "bounces")))

    def __len__(self) -> int:
        return int(len(self.pulse))


@dataclass
class _Rays:
    pulse: np.ndarray       # (M,) int64
    origin: np.ndarray      # (M, 3) float64
    direction: np.ndarray   # (M, 3) float64, unit
    path: np.ndarray        # (M,) path length travelled so far
    energy: np.ndarray      # (M,) share of the pulse energy carried
    virtual: np.ndarray     # (M,) bool: reflected at least once
    bounces: np.ndarray     # (M,) int64

    def take(self, index: np.ndarray) -> "_Rays":
        return _Rays(*(getattr(self, name)[index] for name in _RAY_FIELDS))

    @classmethod
    def concatenate(cls, parts: list["_Rays"]) -> "_Rays":
        return cls(*(np.concatenate([getattr(p, name) for p in parts]) for name in _RAY_FIELDS))


_RAY_FIELDS = ("pulse", "origin", "direction", "path", "energy", "virtual", "bounces")


def reflect(direction: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Specular reflection r_bar = r - 2 (r . n) n, row-wise (n unit; its sign does not matter)."""
    return direction - 2.0 * np.sum(direction * normal, axis=1, keepdims=True) * normal


def range_falloff(distance: np.ndarray, reference: float) -> np.ndarray:
    """Received-power falloff with range, normalized to 1 at the scanner: 1 / (1 + (d / ref)^2)."""
    return 1.0 / (1.0 + (distance / reference) ** 2)


def cast(raycaster: o3d.t.geometry.RaycastingScene, origin: np.ndarray, direction: np.ndarray):
    """First hit of each ray: (t (M,) float64 with inf for a miss, triangle id (M,), unit normal (M, 3))."""
    rays = np.concatenate([origin, direction], axis=1).astype(np.float32)
    answer = raycaster.cast_rays(o3d.core.Tensor(rays))
    t = answer["t_hit"].numpy().astype(np.float64)
    triangle = answer["primitive_ids"].numpy().astype(np.int64)
    normal = answer["primitive_normals"].numpy().astype(np.float64)
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = normal / np.where(length > 0.0, length, 1.0)
    return t, triangle, normal


def trace_pulses(raycaster: o3d.t.geometry.RaycastingScene, material_index: np.ndarray,
                 materials: MaterialArrays, directions: np.ndarray, params: ScannerParams,
                 rng: np.random.Generator) -> Returns:
    """Trace all pulses (unit `directions` (P, 3) from the origin) and return every raw return."""
    count = len(directions)
    rays = _Rays(pulse=np.arange(count, dtype=np.int64), origin=np.zeros((count, 3)),
                 direction=np.asarray(directions, np.float64), path=np.zeros(count),
                 energy=np.ones(count), virtual=np.zeros(count, bool),
                 bounces=np.zeros(count, np.int64))
    returns: list[Returns] = []
    for _ in range(params.max_bounces + EXTRA_SEGMENTS):
        if len(rays.pulse) == 0:
            break
        t, triangle, normal = cast(raycaster, rays.origin + SURFACE_OFFSET * rays.direction,
                                   rays.direction)
        t = t + SURFACE_OFFSET
        hit = np.flatnonzero(np.isfinite(t) & (rays.path + t <= params.max_range))
        rays, t, triangle, normal = rays.take(hit), t[hit], triangle[hit], normal[hit]
        returns_here, rays = _interact(rays, t, triangle, normal, material_index, materials,
                                       params, rng)
        returns.extend(returns_here)
    return Returns.concatenate(returns)


def _interact(rays: _Rays, t, triangle, normal, material_index, materials: MaterialArrays,
              params: ScannerParams, rng: np.random.Generator) -> tuple[list[Returns], _Rays]:
    """What the hit surfaces do with the rays: returns recorded here, and the rays that go on."""
    material = material_index[triangle]
    behaviour = materials.behaviour[material]
    total = rays.path + t
    cos_incidence = np.clip(np.abs(np.sum(rays.direction * normal, axis=1)), 0.0, 1.0)
    falloff = range_falloff(total, params.intensity_ref_range)
    label = rays.virtual.astype(np.uint8)
    bounces = rays.bounces.astype(np.uint8)

    def record(mask: np.ndarray, albedo: np.ndarray) -> Returns:
        intensity = rays.energy[mask] * albedo[mask] * cos_incidence[mask] * falloff[mask]
        return Returns(rays.pulse[mask], total[mask], intensity, label[mask], bounces[mask])

    diffuse = behaviour == Behaviour.DIFFUSE
    specular = ~diffuse
    # One draw per hit, whatever its material, so the random stream does not depend on the mix.
    surface = specular & (rng.random(len(t)) < materials.surface_return_prob[material])
    returns = [record(diffuse, materials.albedo[material]),
               record(surface, materials.surface_albedo[material])]

    hit_point = rays.origin + t[:, None] * rays.direction
    r0 = materials.reflectance0[material]
    reflectance = schlick_reflectance(r0, cos_incidence)
    reflected_energy = rays.energy * reflectance
    reflects = specular & (rays.bounces < params.max_bounces) & (reflected_energy >= params.min_path_energy)
    transmitted_energy = (rays.energy * materials.transmittance[material]
                          * (1.0 - reflectance) / np.maximum(1.0 - r0, 1e-9))
    transmits = ((behaviour == Behaviour.GLASS) & (transmitted_energy >= params.min_path_energy))

    reflected = _Rays(pulse=rays.pulse[reflects], origin=hit_point[reflects],
                      direction=reflect(rays.direction[reflects], normal[reflects]),
                      path=total[reflects], energy=reflected_energy[reflects],
                      virtual=np.ones(int(reflects.sum()), bool), bounces=rays.bounces[reflects] + 1)
    transmitted = _Rays(pulse=rays.pulse[transmits], origin=hit_point[transmits],
                        direction=rays.direction[transmits], path=total[transmits],
                        energy=transmitted_energy[transmits], virtual=rays.virtual[transmits],
                        bounces=rays.bounces[transmits])
    return returns, _Rays.concatenate([transmitted, reflected])
