"""`office`: an open-plan office with a glazed exterior wall (the outside seen through it), glass
meeting-room partitions, wall mirrors, desks with monitors and chairs, and columns (some clad in
polished metal). The scanner stands on the floor in the open area."""
from __future__ import annotations

import numpy as np

from model.synth.materials import Material
from model.synth.primitives import box, cylinder, horizontal_rectangle, oriented_box, vertical_rectangle
from model.synth.scene import Scene, SceneBuilder
from model.synth.scenes.parts import Placer, furnish, tree


def glazed_wall(placer: Placer, rng: np.random.Generator, length: float, height: float,
                glass: str, sill: float, head: float) -> None:
    """A wall along local x in [0, length] at y = 0: parapet, panes between thin mullions, header."""
    pane = rng.uniform(1.2, 2.5)
    count = max(1, int(length // pane))
    pane = length / count
    mullion = 0.06
    placer.add(vertical_rectangle((0.0, 0.0), (length, 0.0), 0.0, sill), "plaster")
    placer.add(vertical_rectangle((0.0, 0.0), (length, 0.0), head, height), "plaster")
    for i in range(count):
        x0 = i * pane
        placer.add(box((x0 - mullion / 2, -0.05, sill), (x0 + mullion / 2, 0.05, head)), "steel")
        placer.add(vertical_rectangle((x0 + mullion / 2, 0.0), (x0 + pane - mullion / 2, 0.0), sill, head), glass)


def partition(placer: Placer, rng: np.random.Generator, start, end, height: float, glass: str,
              door: bool) -> None:
    """A floor-to-ceiling glass partition from start to end (x, y), panes between steel posts."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = float(np.linalg.norm(end - start))
    count = max(1, int(round(length / rng.uniform(0.9, 1.5))))
    door_index = int(rng.integers(count)) if door else -1
    for i in range(count + 1):
        p = start + (end - start) * i / count
        placer.add(box((p[0] - 0.03, p[1] - 0.03, 0.0), (p[0] + 0.03, p[1] + 0.03, height)), "steel")
        if i < count and i != door_index:
            q = start + (end - start) * (i + 1) / count
            placer.add(vertical_rectangle(p, q, 0.0, height), glass)


def desk(placer: Placer, rng: np.random.Generator, x: float, y: float, yaw: float) -> None:
    width, depth, top = rng.uniform(1.4, 1.8), rng.uniform(0.7, 0.9), rng.uniform(0.72, 0.76)
    c, s = np.cos(yaw), np.sin(yaw)
    along, across = np.array([c, s]), np.array([-s, c])

    def at(u: float, v: float, z: float):
        p = np.array([x, y]) + u * along + v * across
        return (p[0], p[1], z)

    placer.add(oriented_box(at(0, 0, top - 0.015), (width, depth, 0.03), yaw), "wood")
    for u in (-width / 2 + 0.03, width / 2 - 0.03):
        placer.add(oriented_box(at(u, 0, (top - 0.03) / 2), (0.04, depth * 0.9, top - 0.03), yaw), "paint")
    if rng.random() < 0.8:
        placer.add(oriented_box(at(rng.uniform(-0.3, 0.3), depth * 0.3, top + 0.25),
                                (rng.uniform(0.5, 0.7), 0.05, 0.35), yaw), "paint")
    if rng.random() < 0.7:
        v = -depth / 2 - rng.uniform(0.2, 0.5)
        placer.add(oriented_box(at(0, v, 0.45), (0.5, 0.5, 0.1), yaw), "fabric")
        placer.add(oriented_box(at(0, v - 0.25, 0.75), (0.5, 0.06, 0.55), yaw), "fabric")


def build_office(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    builder = SceneBuilder("office", palette)
    scanner_height = rng.uniform(1.1, 1.8)
    height = rng.uniform(2.7, 4.0)
    width, depth = rng.uniform(18.0, 40.0), rng.uniform(12.0, 28.0)
    scanner = np.array([rng.uniform(0.3, 0.7) * width, rng.uniform(0.3, 0.7) * depth])
    offset = np.array([-scanner[0], -scanner[1], -scanner_height])
    room = Placer(builder, 0.0, offset)
    glass = "tinted_glass" if rng.random() < 0.2 else "glass"

    room.add(horizontal_rectangle(0.0, width, 0.0, depth, 0.0), "fabric")
    room.add(horizontal_rectangle(0.0, width, 0.0, depth, height), "plaster")
    corners = [(0.0, 0.0), (width, 0.0), (width, depth), (0.0, depth)]
    walls = [(np.array(corners[i]), np.array(corners[(i + 1) % 4])) for i in range(4)]
    window_wall = int(rng.integers(4))
    occupied: list[tuple[float, float, float, float]] = []   # meeting rooms, room frame (x0, x1, y0, y1)

    for index, (start, end) in enumerate(walls):
        direction = end - start
        length = float(np.linalg.norm(direction))
        yaw = float(np.arctan2(direction[1], direction[0]))
        wall = Placer(builder, yaw, offset + [start[0], start[1], 0.0])   # interior is local y > 0
        if index == window_wall:
            glazed_wall(wall, rng, length, height, glass, rng.uniform(0.0, 0.9), height - rng.uniform(0.1, 0.4))
            _outside(wall, rng, length)
            continue
        wall.add(vertical_rectangle((0.0, 0.0), (length, 0.0), 0.0, height), "plaster")
        for _ in range(int(rng.integers(0, 3))):   # wall mirrors
            w = rng.uniform(0.8, 3.0)
            a = rng.uniform(0.2, max(0.3, length - w - 0.2))
            bottom = rng.uniform(0.0, 0.9)
            top = min(height - 0.1, bottom + rng.uniform(1.0, 2.2))
            wall.add(vertical_rectangle((a, 0.02), (a + w, 0.02), bottom, top), "mirror")
        if rng.random() < 0.75 and length > 8.0:   # a glass meeting room against this wall
            w, d = rng.uniform(3.0, 6.0), rng.uniform(2.5, 5.0)
            a = rng.uniform(0.5, length - w - 0.5)
            local_scanner = _to_local(scanner, start, yaw)
            if not (a - 1.0 < local_scanner[0] < a + w + 1.0 and local_scanner[1] < d + 1.0):
                partition(wall, rng, (a, 0.0), (a, d), height, glass, door=False)
                partition(wall, rng, (a, d), (a + w, d), height, glass, door=rng.random() < 0.6)
                partition(wall, rng, (a + w, d), (a + w, 0.0), height, glass, door=False)
                table = (min(w - 1.0, 2.4), min(d - 1.0, 1.2), 0.74)
                wall.add(oriented_box((a + w / 2, d / 2, 0.37), table, 0.0), "wood")
                furnish(wall, rng, (a + 0.3, a + w - 0.3, 0.3, d - 0.3), 0.0, 0.8, ceiling=1.0)
                corners_world = np.array([_to_room((u, v), start, yaw) for u in (a, a + w) for v in (0.0, d)])
                low, high = corners_world.min(axis=0), corners_world.max(axis=0)
                occupied.append((float(low[0]), float(high[0]), float(low[1]), float(high[1])))

    def free(x: float, y: float, margin: float) -> bool:
        if np.hypot(x - scanner[0], y - scanner[1]) < margin + 0.8:
            return False
        return not any(x0 - margin < x < x1 + margin and y0 - margin < y < y1 + margin
                       for x0, x1, y0, y1 in occupied)

    spacing = rng.uniform(6.0, 9.0, 2)
    metal_columns = rng.random() < 0.35
    for cx in np.arange(rng.uniform(2.0, spacing[0]), width - 1.0, spacing[0]):
        for cy in np.arange(rng.uniform(2.0, spacing[1]), depth - 1.0, spacing[1]):
            if not free(cx, cy, 0.5):
                continue
            material = "polished_metal" if metal_columns and rng.random() < 0.6 else "concrete"
            if rng.random() < 0.5:
                radius = rng.uniform(0.2, 0.35)
                room.add(cylinder((cx, cy, 0.0), (0.0, 0.0, height), radius, segments=16), material)
            else:
                side = rng.uniform(0.4, 0.7)
                room.add(box((cx - side / 2, cy - side / 2, 0.0), (cx + side / 2, cy + side / 2, height)),
                         material)

    pitch = (rng.uniform(1.8, 2.5), rng.uniform(1.8, 2.4))
    yaw = 0.0 if rng.random() < 0.5 else np.pi / 2
    fill = rng.uniform(0.4, 0.8)
    for x in np.arange(1.5, width - 1.5, pitch[0]):
        for y in np.arange(1.5, depth - 1.5, pitch[1]):
            if rng.random() < fill and free(x, y, 0.8):
                desk(room, rng, x, y, yaw + (np.pi if rng.random() < 0.5 else 0.0))
    return builder.build()


def _outside(wall: Placer, rng: np.random.Generator, length: float) -> None:
    """What the glazed wall looks out on (local y < 0): ground, trees, a few buildings."""
    wall.add(horizontal_rectangle(-80.0, length + 80.0, -100.0, -0.05, -0.1), "paving")
    for _ in range(int(rng.integers(1, 5))):
        x = rng.uniform(-30.0, length + 30.0)
        y = -rng.uniform(15.0, 60.0)
        size = rng.uniform([8.0, 6.0, 6.0], [30.0, 15.0, 30.0])
        wall.add(oriented_box((x, y - size[1] / 2, size[2] / 2 - 0.1), size, rng.uniform(-0.3, 0.3)),
                 str(rng.choice(["concrete", "brick", "plaster"])))
    for _ in range(int(rng.integers(0, 6))):
        tree(Placer(wall.builder, wall.yaw, wall.offset + [0.0, 0.0, -0.1]), rng,
             rng.uniform(-10.0, length + 10.0), -rng.uniform(4.0, 14.0))


def _to_local(point, start, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    d = np.asarray(point, float) - start
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def _to_room(point, start, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    u, v = point
    return start + np.array([c * u - s * v, s * u + c * v])
