"""`plant_room`: a mechanical plant hall: pipe runs and risers (cylinders, some with polished
cladding), tanks (some stainless), polished-metal wall panels, rectangular ducts (some galvanized,
specular), cabinets and pumps. The scanner stands on the floor between the equipment."""
from __future__ import annotations

import numpy as np

from model.synth.materials import Material
from model.synth.primitives import box, cylinder, horizontal_rectangle, oriented_box, vertical_rectangle
from model.synth.scene import Scene, SceneBuilder
from model.synth.scenes.parts import Placer


def build_plant_room(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    builder = SceneBuilder("plant_room", palette)
    width, depth, height = rng.uniform(14.0, 32.0), rng.uniform(10.0, 22.0), rng.uniform(4.5, 9.0)
    scanner = np.array([rng.uniform(0.3, 0.7) * width, rng.uniform(0.3, 0.7) * depth])
    room = Placer(builder, 0.0, [-scanner[0], -scanner[1], -rng.uniform(1.2, 1.8)])
    shine = rng.uniform(0.2, 0.7)   # share of metal surfaces that are polished

    def metal(default: str = "steel") -> str:
        return "polished_metal" if rng.random() < shine else default

    room.add(horizontal_rectangle(0.0, width, 0.0, depth, 0.0), "concrete")
    room.add(horizontal_rectangle(0.0, width, 0.0, depth, height), "concrete")
    corners = [(0.0, 0.0), (width, 0.0), (width, depth), (0.0, depth)]
    for i in range(4):
        room.add(vertical_rectangle(corners[i], corners[(i + 1) % 4], 0.0, height),
                 "paint" if rng.random() < 0.5 else "concrete")

    placed: list[tuple[float, float, float]] = []   # (x, y, radius) of floor equipment

    def free(x: float, y: float, radius: float) -> bool:
        if np.hypot(x - scanner[0], y - scanner[1]) < radius + 1.0:
            return False
        return all(np.hypot(x - px, y - py) > radius + pr + 0.3 for px, py, pr in placed)

    def floor_spot(radius: float):
        for _ in range(30):
            x = rng.uniform(radius + 0.3, width - radius - 0.3)
            y = rng.uniform(radius + 0.3, depth - radius - 0.3)
            if free(x, y, radius):
                placed.append((x, y, radius))
                return x, y
        return None

    for _ in range(int(rng.integers(1, 5))):   # tanks
        radius = rng.uniform(0.6, 1.8)
        spot = floor_spot(radius)
        if spot is not None:
            tall = rng.uniform(2.0, min(5.0, height - 0.5))
            room.add(cylinder((*spot, 0.0), (0.0, 0.0, tall), radius, segments=24), metal("paint"))
    for _ in range(int(rng.integers(5, 13))):   # cabinets, pumps, chillers
        size = rng.uniform([0.5, 0.4, 0.8], [3.0, 1.5, 2.4])
        spot = floor_spot(0.5 * float(np.hypot(size[0], size[1])))
        if spot is not None:
            room.add(oriented_box((*spot, size[2] / 2), size, rng.choice([0.0, np.pi / 2])), "paint")
            if rng.random() < 0.4:
                room.add(cylinder((spot[0], spot[1], size[2]), (0.0, 0.0, rng.uniform(0.3, 1.5)),
                                  rng.uniform(0.05, 0.2), segments=10), "steel")

    for _ in range(int(rng.integers(6, 16))):   # horizontal pipe runs across the hall
        z = rng.uniform(1.5, height - 0.3)
        radius = rng.uniform(0.04, 0.3)
        material = metal("paint" if rng.random() < 0.5 else "steel")
        if rng.random() < 0.5:
            y = rng.uniform(0.5, depth - 0.5)
            room.add(cylinder((0.0, y, z), (width, 0.0, 0.0), radius, segments=12), material)
        else:
            x = rng.uniform(0.5, width - 0.5)
            room.add(cylinder((x, 0.0, z), (0.0, depth, 0.0), radius, segments=12), material)
    for _ in range(int(rng.integers(3, 9))):   # risers
        radius = rng.uniform(0.05, 0.25)
        spot = floor_spot(radius)
        if spot is not None:
            room.add(cylinder((*spot, 0.0), (0.0, 0.0, height), radius, segments=12), metal())
    for _ in range(int(rng.integers(1, 4))):   # ducts under the ceiling
        w, h = rng.uniform(0.4, 1.2, 2)
        z = height - rng.uniform(0.2, 1.0) - h
        material = metal()
        if rng.random() < 0.5:
            y = rng.uniform(1.0, depth - 1.0)
            room.add(box((0.0, y - w / 2, z), (width, y + w / 2, z + h)), material)
        else:
            x = rng.uniform(1.0, width - 1.0)
            room.add(box((x - w / 2, 0.0, z), (x + w / 2, depth, z + h)), material)
    for _ in range(int(rng.integers(2, 6))):   # polished-metal wall panels
        i = int(rng.integers(4))
        start, end = np.array(corners[i]), np.array(corners[(i + 1) % 4])
        direction = (end - start) / np.linalg.norm(end - start)
        inward = np.array([-direction[1], direction[0]])
        length = float(np.linalg.norm(end - start))
        w = rng.uniform(1.0, 3.0)
        a = rng.uniform(0.2, max(0.3, length - w - 0.2))
        p, q = start + a * direction + 0.03 * inward, start + (a + w) * direction + 0.03 * inward
        bottom = rng.uniform(0.2, 1.0)
        room.add(vertical_rectangle(p, q, bottom, min(height - 0.2, bottom + rng.uniform(1.0, 2.5))),
                 "polished_metal")
    return builder.build()
