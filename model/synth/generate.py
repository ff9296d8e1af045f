"""One labelled synthetic scan: build (or load) a scene, draw the scanner, trace, form echoes.

Every random choice comes from numpy Generators seeded by (seed, kind): the scene, the scanner and
the tracing noise each have their own stream, so the same (kind, seed) gives the same scan.
"""
from __future__ import annotations

import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.synth.base_scene import BaseGeometry, from_base, load_base
from model.synth.echoes import form_echoes
from model.synth.materials import random_palette
from model.synth.raytrace import trace_pulses
from model.synth.scanner import ScannerParams, ScannerRanges, pulse_directions, randomize
from model.synth.scene import Scene
from model.synth.scenes import SCENE_BUILDERS

SCENE_KINDS: tuple[str, ...] = tuple(SCENE_BUILDERS)
BASE_KIND = "from_base"


@dataclass(frozen=True)
class SynthScan:
    """A labelled scan in its sensor frame (scanner at the origin).

    points (N, 3) float32; labels (N,) uint8, 1 = virtual, 0 = real; intensity (N,) float32;
    pulse (N,) int32: the pulse's index in the scanner grid, row-major (elevation row, azimuth
    column, see `ScannerParams.grid_shape`); echo (N,) uint8: echo number within the pulse;
    echo_virtual_share (N,) float32: the share of the echo's energy that came from virtual returns,
    strictly between 0 and 1 where the receiver merged a real return and a ghost into one echo
    (its label is the larger share's). Not written to the files: bench modules regenerate it.
    """

    points: np.ndarray
    labels: np.ndarray
    intensity: np.ndarray
    pulse: np.ndarray
    echo: np.ndarray
    echo_virtual_share: np.ndarray
    kind: str
    seed: int
    scanner: ScannerParams
    triangle_count: int
    source: str | None = None   # the base scene's file name (from_base scans only)
    seconds: float = 0.0        # wall time of generation (not written: output files stay byte-identical)

    @property
    def virtual_count(self) -> int:
        return int(self.labels.sum())

    @property
    def virtual_share(self) -> float:
        return self.virtual_count / max(len(self.labels), 1)

    def __len__(self) -> int:
        return int(len(self.labels))


def random_streams(kind: str, seed: int) -> tuple[np.random.Generator, ...]:
    """Independent generators for (scene, scanner, trace) of one (kind, seed)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ScanInputError(f"seed must be a non-negative integer, got {seed!r}")
    sequence = np.random.SeedSequence([int(seed), zlib.crc32(kind.encode("utf-8"))])
    return tuple(np.random.default_rng(child) for child in sequence.spawn(3))


def simulate(scene: Scene, scanner: ScannerParams, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Trace `scene` with `scanner`: points, labels, intensity, pulse, echo arrays."""
    directions = pulse_directions(scanner, rng)
    returns = trace_pulses(scene.raycaster(), scene.material_index, scene.material_arrays(),
                           directions, scanner, rng)
    echoes = form_echoes(returns, scanner, rng)
    points = directions[echoes.pulse] * echoes.range[:, None]
    return {"points": points.astype(np.float32), "labels": echoes.label.astype(np.uint8),
            "intensity": echoes.intensity.astype(np.float32), "pulse": echoes.pulse.astype(np.int32),
            "echo": echoes.echo.astype(np.uint8), "echo_virtual_share": echoes.virtual_share}


def _scanner_for(rng: np.random.Generator, scanner: ScannerParams | None, randomize_scanner: bool,
                 ranges: ScannerRanges | None) -> ScannerParams:
    if randomize_scanner:
        return randomize(rng, scanner, ranges)
    return scanner or ScannerParams()


def generate_scan(kind: str, seed: int, scanner: ScannerParams | None = None,
                  randomize_scanner: bool = True, ranges: ScannerRanges | None = None) -> SynthScan:
    """A labelled scan of a procedural scene `kind` (one of SCENE_KINDS).

    randomize_scanner: draw the angular step, jitter, noise, echo separation and detection
    threshold from `ranges` (default ScannerRanges()), keeping the other fields of `scanner`;
    False uses `scanner` (default ScannerParams()) exactly.
    """
    if kind not in SCENE_BUILDERS:
        raise ScanInputError(f"unknown scene kind {kind!r}; choose from {', '.join(SCENE_KINDS)} "
                             f"(or give a base scene for {BASE_KIND!r})")
    start = time.perf_counter()
    scene_rng, scanner_rng, trace_rng = random_streams(kind, seed)
    scene = _procedural_scene(kind, scene_rng)
    params = _scanner_for(scanner_rng, scanner, randomize_scanner, ranges)
    arrays = simulate(scene, params, trace_rng)
    return SynthScan(**arrays, kind=kind, seed=int(seed), scanner=params,
                     triangle_count=scene.triangle_count, seconds=time.perf_counter() - start)


def generate_scan_from_base(base: BaseGeometry | str | Path, seed: int, scanner: ScannerParams | None = None,
                            randomize_scanner: bool = True, ranges: ScannerRanges | None = None) -> SynthScan:
    """A labelled scan of a user's base scene with random reflectors inserted (the paper's way).

    `base` is a PLY path or a `load_base` result (load once when making many scans of one base).
    """
    start = time.perf_counter()
    if not isinstance(base, BaseGeometry):
        base = load_base(base)
    scene_rng, scanner_rng, trace_rng = random_streams(BASE_KIND, seed)
    scene = from_base(base, scene_rng, random_palette(scene_rng))
    params = _scanner_for(scanner_rng, scanner, randomize_scanner, ranges)
    arrays = simulate(scene, params, trace_rng)
    return SynthScan(**arrays, kind=BASE_KIND, seed=int(seed), scanner=params,
                     triangle_count=scene.triangle_count, source=base.source,
                     seconds=time.perf_counter() - start)


def build_scene(kind: str, seed: int) -> Scene:
    """The scene `generate_scan(kind, seed)` traces (for inspection, e.g. `scene.to_open3d()`)."""
    if kind not in SCENE_BUILDERS:
        raise ScanInputError(f"unknown scene kind {kind!r}; choose from {', '.join(SCENE_KINDS)}")
    return _procedural_scene(kind, random_streams(kind, seed)[0])


def _procedural_scene(kind: str, rng: np.random.Generator) -> Scene:
    """Scene `kind` with a jittered material table, turned by a random yaw about the scanner."""
    scene = SCENE_BUILDERS[kind](rng, random_palette(rng))
    return scene.rotated(float(rng.uniform(0.0, 2.0 * np.pi)))
