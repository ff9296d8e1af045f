"""Surface materials of the synthetic scenes and how each one treats a laser pulse.

A material is one of four behaviours (`Behaviour`):

- DIFFUSE: the pulse is scattered back; one real return, the pulse ends there.
- GLASS: a weak surface return with some probability, a transmitted ray that goes on (attenuated),
  and a specular reflected ray.
- MIRROR: specular reflection only, no transmission (a silvered mirror, polished metal, water).

Reflectance follows Schlick's approximation of Fresnel, R(cos) = R0 + (1 - R0)(1 - cos)^5, so glass
and water reflect little at normal incidence and a lot at grazing angles, while a silvered mirror
(R0 about 0.9) reflects strongly at every angle.

`standard_palette()` is the fixed table; `random_palette(rng)` jitters albedos and reflectances per
scene so that a model does not learn one intensity per material.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, replace

import numpy as np


class Behaviour(enum.IntEnum):
    DIFFUSE = 0
    GLASS = 1
    MIRROR = 2


@dataclass(frozen=True)
class Material:
    """How one surface answers a pulse.

    albedo: diffuse reflectivity at the laser wavelength (DIFFUSE only), 0..1.
    reflectance0: Fresnel reflectance at normal incidence (GLASS, MIRROR).
    transmittance: share of the energy that passes through (GLASS only).
    surface_return_prob: probability that a pulse leaves a weak return on the surface itself
        (dust, coatings, frames); 0 for a clean mirror.
    surface_albedo: albedo of that weak surface return.
    """

    name: str
    behaviour: Behaviour
    albedo: float = 0.0
    reflectance0: float = 0.0
    transmittance: float = 0.0
    surface_return_prob: float = 0.0
    surface_albedo: float = 0.0

    @property
    def is_reflector(self) -> bool:
        return self.behaviour != Behaviour.DIFFUSE


# name -> material. Albedos are near-infrared (about 1550 nm / 905 nm) ballpark figures.
_STANDARD = (
    Material("concrete", Behaviour.DIFFUSE, albedo=0.45),
    Material("plaster", Behaviour.DIFFUSE, albedo=0.65),
    Material("brick", Behaviour.DIFFUSE, albedo=0.35),
    Material("asphalt", Behaviour.DIFFUSE, albedo=0.12),
    Material("paving", Behaviour.DIFFUSE, albedo=0.30),
    Material("grass", Behaviour.DIFFUSE, albedo=0.40),
    Material("vegetation", Behaviour.DIFFUSE, albedo=0.50),
    Material("bark", Behaviour.DIFFUSE, albedo=0.25),
    Material("wood", Behaviour.DIFFUSE, albedo=0.40),
    Material("fabric", Behaviour.DIFFUSE, albedo=0.30),
    Material("paint", Behaviour.DIFFUSE, albedo=0.50),
    Material("car_paint", Behaviour.DIFFUSE, albedo=0.20),
    Material("steel", Behaviour.DIFFUSE, albedo=0.30),
    Material("blind", Behaviour.DIFFUSE, albedo=0.55),
    Material("base", Behaviour.DIFFUSE, albedo=0.40),
    Material("glass", Behaviour.GLASS, reflectance0=0.08, transmittance=0.85,
             surface_return_prob=0.25, surface_albedo=0.03),
    Material("tinted_glass", Behaviour.GLASS, reflectance0=0.30, transmittance=0.40,
             surface_return_prob=0.25, surface_albedo=0.04),
    Material("mirror", Behaviour.MIRROR, reflectance0=0.90, surface_return_prob=0.0),
    Material("polished_metal", Behaviour.MIRROR, reflectance0=0.60,
             surface_return_prob=0.35, surface_albedo=0.05),
    Material("water", Behaviour.MIRROR, reflectance0=0.03,
             surface_return_prob=0.10, surface_albedo=0.02),
)

# What each reflector becomes in a scene that must hold no reflector (`no_reflector`).
DIFFUSE_STAND_IN = {
    "glass": "blind",
    "tinted_glass": "blind",
    "mirror": "paint",
    "polished_metal": "steel",
    "water": "paving",
}


def standard_palette() -> dict[str, Material]:
    """The fixed material table, by name."""
    return {material.name: material for material in _STANDARD}


def random_palette(rng: np.random.Generator) -> dict[str, Material]:
    """The standard table with albedos and reflectances jittered (per scene)."""
    palette = {}
    for material in _STANDARD:
        if material.behaviour == Behaviour.DIFFUSE:
            albedo = float(np.clip(material.albedo * rng.uniform(0.7, 1.3), 0.03, 0.95))
            palette[material.name] = replace(material, albedo=albedo)
        else:
            r0 = float(np.clip(material.reflectance0 * rng.uniform(0.75, 1.25), 0.01, 0.98))
            transmittance = float(np.clip(material.transmittance * rng.uniform(0.85, 1.1), 0.0, 1.0 - r0))
            prob = float(np.clip(material.surface_return_prob * rng.uniform(0.5, 1.5), 0.0, 1.0))
            palette[material.name] = replace(material, reflectance0=r0, transmittance=transmittance,
                                             surface_return_prob=prob)
    return palette


@dataclass(frozen=True)
class MaterialArrays:
    """A scene's materials as parallel arrays indexed by material index (for vectorized tracing)."""

    behaviour: np.ndarray       # (M,) int8
    albedo: np.ndarray          # (M,) float64
    reflectance0: np.ndarray
    transmittance: np.ndarray
    surface_return_prob: np.ndarray
    surface_albedo: np.ndarray

    @classmethod
    def from_materials(cls, materials: tuple[Material, ...]) -> "MaterialArrays":
        def column(attribute: str, dtype=np.float64) -> np.ndarray:
            return np.array([getattr(m, attribute) for m in materials], dtype=dtype)

        return cls(behaviour=column("behaviour", np.int8), albedo=column("albedo"),
                   reflectance0=column("reflectance0"), transmittance=column("transmittance"),
                   surface_return_prob=column("surface_return_prob"),
                   surface_albedo=column("surface_albedo"))


def schlick_reflectance(reflectance0: np.ndarray, cos_incidence: np.ndarray) -> np.ndarray:
    """Fresnel reflectance by Schlick's approximation; cos_incidence in [0, 1]."""
    return reflectance0 + (1.0 - reflectance0) * (1.0 - cos_incidence) ** 5
