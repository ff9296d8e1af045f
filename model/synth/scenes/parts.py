"""Scene parts shared by the procedural scenes: buildings with glazed facades and rooms behind them,
trees, cars, poles, benches, furniture.

Each part is built in its own local frame and placed with `place(mesh, yaw, offset)`. Heights are
relative to the local ground (z = 0); the scenes add the ground's z (minus the scanner height).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from model.synth.primitives import (Mesh, box, cylinder, horizontal_rectangle, oriented_box,
                                    rotate_z, sphere, vertical_rectangle)
from model.synth.scene import SceneBuilder


def place(mesh: Mesh, yaw: float = 0.0, offset=(0.0, 0.0, 0.0)) -> Mesh:
    """A mesh turned by `yaw` about the local z axis, then moved by `offset`."""
    vertices, triangles = mesh
    return rotate_z(vertices, yaw) + np.asarray(offset, np.float64), triangles


class Placer:
    """Adds meshes to a builder through one fixed placement (yaw, then offset)."""

    def __init__(self, builder: SceneBuilder, yaw: float = 0.0, offset=(0.0, 0.0, 0.0)):
        self.builder, self.yaw, self.offset = builder, yaw, np.asarray(offset, np.float64)

    def add(self, mesh: Mesh, material: str) -> None:
        self.builder.add(place(mesh, self.yaw, self.offset), material)


@dataclass(frozen=True)
class FacadeStyle:
    """How a building's street facade is glazed and what stands behind it.

    window_width / pier_width: glass pane width and the wall between panes (a curtain wall has
    wide panes and thin mullions); sill / head: pane bottom and top above each floor level;
    glass: material of the panes; blind_share: share of panes that are opaque blinds instead;
    pane_setback: how far the panes sit behind the facade plane; furniture: boxes per 10 m^2 of
    floor in the rooms behind the facade.
    """

    floors: int = 4
    floor_height: float = 3.2
    window_width: float = 1.5
    pier_width: float = 0.8
    sill: float = 0.9
    head: float = 2.6
    wall: str = "plaster"
    glass: str = "glass"
    blind_share: float = 0.1
    pane_setback: float = 0.0
    furniture: float = 0.6
    shop_front: bool = False


def random_facade(rng: np.random.Generator, glass: str | None = None, curtain_wall: bool | None = None,
                  max_floors: int = 7, min_floors: int = 1) -> FacadeStyle:
    """A plausible facade: punched windows or a curtain wall, min_floors..max_floors floors."""
    curtain = bool(rng.random() < 0.3) if curtain_wall is None else curtain_wall
    floor_height = float(rng.uniform(2.9, 4.2))
    glass = glass or ("tinted_glass" if rng.random() < 0.35 else "glass")
    wall = str(rng.choice(["plaster", "brick", "concrete"]))
    floors = int(rng.integers(min_floors, max_floors + 1))
    if curtain:
        return FacadeStyle(floors=floors, floor_height=floor_height,
                           window_width=float(rng.uniform(1.2, 3.0)), pier_width=float(rng.uniform(0.05, 0.15)),
                           sill=float(rng.uniform(0.0, 0.3)), head=floor_height - float(rng.uniform(0.05, 0.4)),
                           wall="steel", glass=glass, blind_share=float(rng.uniform(0.0, 0.1)),
                           furniture=float(rng.uniform(0.2, 1.0)))
    return FacadeStyle(floors=floors, floor_height=floor_height,
                       window_width=float(rng.uniform(0.8, 2.5)), pier_width=float(rng.uniform(0.4, 2.0)),
                       sill=float(rng.uniform(0.6, 1.1)), head=floor_height - float(rng.uniform(0.3, 0.8)),
                       wall=wall, glass=glass, blind_share=float(rng.uniform(0.0, 0.4)),
                       pane_setback=float(rng.uniform(0.0, 0.2)), furniture=float(rng.uniform(0.2, 1.0)),
                       shop_front=bool(rng.random() < 0.4))


def building(placer: Placer, rng: np.random.Generator, length: float, depth: float, style: FacadeStyle) -> None:
    """A building on [0, length] x [0, depth] (local), its glazed facade in the plane y = 0 facing -y.

    Every floor is one room as deep as the building, seen through the panes: floor, ceiling, back
    wall and furniture boxes.
    """
    height = style.floors * style.floor_height
    add = placer.add
    for floor in range(style.floors):
        z0 = floor * style.floor_height
        z1 = z0 + style.floor_height
        shop = style.shop_front and floor == 0
        sill = 0.1 if shop else style.sill
        head = min(style.head, style.floor_height - 0.05)
        width = min(length - 0.4, max(style.window_width, 3.0) if shop else style.window_width)
        pier = 0.3 if shop else style.pier_width
        count = max(1, int((length - pier) // (width + pier)))
        gap = (length - count * width) / (count + 1)
        add(vertical_rectangle((0.0, 0.0), (length, 0.0), z0, z0 + sill), style.wall)
        add(vertical_rectangle((0.0, 0.0), (length, 0.0), z0 + head, z1), style.wall)
        for i in range(count):
            x0 = gap + i * (width + gap)
            add(vertical_rectangle((x0 - gap, 0.0), (x0, 0.0), z0 + sill, z0 + head), style.wall)
            pane = style.glass if rng.random() >= style.blind_share else "blind"
            y = style.pane_setback
            add(vertical_rectangle((x0, y), (x0 + width, y), z0 + sill, z0 + head), pane)
            if y > 0.0:   # window reveals
                add(vertical_rectangle((x0, 0.0), (x0, y), z0 + sill, z0 + head), style.wall)
                add(vertical_rectangle((x0 + width, 0.0), (x0 + width, y), z0 + sill, z0 + head), style.wall)
                add(horizontal_rectangle(x0, x0 + width, 0.0, y, z0 + sill), style.wall)
                add(horizontal_rectangle(x0, x0 + width, 0.0, y, z0 + head), style.wall)
        add(vertical_rectangle((length - gap, 0.0), (length, 0.0), z0 + sill, z0 + head), style.wall)
        # The room behind this floor's windows.
        add(horizontal_rectangle(0.0, length, 0.0, depth, z0 + 0.01), "wood" if floor else "paving")
        add(horizontal_rectangle(0.0, length, 0.0, depth, z1 - 0.02), "plaster")
        if style.furniture > 0.0:
            furnish(placer, rng, (0.3, length - 0.3, 0.5, depth - 0.3), z0, style.furniture,
                    ceiling=style.floor_height - 0.1)
    add(vertical_rectangle((0.0, depth), (length, depth), 0.0, height), "plaster")
    add(vertical_rectangle((0.0, 0.0), (0.0, depth), 0.0, height), style.wall)
    add(vertical_rectangle((length, 0.0), (length, depth), 0.0, height), style.wall)
    add(horizontal_rectangle(0.0, length, 0.0, depth, height), "concrete")


def furnish(placer: Placer, rng: np.random.Generator, bounds, floor_z: float, density: float,
            ceiling: float = 2.6) -> None:
    """Furniture boxes (tables, cabinets, sofas) on the floor inside bounds (x0, x1, y0, y1)."""
    x0, x1, y0, y1 = bounds
    if x1 - x0 < 0.5 or y1 - y0 < 0.5:
        return
    count = int(rng.poisson(density * (x1 - x0) * (y1 - y0) / 10.0))
    for _ in range(count):
        size = rng.uniform([0.4, 0.4, 0.4], [2.0, 1.2, min(2.2, ceiling)])
        center = [rng.uniform(x0 + size[0] / 2, max(x0 + size[0] / 2, x1 - size[0] / 2)),
                  rng.uniform(y0 + size[1] / 2, max(y0 + size[1] / 2, y1 - size[1] / 2)),
                  floor_z + size[2] / 2]
        material = str(rng.choice(["wood", "fabric", "paint", "steel"]))
        placer.add(oriented_box(center, size, float(rng.uniform(0, np.pi))), material)


def tree(placer: Placer, rng: np.random.Generator, x: float, y: float) -> None:
    trunk_height = rng.uniform(1.8, 4.0)
    radius = rng.uniform(0.12, 0.35)
    placer.add(cylinder((x, y, 0.0), (0.0, 0.0, trunk_height + 0.5), radius, segments=8), "bark")
    crown = rng.uniform([1.2, 1.2, 1.2], [3.5, 3.5, 4.0])
    crown[1] = crown[0] * rng.uniform(0.8, 1.2)
    placer.add(sphere((x, y, trunk_height + crown[2] * 0.8), crown, rings=6, segments=10), "vegetation")


def car(placer: Placer, rng: np.random.Generator, x: float, y: float, yaw: float) -> None:
    length, width = rng.uniform(3.8, 4.9), rng.uniform(1.65, 1.95)
    body_top = rng.uniform(0.85, 1.1)
    placer.add(oriented_box((x, y, 0.15 + (body_top - 0.15) / 2), (length, width, body_top - 0.15), yaw),
               "car_paint")
    cabin = rng.uniform(0.45, 0.65) * length
    shift = rng.uniform(-0.1, 0.1) * length
    cabin_height = rng.uniform(0.4, 0.6)
    center = np.array([x, y]) + shift * np.array([np.cos(yaw), np.sin(yaw)])
    material = "tinted_glass" if rng.random() < 0.7 else "car_paint"
    placer.add(oriented_box((center[0], center[1], body_top + cabin_height / 2),
                            (cabin, width * 0.9, cabin_height), yaw), material)


def pole(placer: Placer, rng: np.random.Generator, x: float, y: float) -> None:
    height = rng.uniform(3.5, 9.0)
    placer.add(cylinder((x, y, 0.0), (0.0, 0.0, height), rng.uniform(0.05, 0.12), segments=8), "steel")
    if rng.random() < 0.7:
        placer.add(box((x - 0.3, y - 0.15, height - 0.2), (x + 0.3, y + 0.15, height)), "paint")


def bench(placer: Placer, rng: np.random.Generator, x: float, y: float, yaw: float) -> None:
    length = rng.uniform(1.5, 3.0)
    placer.add(oriented_box((x, y, 0.42), (length, 0.5, 0.06), yaw), "wood")
    placer.add(oriented_box((x, y, 0.2), (length * 0.9, 0.4, 0.4), yaw), "concrete")
    if rng.random() < 0.6:
        back = np.array([x, y]) + 0.22 * np.array([-np.sin(yaw), np.cos(yaw)])
        placer.add(oriented_box((back[0], back[1], 0.7), (length, 0.06, 0.5), yaw), "wood")


def person(placer: Placer, rng: np.random.Generator, x: float, y: float) -> None:
    height = rng.uniform(1.55, 1.9)
    placer.add(cylinder((x, y, 0.0), (0.0, 0.0, height - 0.25), rng.uniform(0.15, 0.22), segments=8), "fabric")
    placer.add(sphere((x, y, height - 0.12), 0.12, rings=4, segments=6), "paint")


def ground(placer: Placer, half_size: float, material: str, z: float = 0.0, hole=None) -> None:
    """A square ground of side 2 * half_size around the local origin, optionally with a
    rectangular hole (x0, x1, y0, y1) (for a pool)."""
    s = half_size
    if hole is None:
        placer.add(horizontal_rectangle(-s, s, -s, s, z), material)
        return
    x0, x1, y0, y1 = hole
    placer.add(horizontal_rectangle(-s, s, -s, y0, z), material)
    placer.add(horizontal_rectangle(-s, s, y1, s, z), material)
    placer.add(horizontal_rectangle(-s, x0, y0, y1, z), material)
    placer.add(horizontal_rectangle(x1, s, y0, y1, z), material)


def facing_placer(builder: SceneBuilder, offset, azimuth: float, distance: float, length: float) -> Placer:
    """A placement for a part whose local facade (y = 0, x in [0, length], facing local -y) is
    centred `distance` from the scanner-frame origin at `azimuth` (radians) and faces it."""
    yaw = azimuth - np.pi / 2.0
    center = distance * np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    start = center - 0.5 * length * np.array([np.cos(yaw), np.sin(yaw), 0.0])
    return Placer(builder, yaw, np.asarray(offset, np.float64) + start)
