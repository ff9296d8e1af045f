"""bench.ablations: the variants of what the cpu preset gives up for speed, and the fit figures."""
import numpy as np
import torch

from bench.ablations import VARIANTS, run_variant
from model.network import NetworkConfig
from tests.conftest import mirror_room


def test_the_resolution_variants_change_only_what_they_name():
    cpu = NetworkConfig.preset("cpu")
    _, stride = VARIANTS["blocks at the map's resolution (stem stride 1)"]
    _, group = VARIANTS["one token a layer (layer group 1)"]
    full = NetworkConfig.preset("cpu", **stride)
    single = NetworkConfig.preset("cpu", **group)
    assert (cpu.path_levels[0], full.path_levels[0]) == (1, 0) and full.tokens == cpu.tokens
    assert (cpu.tokens, single.tokens) == (8, 32) and single.path_levels == cpu.path_levels
    assert full.channels == single.channels == cpu.channels


def test_a_variant_is_scored_on_the_scans_it_trained_on_when_asked(tmp_path):
    paths = []
    for seed in (0, 1):
        points, labels = mirror_room(seed)
        path = tmp_path / f"room_{seed:06d}.npy"
        np.save(path, np.column_stack([points, labels]).astype(np.float32))
        paths.append(path)
    torch.manual_seed(0)
    result = run_variant("blocks at the map's resolution (stem stride 1)",
                         *VARIANTS["blocks at the map's resolution (stem stride 1)"], 0, paths[:1], paths[1:],
                         2, "geometric", lambda message: None, fit_paths=paths[:1])
    fit = result["fit_nearest_sampled"]
    assert fit["points"] == len(np.load(paths[0])) and fit["virtual"] == int(np.load(paths[0])[:, 3].sum())
    assert result["nearest_sampled"]["points"] == len(np.load(paths[1]))
    assert "fit_nearest_sampled" not in run_variant("ray-path-aware (ours)", *VARIANTS["ray-path-aware (ours)"], 0,
                                                    paths[:1], paths[1:], 1, "geometric", lambda message: None)
