"""Sparse vs dense Ray-Path-Aware Attention on CPU: forward and forward+backward time, peak memory.

    .venv/bin/python -m bench.attention_bench [--repeats N] [--budget-s S] [--threads T]

Prints a markdown table (docs/perf_attention.md keeps the latest one). Times are medians over up to
--repeats runs, stopping early once --budget-s is spent on one measurement, so the multi-second
dense runs stay affordable; the n column says how many runs each median has. The PathCSR (and its
transpose) is built outside the timings: the network builds it once per level for all blocks.
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch

from bench.proc_status import status_kb
from model.path_attention import dense_path_attention, keys_to_csr, sparse_path_attention

NONEMPTY_FRACTION = 0.25  # share of pixels with a reflection path
WINDOW = (8, 32)  # keys lie within +-8 rows and +-32 columns of their query: paths are local curves


@dataclass(frozen=True)
class Case:
    name: str
    height: int
    width: int
    keys_per_row: int
    heads: int
    dim: int

    @property
    def pixels(self) -> int:
        return self.height * self.width


CASES = (
    Case("full level 256x512", 256, 512, keys_per_row=32, heads=32, dim=8),
    Case("1/4 level 128x256", 128, 256, keys_per_row=32, heads=32, dim=16),
)


@dataclass(frozen=True)
class Measurement:
    median_ms: float
    runs: int
    peak_mb: float


def path_keys(case: Case, gen: torch.Generator) -> torch.Tensor:
    """Padded keys (P, K): a quarter of the pixels get K distinct pixels of a window around them."""
    rows = torch.randperm(case.pixels, generator=gen)[: int(case.pixels * NONEMPTY_FRACTION)]
    dv_max, du_max = WINDOW
    cells = (2 * dv_max + 1) * (2 * du_max + 1)
    # K distinct window cells per row: the top-K of random scores is a sample without replacement.
    cell = torch.rand(rows.numel(), cells, generator=gen).topk(case.keys_per_row, dim=1).indices
    dv, du = cell // (2 * du_max + 1) - dv_max, cell % (2 * du_max + 1) - du_max
    v = (rows[:, None] // case.width + dv).clamp(0, case.height - 1)  # clamped at the poles
    u = (rows[:, None] % case.width + du) % case.width  # the ERP image wraps around in azimuth
    keys = torch.full((case.pixels, case.keys_per_row), -1)
    keys[rows] = v * case.width + u
    return keys


def measure(run: Callable[[], object], repeats: int, budget_s: float) -> Measurement:
    """Median wall time of `run`, and the peak resident memory its first run adds."""
    base_kb = _reset_peak_rss()
    times = [_seconds(run)]
    peak_mb = (status_kb("VmHWM") - base_kb) / 1024
    while len(times) < repeats and sum(times) < budget_s:
        times.append(_seconds(run))
    return Measurement(statistics.median(times) * 1e3, len(times), peak_mb)


def _seconds(run: Callable[[], object]) -> float:
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


def _reset_peak_rss() -> int:
    """Returns the current RSS in kB after resetting the kernel's high-water mark to it.

    Freed memory is first handed back to the OS (malloc_trim), so a run cannot reuse pages an
    earlier run left resident and look cheaper than it is.
    """
    gc.collect()
    ctypes.CDLL("libc.so.6").malloc_trim(0)
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # 5 = reset the peak RSS (VmHWM)
    return status_kb("VmRSS")


# Peak memory of the dense reference in gathered (P, K, Hh, d) tensors, measured at P=16384:
# the forward holds the gathered K and V, the backward adds their gradients.
DENSE_PEAK_GATHERS = {"forward": 2.5, "forward+backward": 3.5}


def dense_fits(case: Case, stage: str, dtype: torch.dtype) -> bool:
    """Whether the dense reference's `stage` fits in the RAM available now (the machine is shared)."""
    gather_kb = case.pixels * case.keys_per_row * case.heads * case.dim * dtype.itemsize / 1024
    with open("/proc/meminfo") as f:
        available_kb = next(int(line.split()[1]) for line in f if line.startswith("MemAvailable:"))
    return DENSE_PEAK_GATHERS[stage] * gather_kb < 0.85 * available_kb


def bench_case(case: Case, repeats: int, budget_s: float) -> tuple[list[str], str]:
    """The case's two table rows (forward, forward+backward) and a note on it."""
    gen = torch.Generator().manual_seed(0)
    dtype = torch.float32
    keys = path_keys(case, gen)
    start = time.perf_counter()
    csr = keys_to_csr(keys)
    csr.transposed  # cached on the PathCSR, like in the network
    build_ms = (time.perf_counter() - start) * 1e3
    shape = (case.pixels, case.heads, case.dim)
    q, k, v = (torch.randn(shape, dtype=dtype, generator=gen).requires_grad_() for _ in range(3))
    grad_out = torch.randn(shape, dtype=dtype, generator=gen)

    implementations = {"sparse": (sparse_path_attention, csr), "dense": (dense_path_attention, keys)}
    results: dict[tuple[str, str], Measurement] = {}
    outputs: dict[str, torch.Tensor] = {}
    for name, (attention, pattern) in implementations.items():

        def forward() -> None:
            with torch.no_grad():
                outputs[name] = attention(q, k, v, pattern)

        def forward_backward() -> None:
            torch.autograd.grad(attention(q, k, v, pattern), (q, k, v), grad_out)

        for stage, run in (("forward", forward), ("forward+backward", forward_backward)):
            if name == "sparse" or dense_fits(case, stage, dtype):
                results[name, stage] = measure(run, repeats, budget_s)

    label = f"{case.name}: P={case.pixels}, E={csr.num_edges}, Hh={case.heads}, d={case.dim}"
    rows = []
    for stage in ("forward", "forward+backward"):
        sparse = results["sparse", stage]
        dense = results.get(("dense", stage))
        cells = [label, stage, f"{sparse.median_ms:.0f} (n={sparse.runs})"]
        if dense:
            speedup = dense.median_ms / sparse.median_ms
            cells += [f"{dense.median_ms:.0f} (n={dense.runs})", f"{speedup:.1f}x"]
        else:
            cells += ["skipped: not enough free RAM", "-"]
        cells += [f"{sparse.peak_mb:.0f}", f"{dense.peak_mb:.0f}" if dense else "-"]
        rows.append("| " + " | ".join(cells) + " |")
    note = f"{case.name}: PathCSR + transpose built in {build_ms:.0f} ms"
    if "dense" in outputs:
        note += f"; forward max |sparse - dense| = {(outputs['sparse'] - outputs['dense']).abs().max():.1e}"
    return rows, note


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per median (at most)")
    parser.add_argument("--budget-s", type=float, default=10.0, help="stop repeating after this long")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default: the target's 2 cores)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    # The load average is printed because other work on a shared machine skews every number.
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, float32, load average {load}\n")
    print("| case | pass | sparse ms | dense ms | speed-up | sparse peak MB | dense peak MB |")
    print("|---|---|---|---|---|---|---|")
    notes = []
    for case in CASES:
        rows, note = bench_case(case, args.repeats, args.budget_s)
        print("\n".join(rows), flush=True)
        notes.append(note)
    print("\n" + "\n".join(f"- {note}" for note in notes))
    print(f"- load average after: {', '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
