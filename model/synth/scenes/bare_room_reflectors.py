"""`bare_room_reflectors`: a `bare_room` (an empty room, corridor or hall) given 1-4 random
planar reflectors standing free where the scanner sees them (`reflector_placement`);
`bare_hall_high_reflectors`: the same for a `bare_hall_high` (a tall hall scanned from 4-8 m up).

Bare rooms alone teach a model that a lone flat surface in an open room is real: trained on
them and on nothing like them with glass, it kept bare walls but missed most free-standing
panes in a real plant room's geometry (docs/RESULTS.md, "Rooms"). The same rooms with
panes, mirrors and water sheets in them keep both lessons in one scene: the walls facing each
other are real, the copy of a wall behind a pane is not. The high halls get their counterpart
for the same reason: with reflector-free high halls alone among its scans, a stage-9 network
learnt the halls' far floors and scored lower on rooms with reflectors (docs/RESULTS.md,
"Stage 9 again, with the high halls").
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from model.synth.materials import Material
from model.synth.reflector_placement import insert_reflectors
from model.synth.scene import Scene
from model.synth.scenes.bare_room import build_bare_hall_high, build_bare_room


def build_bare_room_reflectors(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    room = replace(build_bare_room(rng, palette), kind="bare_room_reflectors")
    return insert_reflectors(room, rng, palette)


def build_bare_hall_high_reflectors(rng: np.random.Generator, palette: dict[str, Material]) -> Scene:
    hall = replace(build_bare_hall_high(rng, palette), kind="bare_hall_high_reflectors")
    return insert_reflectors(hall, rng, palette)
