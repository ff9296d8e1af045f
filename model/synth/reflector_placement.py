"""Random planar reflectors inserted into a scene where the scanner sees them (the paper's way of
making reflection scans from ordinary ones): used by `from_base` (a user's scene) and by the
`random_reflectors` kind (a procedural layout stripped of its own reflectors).

Each reflector is cast towards something the scanner sees (a landmark: a hit of a coarse scan of
the scene) and put between the scanner and it. Half of them face the scanner turned at random;
the other half are aimed: turned so that the scanner's ray through their centre is mirrored onto
another landmark, so that they show a ghost of something the scene holds even when the scene is
a partial scan whose other directions are empty.
"""
from __future__ import annotations

import numpy as np

from model.synth.materials import Material
from model.synth.primitives import rectangle
from model.synth.raytrace import cast
from model.synth.scanner import ScannerParams, pulse_directions
from model.synth.scene import Scene, SceneBuilder, combine

ATTEMPTS = 10                 # placements tried per reflector before it is left out
AIMED_SHARE = 0.5             # reflectors turned to mirror the scanner's view onto a landmark
MAX_INCIDENCE_DEG = 75.0      # aimed reflectors: no more grazing than this
MAX_AIMED_TILT_DEG = 30.0     # aimed reflectors stand within this of vertical (windows, mirrors)
# The coarse scan that finds what the scanner sees: a ray every 2 degrees, elevation -60..+78.
LANDMARK_SCAN = ScannerParams(step_deg=2.0, elevation_min_deg=-60.0, elevation_max_deg=78.0)
MATERIALS = ("glass", "tinted_glass", "mirror", "polished_metal")
MATERIAL_SHARES = (0.4, 0.2, 0.3, 0.1)


def insert_reflectors(scene: Scene, rng: np.random.Generator, palette: dict[str, Material] | None = None,
                      reflectors: tuple[int, int] = (1, 4)) -> Scene:
    """`scene` with reflectors (count uniform in `reflectors`) where the scanner sees them."""
    line_of_sight = scene.raycaster()
    seen = landmarks(line_of_sight)
    if len(seen) == 0:
        return scene
    added = SceneBuilder(scene.kind, palette) if palette else SceneBuilder(scene.kind)
    placed_any = False
    for _ in range(int(rng.integers(reflectors[0], reflectors[1] + 1))):
        for _attempt in range(ATTEMPTS):
            placed = random_reflector(line_of_sight, seen, rng)
            if placed is not None:
                for mesh, material in placed:
                    added.add(mesh, material)
                placed_any = True
                break
    return combine(scene, added.build()) if placed_any else scene


def landmarks(line_of_sight) -> np.ndarray:
    """(M, 3) what a coarse scan from the origin hits: where the scene has something to see."""
    directions = pulse_directions(LANDMARK_SCAN)
    t, _, _ = cast(line_of_sight, np.zeros_like(directions), directions)
    hit = np.isfinite(t)
    return directions[hit] * t[hit, None]


def random_reflector(line_of_sight, seen: np.ndarray, rng: np.random.Generator):
    """One reflector between the scanner and what it sees towards a random landmark, or None."""
    horizontal = rng.random() < 0.15
    toward = seen[rng.integers(len(seen))]
    azimuth = np.arctan2(toward[1], toward[0]) + np.radians(rng.uniform(-3.0, 3.0))
    elevation = np.radians(rng.uniform(-35.0, -8.0) if horizontal else rng.uniform(-10.0, 20.0))
    direction = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                          np.sin(elevation)])
    t, _, _ = cast(line_of_sight, np.zeros((1, 3)), direction[None])
    distance_seen = float(t[0])
    if not np.isfinite(distance_seen):   # nothing there: a reflector before empty space shows no ghost
        return None
    if horizontal:
        if distance_seen > 40.0:
            return None
        center = distance_seen * direction + [0.0, 0.0, 0.02]   # a water sheet just above what is seen below
        size = rng.uniform(2.0, 12.0, 2)
        yaw = rng.uniform(0.0, np.pi)
        u = np.array([np.cos(yaw), np.sin(yaw), 0.0]) * size[0]
        v = np.array([-np.sin(yaw), np.cos(yaw), 0.0]) * size[1]
        return [(rectangle(center - u / 2 - v / 2, u, v), "water")]
    distance = rng.uniform(0.35, 0.85) * min(distance_seen, 40.0)
    if distance < 2.0:
        return None
    center = distance * direction
    if rng.random() < AIMED_SHARE:
        normal = aimed_normal(center, seen[rng.integers(len(seen))])
        if normal is None:
            return None
    else:   # facing the scanner, then turned by a random yaw and tilt ("randomly sampled orientations")
        yaw = azimuth + np.pi + np.radians(rng.uniform(-60.0, 60.0))
        tilt = np.radians(rng.uniform(-15.0, 15.0))
        normal = np.array([np.cos(tilt) * np.cos(yaw), np.cos(tilt) * np.sin(yaw), np.sin(tilt)])
    across = np.cross([0.0, 0.0, 1.0], normal)
    across /= np.linalg.norm(across)
    up = np.cross(normal, across)
    width, height = rng.uniform(1.5, 8.0), rng.uniform(1.2, 5.0)
    u, v = across * width, up * height
    material = str(rng.choice(MATERIALS, p=MATERIAL_SHARES))
    meshes = [(rectangle(center - u / 2 - v / 2, u, v), material)]
    if material == "mirror":   # a mirror's back is its painted backing, 1 cm behind the silvered face
        back = center - 0.01 * normal
        meshes.append((rectangle(back - u / 2 - v / 2, u, v), "paint"))
    return meshes


def aimed_normal(center: np.ndarray, target: np.ndarray) -> np.ndarray | None:
    """The normal that mirrors the scanner's ray through `center` onto `target` (the bisector of
    the directions to the scanner and to the target), or None for a grazing or degenerate setup
    or a plane tilted more than MAX_AIMED_TILT_DEG from vertical."""
    to_target = target - center
    reach = np.linalg.norm(to_target)
    if reach < 1.0:
        return None
    bisector = -center / np.linalg.norm(center) + to_target / reach
    length = np.linalg.norm(bisector)
    if length < 2.0 * np.cos(np.radians(MAX_INCIDENCE_DEG)):   # |bisector| = 2 cos(incidence)
        return None
    normal = bisector / length
    if abs(normal[2]) > np.sin(np.radians(MAX_AIMED_TILT_DEG)):
        return None
    return normal
