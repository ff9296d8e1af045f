"""What a model file says about itself, read without torch.

A model file is a torch archive (model/checkpoint.py) whose payload is a dict: settings as plain
values, weights as tensors. `vpr clean` needs the settings before anything else (the map's size,
layers, normals and paths), and torch's import takes 1.4-2.4 s on two cores; reading the
settings without it lets the scan be read and projected while torch is imported in another
thread (model/bundle_loader.py). The archive's data.pkl is unpickled with every tensor left out:
the tensors' storages are persistent ids (torch.load resolves them from the archive's other
records) and the classes that rebuild them are replaced by a placeholder. Only the few classes a
vpr payload holds are allowed, as torch.load(weights_only=True) allows only its own, so a
hostile file runs no code here either.
"""
from __future__ import annotations

import collections
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path

from model.config import PipelineConfig
from model.network_config import NetworkConfig

FORMAT = "vpr-model/1"
# A file with more than one head set (model/checkpoint.py, HeadSet): a vpr that knows only FORMAT
# would judge with the first set alone, so such files say they need this one.
FORMAT_HEAD_SETS = "vpr-model/2"
FORMATS = (FORMAT, FORMAT_HEAD_SETS)
DEFAULT_MODEL = Path(__file__).resolve().parent / "weights" / "default.pt"

# Classes other than torch's that a payload pickles: state dicts are OrderedDicts.
_ALLOWED = {("collections", "OrderedDict"): collections.OrderedDict}


@dataclass(frozen=True)
class ModelHeader:
    """A model file's settings: enough to prepare a scan's map before the weights are loaded."""

    name: str
    pipeline: PipelineConfig
    network: NetworkConfig
    reads_intensity: bool      # it has a head that reads a scan's intensity (ModelBundle.reads_intensity)

    @property
    def path_levels(self) -> list[int]:
        return self.network.path_levels


class _LeftOut:
    """What a tensor (or any torch object) of the payload becomes: nothing, attributes accepted."""


def _left_out(*args, **kwargs) -> _LeftOut:
    return _LeftOut()


class _SettingsUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if module == "torch" or module.startswith("torch."):
            return _left_out
        if (module, name) in _ALLOWED:
            return _ALLOWED[(module, name)]
        raise pickle.UnpicklingError(f"{module}.{name} is not part of a vpr model file")

    def persistent_load(self, pid):
        return None


def header_of(payload: dict) -> ModelHeader:
    """The settings of a vpr payload (torch.load's, or the tensor-free one read_header unpickles)."""
    head_sets = [payload, *payload.get("more_heads", [])]
    return ModelHeader(
        name=str(payload["name"]), pipeline=PipelineConfig(**payload["pipeline"]),
        network=NetworkConfig(**payload["network_config"]),
        reads_intensity=any(heads.get("vote_intensity") is not None or heads.get("refinement_intensity") is not None
                            for heads in head_sets))


def read_header(path: Path) -> ModelHeader | None:
    """The settings of the model file at `path`, or None where it cannot be read so (not a file,
    not a torch archive, not a vpr payload): load_bundle then says what is wrong with it."""
    try:
        with zipfile.ZipFile(path) as archive:
            names = [n for n in archive.namelist() if n == "data.pkl" or n.endswith("/data.pkl")]
            if len(names) != 1:
                return None
            with archive.open(names[0]) as handle:
                payload = _SettingsUnpickler(handle).load()
        if not isinstance(payload, dict) or payload.get("format") not in FORMATS:
            return None
        return header_of(payload)
    except (OSError, zipfile.BadZipFile, pickle.UnpicklingError, EOFError, KeyError, TypeError, ValueError,
            AttributeError, IndexError):
        return None
