"""`symmetric`: real mirror-symmetric structures and NO reflector, the trap for symmetry heuristics.

Half a scene (a row of buildings with opaque windows, a colonnade, a tree row, lamps, benches) is
built on one side of a vertical plane and copied mirrored onto the other side: two identical
buildings face each other across the scanner, which stands within a few metres of the plane.
Sometimes the result is mirrored once more across a second, perpendicular plane (a courtyard).
A few unmirrored cars and people break perfect symmetry, as in a real street. Every label is 0.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from model.synth.materials import Material
from model.synth.primitives import box, cylinder
from model.synth.scene import Scene, SceneBuilder, combine
from model.synth.scenes.parts import Placer, bench, building, car, ground, person, pole, random_facade, tree


def mirror_copy(scene: Scene, axis: int, plane: float) -> Scene:
    """The scene together with its mirror image across the plane coordinate[axis] = plane."""
    mirrored = scene.vertices.copy()
    mirrored[:, axis] = 2.0 * plane - mirrored[:, axis]
    triangles = scene.triangles[:, ::-1] + np.uint32(len(scene.vertices))   # keep the winding outward
    return replace(scene, vertices=np.concatenate([scene.vertices, mirrored]),
                   triangles=np.concatenate([scene.triangles, triangles]),
                   material_index=np.concatenate([scene.material_index, scene.material_index]))


def build_symmetric(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    half = SceneBuilder("symmetric", palette)
    scanner_height = rng.uniform(1.2, 2.0)
    off_plane = rng.uniform(-2.5, 2.5)      # the scanner's distance from the symmetry plane y = 0
    offset = np.array([0.0, -off_plane, -scanner_height])
    frame = Placer(half, 0.0, offset)
    front = rng.uniform(6.0, 20.0)

    x = -rng.uniform(30.0, 70.0)
    end = rng.uniform(30.0, 70.0)
    while x < end:
        length = float(rng.uniform(10.0, 35.0))
        style = replace(random_facade(rng), glass="blind", furniture=0.0,
                        pane_setback=float(rng.uniform(0.1, 0.35)))
        building(Placer(half, 0.0, offset + [x, front, 0.0]), rng, length, rng.uniform(6.0, 12.0), style)
        x += length + (0.0 if rng.random() < 0.7 else rng.uniform(2.0, 6.0))

    if rng.random() < 0.7:   # a colonnade in front of the buildings
        y = front - rng.uniform(1.5, 4.0)
        spacing, radius = rng.uniform(2.5, 5.0), rng.uniform(0.2, 0.45)
        tall = rng.uniform(3.0, 6.0)
        span = rng.uniform(15.0, 50.0)
        for cx in np.arange(-span, span + 1e-6, spacing):
            frame.add(cylinder((cx, y, 0.0), (0.0, 0.0, tall), radius, segments=12), "concrete")
        frame.add(box((-span - radius, y - radius - 0.3, tall), (span + radius, front, tall + 0.6)), "concrete")
    if rng.random() < 0.6:   # a tree row
        y = rng.uniform(2.5, max(3.0, front - 2.5))
        for tx in np.arange(-rng.uniform(20, 50), rng.uniform(20, 50), rng.uniform(6.0, 12.0)):
            tree(frame, rng, tx, y)
    for lx in np.arange(-rng.uniform(20, 50), rng.uniform(20, 50), rng.uniform(12.0, 25.0)):
        pole(frame, rng, lx, rng.uniform(1.5, max(2.0, front - 1.0)))
    for _ in range(int(rng.integers(0, 5))):
        bench(frame, rng, rng.uniform(-20, 20), rng.uniform(2.0, max(2.5, front - 1.0)), 0.0)

    scene = mirror_copy(half.build(), axis=1, plane=-off_plane)
    if rng.random() < 0.3:   # a courtyard: mirrored across a second plane too
        scene = mirror_copy(scene, axis=0, plane=float(rng.uniform(-3.0, 3.0)))

    extras = SceneBuilder("symmetric", palette)
    extra = Placer(extras, 0.0, offset)
    ground(extra, 150.0, "paving")
    for _ in range(int(rng.integers(0, 4))):
        cx, cy = rng.uniform(-40, 40), rng.uniform(-0.8, 0.8) * max(front - 3.0, 1.0)
        if np.hypot(cx, cy - off_plane) > 4.0:
            car(extra, rng, cx, cy, 0.0 if rng.random() < 0.5 else np.pi)
    for _ in range(int(rng.integers(0, 5))):
        cx, cy = rng.uniform(-30, 30), rng.uniform(-1.0, 1.0) * front
        if np.hypot(cx, cy - off_plane) > 2.0:
            person(extra, rng, cx, cy)
    # Car cabins are glazed: swap them (the only reflector here) for their diffuse stand-in.
    return combine(scene, extras.build()).without_reflectors(palette)

