"""`bare_room`: an empty room, corridor or hall and NO reflector, so every label is 0.

Bare boxes are where a surveyor's scan is simplest and where the model was found to fail: with
nothing in them, walls, floor and ceiling face each other across the scanner, and a model that
reads symmetry as evidence of a mirror takes whole walls for ghosts (docs/RESULTS.md, "Scanners
with a wider field of view"). The shape is drawn among a room (6-30 m a side, 2.5-5 m high), a
corridor (1.5-4 m wide, 12-60 m long, 2.5-4 m high) and a hall (15-45 m a side, 5-12 m high);
the scanner stands anywhere inside, from 0.3 m off a wall to the very centre, at tripod height
(1.0-2.0 m) or, in one scan of four, anywhere up to two thirds of the height (a mezzanine, a
tall tripod). One scan of three gets a few columns, one of four a door-sized opening in a wall.
"""
from __future__ import annotations

import numpy as np

from model.synth.materials import Material
from model.synth.primitives import box, horizontal_rectangle, vertical_rectangle
from model.synth.scene import Scene, SceneBuilder
from model.synth.scenes.parts import Placer

SURFACES = ("concrete", "plaster", "paint", "brick")


def _shape(rng: np.random.Generator) -> tuple[float, float, float]:
    """Width (x), depth (y) and height of the box."""
    shape = rng.choice(["room", "corridor", "hall"])
    if shape == "room":
        return rng.uniform(6.0, 30.0), rng.uniform(6.0, 30.0), rng.uniform(2.5, 5.0)
    if shape == "corridor":
        width, length = rng.uniform(1.5, 4.0), rng.uniform(12.0, 60.0)
        return (length, width, rng.uniform(2.5, 4.0)) if rng.random() < 0.5 else (width, length, rng.uniform(2.5, 4.0))
    return rng.uniform(15.0, 45.0), rng.uniform(15.0, 45.0), rng.uniform(5.0, 12.0)


def _scanner_xy(rng: np.random.Generator, width: float, depth: float) -> np.ndarray:
    margin = 0.3
    scanner_xy = np.array([rng.uniform(margin, width - margin), rng.uniform(margin, depth - margin)])
    if rng.random() < 0.3:   # the very centre, where every wall faces its twin
        scanner_xy = np.array([width / 2, depth / 2])
    return scanner_xy


def build_bare_room(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    width, depth, height = _shape(rng)
    scanner_xy = _scanner_xy(rng, width, depth)
    if rng.random() < 0.25:
        scanner_z = rng.uniform(0.5, 2.0 / 3.0) * height
    else:
        scanner_z = min(rng.uniform(1.0, 2.0), 0.8 * height)
    return _box_scene("bare_room", rng, palette, (width, depth, height), scanner_xy, scanner_z)


def build_bare_hall_high(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    """`bare_hall_high`: a bare hall (15-45 m a side, 6-12 m high) scanned from 4-8 m above its
    floor (a lift, a gallery), capped at 0.8 of the height. `bare_room` gives such a scanner in
    about one scan of sixteen, and the 256 x 512 candidates took the far floor seen from up there
    for ghosts (docs/RESULTS.md, "The finer map at half the rate")."""
    width, depth, height = rng.uniform(15.0, 45.0), rng.uniform(15.0, 45.0), rng.uniform(6.0, 12.0)
    scanner_xy = _scanner_xy(rng, width, depth)
    scanner_z = min(rng.uniform(4.0, 8.0), 0.8 * height)
    return _box_scene("bare_hall_high", rng, palette, (width, depth, height), scanner_xy, scanner_z)


def _box_scene(kind: str, rng: np.random.Generator, palette: dict[str, Material],
               size: tuple[float, float, float], scanner_xy: np.ndarray, scanner_z: float) -> Scene:
    """The box's floor, ceiling and walls (one of four with a door-sized opening), one box of three
    with a few columns, in the frame of a scanner at (scanner_xy, scanner_z) above the floor."""
    width, depth, height = size
    builder = SceneBuilder(kind, palette)
    room = Placer(builder, 0.0, [-scanner_xy[0], -scanner_xy[1], -scanner_z])

    room.add(horizontal_rectangle(0.0, width, 0.0, depth, 0.0), str(rng.choice(["concrete", "paint"])))
    room.add(horizontal_rectangle(0.0, width, 0.0, depth, height), str(rng.choice(SURFACES)))
    corners = [(0.0, 0.0), (width, 0.0), (width, depth), (0.0, depth)]
    opening = int(rng.integers(4)) if rng.random() < 0.25 else -1
    for i in range(4):
        start, end = np.array(corners[i]), np.array(corners[(i + 1) % 4])
        material = str(rng.choice(SURFACES))
        length = float(np.linalg.norm(end - start))
        if i == opening and length > 3.0:
            # A door-sized gap: the scanner sees out through it into nothing (no returns).
            along = (end - start) / length
            at = rng.uniform(0.5, length - 1.5)
            door = min(2.1, 0.9 * height)
            room.add(vertical_rectangle(start, start + along * at, 0.0, height), material)
            room.add(vertical_rectangle(start + along * (at + 1.0), end, 0.0, height), material)
            room.add(vertical_rectangle(start + along * at, start + along * (at + 1.0), door, height), material)
        else:
            room.add(vertical_rectangle(start, end, 0.0, height), material)
    if rng.random() < 1.0 / 3.0 and min(width, depth) > 5.0:
        side = rng.uniform(0.3, 0.6)
        for _ in range(int(rng.integers(1, 7))):
            x, y = rng.uniform(side, width - side), rng.uniform(side, depth - side)
            if np.hypot(x - scanner_xy[0], y - scanner_xy[1]) > 1.0:
                room.add(box((x - side / 2, y - side / 2, 0.0), (x + side / 2, y + side / 2, height)), "concrete")
    return builder.build()
