"""`plaza`: an open square with a sunken pool (water below the ground level), a glass curtain-wall
building beyond it with its lobby and floors behind the glass, other buildings, trees, benches,
lamps, people and sometimes a polished-metal sculpture."""
from __future__ import annotations

import numpy as np

from model.synth.materials import Material
from model.synth.primitives import horizontal_rectangle, oriented_box, sphere, vertical_rectangle
from model.synth.scene import Scene, SceneBuilder
from model.synth.scenes.parts import (Placer, bench, building, facing_placer, ground, person, pole,
                                      random_facade, tree)


def build_plaza(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    builder = SceneBuilder("plaza", palette)
    offset = np.array([0.0, 0.0, -rng.uniform(1.2, 2.0)])
    plaza = Placer(builder, 0.0, offset)

    near = rng.uniform(1.0, 6.0)
    size = rng.uniform([8.0, 5.0], [25.0, 14.0])
    share = rng.uniform(0.2, 0.8)
    pool = (near, near + size[0], -share * size[1], (1.0 - share) * size[1])
    water_depth = rng.uniform(0.15, 0.6)
    ground(plaza, 150.0, "paving", hole=pool)
    x0, x1, y0, y1 = pool
    plaza.add(horizontal_rectangle(x0, x1, y0, y1, -water_depth), "water")
    for start, end in (((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))):
        plaza.add(vertical_rectangle(start, end, -water_depth - 0.05, 0.0), "concrete")

    length = rng.uniform(30.0, 70.0)
    distance = x1 + rng.uniform(3.0, 12.0)
    style = random_facade(rng, curtain_wall=True, max_floors=10, min_floors=3)
    building(facing_placer(builder, offset, rng.uniform(-0.15, 0.15), distance, length), rng, length,
             rng.uniform(8.0, 15.0), style)
    for azimuth in (np.pi / 2, np.pi, 3 * np.pi / 2):
        if rng.random() < 0.7:
            length = rng.uniform(15.0, 50.0)
            placer = facing_placer(builder, offset, azimuth + rng.uniform(-0.3, 0.3),
                                   rng.uniform(18.0, 50.0), length)
            building(placer, rng, length, rng.uniform(6.0, 14.0), random_facade(rng))

    def clear(x: float, y: float, margin: float) -> bool:
        in_pool = x0 - margin < x < x1 + margin and y0 - margin < y < y1 + margin
        return not in_pool and np.hypot(x, y) > margin + 1.0

    def spot(margin: float, radius: float = 25.0):
        for _ in range(20):
            x, y = rng.uniform(-radius, radius, 2)
            if clear(x, y, margin):
                return x, y
        return None

    for count, margin, add in ((rng.integers(4, 16), 3.5, lambda x, y: tree(plaza, rng, x, y)),
                               (rng.integers(2, 9), 0.5, lambda x, y: pole(plaza, rng, x, y)),
                               (rng.integers(0, 9), 0.5, lambda x, y: person(plaza, rng, x, y))):
        for _ in range(int(count)):
            position = spot(margin)
            if position is not None:
                add(*position)
    for _ in range(int(rng.integers(3, 11))):   # benches, many along the pool
        if rng.random() < 0.5:
            x = rng.uniform(x0, x1)
            y = (y0 - 1.0) if rng.random() < 0.5 else (y1 + 1.0)
            if clear(x, y, 0.3):
                bench(plaza, rng, x, y, 0.0)
        else:
            position = spot(0.8)
            if position is not None:
                bench(plaza, rng, *position, rng.uniform(0.0, np.pi))
    if rng.random() < 0.3:   # a polished-metal sculpture
        position = spot(2.0, 15.0)
        if position is not None:
            x, y = position
            if rng.random() < 0.5:
                radius = rng.uniform(0.5, 1.5)
                plaza.add(sphere((x, y, radius + 0.5), radius, rings=12, segments=20), "polished_metal")
                plaza.add(oriented_box((x, y, 0.25), (0.8, 0.8, 0.5), 0.0), "concrete")
            else:
                plaza.add(oriented_box((x, y, 1.5), rng.uniform([0.3, 1.0, 2.0], [1.0, 3.0, 3.5]),
                                       rng.uniform(0.0, np.pi)), "polished_metal")
    return builder.build()
