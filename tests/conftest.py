"""Shared fixtures: small scans, a model file for the command-line plumbing, the real files."""
pytest_plugins = ["tests.service_fixtures"]
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from model.checkpoint import ModelBundle, save_bundle
from model.config import PipelineConfig
from model.network import NetworkConfig, VirtualPointNet


def real_fixtures_dir() -> Path:
    """The files other tools wrote (../shared/fixtures/real beside the checkout on these machines).

    VPR_REAL_FIXTURES overrides; otherwise the first `shared/fixtures/real` above the checkout, then
    the workplace's /work/shared. Missing files are a failure, not a skip: they are part of the suite.
    """
    if os.environ.get("VPR_REAL_FIXTURES"):
        return Path(os.environ["VPR_REAL_FIXTURES"])
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / "shared" / "fixtures" / "real"
        if candidate.is_dir():
            return candidate
    return Path("/work/shared/fixtures/real")


def mirror_room(seed: int = 0, n_box: int = 4000, n_wall: int = 6000) -> tuple[np.ndarray, np.ndarray]:
    """A room-sized scene: a mirror wall at x = 8, a box beside the scanner and the box's virtual
    copy behind the mirror, plus a floor. Returns points and per-point labels (1 = virtual)."""
    rng = np.random.default_rng(seed)
    wall = np.column_stack([np.full(n_wall, 8.0), rng.uniform(-4, 12, n_wall), rng.uniform(-2, 4, n_wall)])
    floor = np.column_stack([rng.uniform(-10, 10, 6000), rng.uniform(-10, 10, 6000), np.full(6000, -1.6)])
    box = rng.uniform([2.0, 5.0, -1.5], [4.0, 7.0, 1.5], size=(n_box, 3))
    virtual = box.copy()
    virtual[:, 0] = 16.0 - box[:, 0]
    points = np.concatenate([wall, floor, box, virtual])
    labels = np.concatenate([np.zeros(n_wall + 6000 + n_box), np.ones(n_box)]).astype(np.uint8)
    return points, labels


@pytest.fixture(scope="session")
def plumbing_model(tmp_path_factory) -> Path:
    """A model file with UNTRAINED weights: only for testing that files, labels and reports flow
    through `vpr clean` correctly. Nothing asserts the quality of its labels."""
    torch.manual_seed(0)
    network = VirtualPointNet(NetworkConfig.preset("cpu"))
    bundle = ModelBundle("untrained-plumbing-fixture", PipelineConfig(height=64, width=128, normals="gradient"),
                         network.eval())
    path = tmp_path_factory.mktemp("model") / "plumbing.pt"
    save_bundle(bundle, path)
    return path
