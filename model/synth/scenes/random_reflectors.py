"""`random_reflectors`: the paper's procedure on our own layouts. One of street, office, plaza,
plant room or the symmetric hall, stripped of its reflectors (as `no_reflector`), then given 1-4
random planar reflectors standing free where the scanner sees them (`reflector_placement`).

The other kinds put glass and mirrors where buildings have them: in walls, so a ghost shows as a
region behind the surface around it. Free-standing panes (partitions, balustrades, shop windows,
a mirror mid-room) have no such surround, and their ghosts can stand in front of the real
background; a model trained on wall-set reflectors only misses them (docs/RESULTS.md)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from model.synth.materials import Material
from model.synth.reflector_placement import insert_reflectors
from model.synth.scene import Scene
from model.synth.scenes.no_reflector import LAYOUTS
from model.synth.scenes.symmetric import build_symmetric

BASES = LAYOUTS + (build_symmetric,)


def build_random_reflectors(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    layout = BASES[int(rng.integers(len(BASES)))]
    bare = replace(layout(rng, palette).without_reflectors(palette), kind="random_reflectors")
    return insert_reflectors(bare, rng, palette)
