"""Seconds of the refinement head's MLP per 64k points, by width and activation (weights do not
change the cost, so the heads are untrained).

    .venv/bin/python -m bench.head_cost [--widths 48,64,128] [--features 59]

Best of 15 calls (after one unmeasured) on 65,536 random rows, torch with this process's cores. Run it on a quiet
machine: beside other work the figures double and the ratios move.
"""
from __future__ import annotations

import argparse
import time

import torch

from model.clean import set_cpu_threads
from model.refinement import ACTIVATIONS, RefinementHead


def best_seconds(call, repeats: int = 15) -> float:
    call()   # the first call allocates and starts torch's threads
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--widths", default="48,64,128")
    parser.add_argument("--features", type=int, default=59, help="inputs per point (v5's head: 59)")
    args = parser.parse_args()
    set_cpu_threads()
    rows = torch.randn(1 << 16, args.features)
    print(f"torch threads: {torch.get_num_threads()}\n")
    print("| width | " + " | ".join(ACTIVATIONS) + " |\n|---|" + "---|" * len(ACTIVATIONS))
    with torch.inference_mode():
        for width in (int(w) for w in args.widths.split(",")):
            cells = []
            for activation in ACTIVATIONS:
                head = RefinementHead(args.features, hidden=width, activation=activation).eval()
                cells.append(f"{best_seconds(lambda: head(rows)):.4f} s")
            print(f"| {width} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
