"""`no_reflector`: an ordinary scene without any reflective material, so every label is 0.

One of the other layouts (street, office, plaza, plant room) is drawn and every reflector in it is
swapped for a diffuse stand-in: glass -> blinds, mirrors -> painted panels, polished metal -> dull
steel, water -> paving (a sunken floor)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from model.synth.materials import Material
from model.synth.scene import Scene
from model.synth.scenes.office import build_office
from model.synth.scenes.plant_room import build_plant_room
from model.synth.scenes.plaza import build_plaza
from model.synth.scenes.street import build_street

LAYOUTS = (build_street, build_office, build_plaza, build_plant_room)


def build_no_reflector(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    layout = LAYOUTS[int(rng.integers(len(LAYOUTS)))]
    return replace(layout(rng, palette).without_reflectors(palette), kind="no_reflector")
