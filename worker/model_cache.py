"""The model, loaded once per worker process (not once per job), and torch's threads set to the
cores that process owns."""
from __future__ import annotations

import os
from functools import lru_cache

from services.settings import Settings


@lru_cache(maxsize=2)
def _load(model_path: str):
    from model.checkpoint import load_bundle

    return load_bundle(model_path or None)


def bundle_for(settings: Settings):
    return _load(settings.model_path)


def bundle_for_job(settings: Settings, options: dict):
    """The worker's model as the job's options ask: its own rule, or `options["rule"]` (a
    ScanInputError, failing the job as bad input, when the model cannot follow that rule)."""
    bundle = bundle_for(settings)
    if options.get("rule"):
        bundle = bundle.with_rule(options["rule"], options.get("threshold"))
    return bundle


def set_threads(settings: Settings, processes: int = 1) -> int:
    """settings.worker_threads, or this process's share of the cores it may run on."""
    from model.clean import set_cpu_threads

    threads = settings.worker_threads or max(1, len(os.sched_getaffinity(0)) // max(1, processes))
    set_cpu_threads(threads)
    return threads
