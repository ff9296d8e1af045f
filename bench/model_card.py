"""The facts of a model file as markdown: settings, data, training curve, validation figures.

    .venv/bin/python -m bench.model_card [MODEL ...]   (default: the installed model)

docs/MODEL_CARD.md is written from this output plus the test figures of `vpr evaluate`.
"""
from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

from model.checkpoint import load_bundle
from model.synth.writer import scan_kind


def kinds(names: list[str]) -> str:
    counts = Counter(scan_kind(name) for name in names)
    return ", ".join(f"{kind} {n}" for kind, n in sorted(counts.items()))


def card(path: Path | None) -> str:
    bundle = load_bundle(path)
    meta, net = bundle.metadata, bundle.network.config
    params = sum(p.numel() for p in bundle.network.parameters())
    head = sum(p.numel() for p in bundle.refinement.parameters()) if bundle.refinement else 0
    lines = [f"### {bundle.name} (sha256 {bundle.sha256[:12]})", "",
             f"- network: preset `{net.name}`, channels {list(net.channels)}, layer group {net.layer_group}, "
             f"stem stride {net.stem_stride}, attention `{net.attention}`; {params:,} parameters",
             f"- refinement head: {head:,} parameters" if head else "- refinement head: none",
             f"- map: {bundle.pipeline.height} x {bundle.pipeline.width}, L = {bundle.pipeline.num_layers} "
             f"({bundle.pipeline.layer_scheme}, d_i = {bundle.pipeline.ref_dists[0]:.1f} ... "
             f"{bundle.pipeline.ref_dists[-1]:.0f} m), "
             f"normals `{bundle.pipeline.normals}`, unprojection `{bundle.pipeline.unprojection}`, "
             f"threshold {bundle.pipeline.threshold}",
             f"- training scans ({len(meta.get('train_scans', []))}): {kinds(meta.get('train_scans', []))}",
             f"- refinement scans ({len(meta.get('refine_scans', []))}): {kinds(meta.get('refine_scans', []))}",
             f"- validation scans ({len(meta.get('val_scans', []))}): {kinds(meta.get('val_scans', []))}",
             f"- steps: {meta.get('steps')}; wall time {meta.get('seconds', 0) / 60:.0f} min", "",
             "| step | train loss | val precision | val recall | val F1 |", "|---|---|---|---|---|"]
    for entry in meta.get("history", []):
        lines.append(f"| {entry['step']} | {entry['loss']:.4f} | {entry.get('precision', float('nan')):.3f} | "
                     f"{entry.get('recall', float('nan')):.3f} | {entry.get('f1', float('nan')):.3f} |")
    if "validation" in meta:
        lines += ["", "| validation, pooled | precision | recall | F1 | real points removed |", "|---|---|---|---|---|"]
        for rule, m in meta["validation"].items():
            lines.append(f"| {rule} | {m['precision']:.3f} | {m['recall']:.3f} | {m['f1']:.3f} | "
                         f"{100 * m['real_removed_share']:.2f} % |")
    return "\n".join(lines)


if __name__ == "__main__":
    paths = [Path(p) for p in sys.argv[1:]] or [None]
    print("\n\n".join(card(p) for p in paths))
