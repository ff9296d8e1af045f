"""Where a large scan's memory goes: the process's resident memory at the end and at the peak of
each stage of `clean_points`, in-process, on bench.pipeline_bench's street scan.

    .venv/bin/python -m bench.memory_stages [--millions 10] [--model PATH]

A thread reads VmRSS from /proc/self/status every few milliseconds; the stages are the progress
messages clean_points says, split further where the heads run (the refinement head, the vote, the
region gate). The whole `vpr clean` process adds the scan's reading and the outputs' writing on top
(its peak is `--report`'s peak_memory_mb). docs/PERFORMANCE.md keeps the latest table.
"""
from __future__ import annotations

import argparse
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from bench.proc_status import status_kb


def resident_mb() -> float:
    return status_kb("VmRSS") / 1024.0


class StageSampler:
    """Peak resident memory per named stage, sampled in a background thread."""

    def __init__(self, interval_s: float = 0.002):
        self.interval_s = interval_s
        self.stage = "start"
        self.peaks: dict[str, float] = {}
        self.ends: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            rss = resident_mb()
            self.peaks[self.stage] = max(self.peaks.get(self.stage, 0.0), rss)
            time.sleep(self.interval_s)

    def enter(self, stage: str) -> None:
        self.ends[self.stage] = resident_mb()
        self.stage = stage
        self.peaks.setdefault(stage, resident_mb())

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self.enter("done")
        self._stop.set()
        self._thread.join()


@contextmanager
def marking(sampler: StageSampler, module, name: str, stage: str):
    """Wraps module.name so each call enters `stage` first (the heads run inside one progress step)."""
    original = getattr(module, name)

    def wrapped(*args, **kwargs):
        sampler.enter(stage)
        return original(*args, **kwargs)

    setattr(module, name, wrapped)
    try:
        yield
    finally:
        setattr(module, name, original)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--millions", type=float, default=10.0)
    parser.add_argument("--model", type=Path, default=None, help="a model file (default: the installed one)")
    parser.add_argument("--file", type=Path, default=None,
                        help="read this scan file as `vpr clean` does (model.scan_io.read_scan, clean_scan: "
                             "its intensity where it has one) instead of generating the street")
    parser.add_argument("--intensity", action="store_true",
                        help="give the scan an intensity (uniform 12-bit values, seeded), so that the "
                             "intensity heads run, as on most real scans")
    args = parser.parse_args(argv)
    if args.file and args.intensity:
        parser.error("--intensity gives the generated street an intensity; a --file is read with its own")

    from bench.pipeline_bench import street_points
    from model.checkpoint import load_bundle
    from model.clean import clean_points, clean_scan, set_cpu_threads
    from model.scan_io import read_scan
    import model.clean as clean
    import model.ghost_regions as ghost_regions
    import model.inference as inference

    set_cpu_threads()
    bundle = load_bundle(args.model) if args.model else load_bundle()
    points = intensity = None
    if not args.file:
        # float64, as model.scan_io.read_scan gives every format's points to `vpr clean` and the worker.
        points = street_points(args.millions)
        release_freed_memory()   # the generator's float64 arrays: not the cleaning's
        if args.intensity:
            intensity = np.random.default_rng(0).integers(0, 4096, len(points)).astype(np.uint16)

    def cleaned(sampler: StageSampler):
        """(points cleaned, whether the intensity was read): the file as `vpr clean` reads it, or the street."""
        if args.file:
            sampler.enter("reading the file")
            scan = read_scan(args.file)
            return len(scan), clean_scan(scan, bundle, progress=sampler.enter).intensity_used
        return len(points), clean_points(points, bundle, progress=sampler.enter, intensity=intensity).intensity_used

    with StageSampler() as sampler, \
            marking(sampler, clean, "sorted_rank", "intensity ranks"), \
            marking(sampler, inference, "intensity_tables", "intensity tables"), \
            marking(sampler, inference, "refined_sorted_scores", "refinement head"), \
            marking(sampler, inference, "voted_sorted_scores", "vote"), \
            marking(sampler, ghost_regions, "gate_mapped_scores", "region gate"):
        sampler.enter("loaded")
        count, intensity_used = cleaned(sampler)
        sampler.enter("labels")
    print(f"{count / 1e6:.1f}M points, model {bundle.name}, intensity read: {intensity_used}")
    start = sampler.ends["loaded"]
    what = "read from the file" if args.file else f"the scan's {points.nbytes / 2**20:,.0f} MB"
    print(f"before cleaning (torch, the model; {what}): {start:,.0f} MB")
    print("| stage | peak RSS (MB) | peak over the start | at its end (MB) |\n|---|---|---|---|")
    for stage, peak in sampler.peaks.items():
        if stage not in ("start", "loaded", "done"):
            print(f"| {stage} | {peak:,.0f} | {peak - start:+,.0f} | {sampler.ends.get(stage, float('nan')):,.0f} |")


def release_freed_memory() -> None:
    """glibc's malloc_trim: hand back what freed arrays left in the heap, so the start is the same."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


if __name__ == "__main__":
    main()
