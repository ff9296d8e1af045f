"""`street`: a street canyon with glazed facades and furnished rooms behind the glass, parked cars
(glazed cabins), trees and poles. The scanner stands in the road."""
from __future__ import annotations

import numpy as np

from model.synth.materials import Material
from model.synth.primitives import box, horizontal_rectangle
from model.synth.scene import Scene, SceneBuilder
from model.synth.scenes.parts import Placer, building, car, person, pole, random_facade, tree


def build_street(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    builder = SceneBuilder("street", palette)
    scanner_height = rng.uniform(1.2, 2.0)
    road_half = rng.uniform(3.5, 8.0)
    sidewalk = rng.uniform(2.0, 4.5)
    scanner_y = rng.uniform(-1.0, 1.0) * max(road_half - 2.5, 0.5)
    offset = np.array([0.0, -scanner_y, -scanner_height])   # street frame -> scanner frame
    street = Placer(builder, 0.0, offset)
    extent = 130.0

    street.add(horizontal_rectangle(-extent, extent, -road_half, road_half, 0.0), "asphalt")
    for side in (1.0, -1.0):
        inner, outer = sorted((side * road_half, side * (road_half + sidewalk)))
        street.add(box((-extent, inner, -0.5), (extent, outer, 0.15)), "paving")
        street.add(horizontal_rectangle(-extent, extent, *sorted((side * (road_half + sidewalk),
                                                                   side * extent)), 0.15), "paving")

    front = road_half + sidewalk
    half_length = rng.uniform(50.0, 90.0)
    for side in (1.0, -1.0):
        x = -half_length
        while x < half_length:
            length = float(rng.uniform(8.0, 30.0))
            depth = float(rng.uniform(5.0, 12.0))
            style = random_facade(rng)
            if side > 0:
                placer = Placer(builder, 0.0, offset + [x, front, 0.15])
            else:
                placer = Placer(builder, np.pi, offset + [x + length, -front, 0.15])
            building(placer, rng, length, depth, style)
            x += length + (0.0 if rng.random() < 0.6 else rng.uniform(2.0, 8.0))

        x = -half_length + rng.uniform(0.0, 6.0)
        while x < half_length:   # trees on the sidewalk
            if rng.random() < 0.7:
                tree(Placer(builder, 0.0, offset + [0.0, 0.0, 0.15]), rng, x,
                     side * (road_half + sidewalk * rng.uniform(0.4, 0.6)))
            x += rng.uniform(6.0, 14.0)
        x = -half_length + rng.uniform(0.0, 10.0)
        while x < half_length:   # lamp posts at the kerb
            pole(Placer(builder, 0.0, offset + [0.0, 0.0, 0.15]), rng, x, side * (road_half + 0.5))
            x += rng.uniform(15.0, 30.0)
        x = -half_length
        while x < half_length:   # parked cars
            y = side * (road_half - 1.1)
            if rng.random() < 0.6 and np.hypot(x, y - scanner_y) > 3.5:
                car(street, rng, x, y, 0.0 if rng.random() < 0.5 else np.pi)
            x += rng.uniform(5.0, 7.5)
        for _ in range(int(rng.integers(0, 6))):
            person(Placer(builder, 0.0, offset + [0.0, 0.0, 0.15]), rng, rng.uniform(-40, 40),
                   side * (road_half + sidewalk * rng.uniform(0.2, 0.8)))
    for _ in range(int(rng.integers(0, 4))):   # moving traffic, kept clear of the scanner
        x = rng.uniform(-60.0, 60.0)
        y = rng.uniform(-1.0, 1.0) * max(road_half - 3.0, 0.0)
        if np.hypot(x, y - scanner_y) > 5.0:
            car(street, rng, x, y, 0.0 if rng.random() < 0.5 else np.pi)
    return builder.build()
