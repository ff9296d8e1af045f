"""Synthetic training data: procedural scenes ray-traced as labelled terrestrial LiDAR scans.

    from model.synth import generate_scan, write_3drn
    scan = generate_scan("street", seed=0)          # points, labels (1 = virtual), intensity
    write_3drn(scan, "out/street_0000")             # out/street_0000.npy (N x 4), .intensity.npy, .json

See docs/SYNTHETIC_DATA.md for the physics and every parameter.
"""
from model.synth.base_scene import BaseGeometry, from_base, load_base
from model.synth.generate import (BASE_KIND, SCENE_KINDS, SynthScan, build_scene, generate_scan,
                                  generate_scan_from_base, simulate)
from model.synth.materials import Behaviour, Material, random_palette, standard_palette
from model.synth.scanner import ScannerParams, ScannerRanges, pulse_directions, randomize
from model.synth.scene import Scene, SceneBuilder
from model.synth.writer import read_3drn, write_3drn

__all__ = [
    "BASE_KIND", "SCENE_KINDS", "BaseGeometry", "Behaviour", "Material", "ScannerParams",
    "ScannerRanges", "Scene", "SceneBuilder", "SynthScan", "build_scene", "from_base",
    "generate_scan", "generate_scan_from_base", "load_base", "pulse_directions", "randomize",
    "random_palette", "read_3drn", "simulate", "standard_palette", "write_3drn",
]
