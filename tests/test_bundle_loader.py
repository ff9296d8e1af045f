"""A model's settings read without torch, and the model loaded beside the scan's preparation."""
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from model.bundle_loader import BackgroundBundle
from model.checkpoint import load_bundle
from model.clean import clean_points
from model.errors import ScanInputError
from model.model_file import read_header
from tests.conftest import mirror_room

SHIPPED = Path(__file__).resolve().parents[1] / "model" / "weights"


@pytest.mark.parametrize("name", ["default.pt", "v14.pt"])
def test_header_holds_what_the_loaded_shipped_model_has(name):
    header, bundle = read_header(SHIPPED / name), load_bundle(SHIPPED / name)
    assert header.name == bundle.name
    assert header.pipeline == bundle.pipeline
    assert header.network == bundle.network.config
    assert header.path_levels == bundle.path_levels
    assert header.reads_intensity == bundle.reads_intensity()


def test_header_of_a_model_without_intensity_heads(plumbing_model):
    header = read_header(plumbing_model)
    assert header.name == "untrained-plumbing-fixture"
    assert (header.pipeline.height, header.pipeline.width) == (64, 128)
    assert header.reads_intensity is False


def test_files_that_are_no_vpr_model_have_no_header(tmp_path):
    text = tmp_path / "notes.pt"
    text.write_text("not a model")
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)          # a torch file, not ours
    empty = tmp_path / "empty.pt"
    with zipfile.ZipFile(empty, "w") as archive:
        archive.writestr("x/byteorder", "little")
    assert read_header(text) is None
    assert read_header(other) is None
    assert read_header(empty) is None
    assert read_header(tmp_path / "absent.pt") is None


def test_a_pickle_naming_other_classes_is_refused_without_running_them(tmp_path):
    marker = tmp_path / "ran"

    class Hostile:
        def __reduce__(self):
            return (Path.touch, (marker,))

    hostile = tmp_path / "hostile.pt"
    with zipfile.ZipFile(hostile, "w") as archive:
        archive.writestr("hostile/data.pkl", pickle.dumps({"format": "vpr-model/1", "x": Hostile()}))
    assert read_header(hostile) is None
    assert not marker.exists()


def test_reading_the_settings_and_preparing_a_map_import_no_torch(plumbing_model):
    code = (
        "import sys, numpy as np\n"
        "from model.model_file import read_header\n"
        "from model.prepare import prepare\n"
        "import model.clean, model.bundle_loader, model.scan_io\n"
        f"header = read_header({str(plumbing_model)!r})\n"
        "points = np.random.default_rng(0).uniform(-5, 5, (2000, 3))\n"
        "prepare(points, header.pipeline, header.path_levels)\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                            cwd=Path(__file__).resolve().parents[1])
    assert result.returncode == 0, result.stderr


def test_a_model_loading_in_the_background_judges_as_the_loaded_one():
    points, _ = mirror_room()
    loaded = load_bundle(SHIPPED / "default.pt")
    pending = BackgroundBundle(SHIPPED / "default.pt")
    expected = clean_points(points, loaded)
    judged = clean_points(points, pending)
    np.testing.assert_array_equal(judged.scores, expected.scores)
    assert judged.threshold == expected.threshold
    assert pending.ready().sha256 == loaded.sha256


def test_a_rule_is_applied_and_a_bad_one_refused_before_the_scan_is_read(plumbing_model):
    bundle = BackgroundBundle(SHIPPED / "default.pt", rule="eq5", threshold=0.6)
    assert bundle.preparation.unprojection == "eq5" and bundle.ready().pipeline.threshold == 0.6
    with pytest.raises(ScanInputError, match="no vote head"):
        BackgroundBundle(plumbing_model, rule="voted")


def test_a_missing_or_unreadable_model_file_fails_at_once(tmp_path):
    with pytest.raises(FileNotFoundError):
        BackgroundBundle(tmp_path / "absent.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model")
    with pytest.raises(ScanInputError, match="not a readable vpr model file"):
        BackgroundBundle(bad)
