"""Where the shipped model's errors are: real points removed and ghosts kept, by echo number.

    .venv/bin/python -m bench.error_breakdown --seeds 1000-1003 [--kinds office,street]
    .venv/bin/python -m bench.error_breakdown --kinds random_reflectors --seeds 1000-1007 --check data/rr_test
    .venv/bin/python -m bench.error_breakdown --base ../shared/fixtures/real/pumpAVisualReferenceImage.e57 \
        --seeds 2000-2011 --check data/base_pump     # `vpr synth --base` scans of a real scan

Regenerates the held-out test scans (`vpr synth` is deterministic, so they are the files of
data/test, checked point for point) to get what the files do not store: each return's echo
number within its pulse. A real return after the first one is light that went through glass (a
transmitted return); a ghost is never a first return unless the reflector gave no surface
return. The split says whether the false positives are the hard case the method exists for (a
real room seen through a window, against its reflection) or something else. Each scan is judged
as `vpr clean` judges it: its intensity read (`--no-intensity`: by geometry alone), with the
model's region gate.
"""
from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

from model.checkpoint import load_bundle
from model.clean import clean_points, set_cpu_threads
from model.synth import BASE_KIND, generate_scan, generate_scan_from_base, load_base
from model.synth.writer import scan_stem

REFLECTOR_KINDS = "street,office,plaza,plant_room"


def seed_range(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def checked(scan, check: Path):
    """`scan` (regenerated), after making sure it is the file of `check` with its name, if there is one."""
    stored = check / f"{scan_stem(scan.kind, scan.seed)}.npy"
    if stored.exists() and not np.array_equal(np.load(stored)[:, :3], scan.points):
        raise SystemExit(f"{stored} is not the scan the generator gives for {scan.kind} seed {scan.seed}")
    return scan


def add_regeneration_arguments(parser: argparse.ArgumentParser) -> None:
    """--kinds, --seeds, --check and --model: which held-out scans to regenerate, and judge with what."""
    parser.add_argument("--kinds", default=REFLECTOR_KINDS)
    parser.add_argument("--seeds", type=seed_range, default=seed_range("1000-1003"))
    parser.add_argument("--check", type=Path, default=Path("data/test"),
                        help="directory whose files the regenerated scans must equal (skipped if absent)")
    parser.add_argument("--model", type=Path)


def main() -> None:
    parser = argparse.ArgumentParser()
    add_regeneration_arguments(parser)
    parser.add_argument("--base", type=Path, help="scans of this base scene (as `vpr synth --base`) instead of --kinds")
    parser.add_argument("--no-intensity", action="store_true", help="judge by geometry alone")
    args = parser.parse_args()
    set_cpu_threads()
    bundle = load_bundle(args.model).eval()
    if args.base:
        base = load_base(args.base)
        args.kinds = BASE_KIND
    # (kind, class, first-or-later) -> [points, errors]
    table: dict[tuple, list[int]] = defaultdict(lambda: [0, 0])
    for kind in args.kinds.split(","):
        for seed in args.seeds:
            scan = checked(generate_scan_from_base(base, seed) if args.base else generate_scan(kind, seed), args.check)
            intensity = None if args.no_intensity else scan.intensity
            labels = clean_points(scan.points, bundle, intensity=intensity).labels.astype(bool)
            virtual = scan.labels.astype(bool)
            later = scan.echo > 0
            for cls, members in (("real", ~virtual), ("virtual", virtual)):
                wrong = labels != virtual
                for echo_name, echo_mask in (("first return", ~later), ("later return", later)):
                    cell = table[(kind, cls, echo_name)]
                    cell[0] += int((members & echo_mask).sum())
                    cell[1] += int((members & echo_mask & wrong).sum())
    print(f"Model {bundle.name} ({bundle.pipeline.unprojection}, threshold {bundle.pipeline.threshold}, "
          f"{'geometry alone' if args.no_intensity else 'intensity read'}); "
          f"seeds {args.seeds[0]}-{args.seeds[-1]}. Errors are real points removed (false positives) and "
          "ghosts kept (false negatives).\n")
    print("| kind | real first returns: removed | real later returns (through glass): removed | "
          "ghosts as later returns: kept | ghosts as first returns: kept | false positives that are later returns |")
    print("|---|---|---|---|---|---|")
    for kind in args.kinds.split(","):
        rf, rl = table[(kind, "real", "first return")], table[(kind, "real", "later return")]
        vl, vf = table[(kind, "virtual", "later return")], table[(kind, "virtual", "first return")]
        share = lambda c: f"{c[1]:,} of {c[0]:,} ({c[1] / c[0]:.1%})" if c[0] else "-"   # noqa: E731
        fp = rf[1] + rl[1]
        through_glass = f"{rl[1] / fp:.0%}" if fp else "-"
        print(f"| {kind} | {share(rf)} | {share(rl)} | {share(vl)} | {share(vf)} | {through_glass} |")


if __name__ == "__main__":
    main()
