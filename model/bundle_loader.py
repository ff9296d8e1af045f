"""A model loaded in a thread while `vpr clean` reads and projects the scan.

torch's import is the largest single cost of a short `vpr clean`: 1.4-2.4 s on two cores, against
about 1 s for reading, projecting and preparing 1M points. Neither needs the other: the map is
built from the model file's settings (model/model_file.py reads them without torch) with numpy,
which releases the interpreter lock in its sorts and array loops, so the import runs beside it.
Measured on the 1M-point street (`docs/PERFORMANCE.md`): torch's import then the preparation took
2.50-2.75 s, the two side by side 1.87-2.14 s.

A BackgroundBundle stands in for a ModelBundle in model.clean, which reads only `preparation`,
`path_levels` and `reads_intensity()` before it calls `ready()`. Where the settings cannot be
read, or a rule is asked for (its threshold calibration is the loaded model's to check), it
loads at once, so that an error about the model comes before the scan is read, as it always did.
"""
from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from model.config import PipelineConfig
from model.model_file import DEFAULT_MODEL, ModelHeader, read_header


def _load(path: Path | None, rule: str | None, threshold: float | None):
    from model.checkpoint import load_bundle
    from model.clean import set_torch_threads

    set_torch_threads()
    bundle = load_bundle(path)
    return bundle.with_rule(rule, threshold) if rule else bundle


class BackgroundBundle:
    """`load_bundle(path)` (then `with_rule(rule, threshold)` where a rule is given) in a thread."""

    def __init__(self, path: Path | None = None, rule: str | None = None, threshold: float | None = None):
        self._header: ModelHeader | None = None if rule else read_header(DEFAULT_MODEL if path is None else Path(path))
        executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="vpr-model-load")
        self._future: Future = executor.submit(_load, path, rule, threshold)
        executor.shutdown(wait=False)
        if self._header is None:
            self.ready()     # raises here what load_bundle or with_rule has against the file or rule

    def ready(self):
        """The ModelBundle, once loaded (re-raises what the load raised)."""
        return self._future.result()

    @property
    def preparation(self) -> PipelineConfig:
        return self._header.pipeline if self._header is not None else self.ready().preparation

    @property
    def path_levels(self) -> list[int]:
        return self._header.path_levels if self._header is not None else self.ready().path_levels

    def reads_intensity(self) -> bool:
        return self._header.reads_intensity if self._header is not None else self.ready().reads_intensity()
