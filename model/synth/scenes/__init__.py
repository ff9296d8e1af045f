"""The procedural scene kinds: each a function (rng, palette) -> Scene in the scanner frame."""
from __future__ import annotations

from typing import Callable

import numpy as np

from model.synth.materials import Material
from model.synth.scene import Scene
from model.synth.scenes.bare_room import build_bare_hall_high, build_bare_room
from model.synth.scenes.bare_room_reflectors import build_bare_hall_high_reflectors, build_bare_room_reflectors
from model.synth.scenes.no_reflector import build_no_reflector
from model.synth.scenes.office import build_office
from model.synth.scenes.plant_room import build_plant_room
from model.synth.scenes.plaza import build_plaza
from model.synth.scenes.random_reflectors import build_random_reflectors
from model.synth.scenes.street import build_street
from model.synth.scenes.symmetric import build_symmetric

SceneFunction = Callable[[np.random.Generator, dict[str, Material]], Scene]

SCENE_BUILDERS: dict[str, SceneFunction] = {
    "street": build_street,
    "office": build_office,
    "plaza": build_plaza,
    "plant_room": build_plant_room,
    "symmetric": build_symmetric,
    "no_reflector": build_no_reflector,
    "random_reflectors": build_random_reflectors,
    "bare_room": build_bare_room,
    "bare_room_reflectors": build_bare_room_reflectors,   # appended: earlier kinds keep their seeds
    "bare_hall_high": build_bare_hall_high,
    "bare_hall_high_reflectors": build_bare_hall_high_reflectors,
}

__all__ = ["SCENE_BUILDERS", "SceneFunction"]
