"""Expanding the file and directory arguments of the commands that read labelled scans."""
from __future__ import annotations

from pathlib import Path

LABELLED_SUFFIXES = (".npy", ".txt", ".xyz", ".ply", ".las", ".laz", ".pcd", ".e57")


# The validation groups the default model is chosen by (docs/MODEL_CARD.md, "How the default is
# chosen"): the ordinary kinds, free-standing reflectors, sector base scenes (one folder per base).
DEFAULT_VALIDATION_GROUPS = ("val=data/val", "rr_val=data/rr_val", "base_val=data/base_val/*")


def labelled_files(items: list[Path] | None) -> list[Path]:
    files: list[Path] = []
    for item in items or []:
        if item.is_dir():
            files += sorted(p for p in item.iterdir() if p.suffix in LABELLED_SUFFIXES
                            and not p.name.endswith(".intensity.npy"))
        elif item.exists():
            files.append(item)
        else:
            raise FileNotFoundError(f"labelled scan not found: {item}")
    return files


def scan_names(paths: list[Path]) -> list[str]:
    """A name per file that tells the files apart: the file's name, or, where several inputs
    share it (a scan set kept as one directory per base scene), as many of its folders before it
    as it takes ("partial_000600/from_base_005000.npy")."""
    names = [path.name for path in paths]
    depth = 1
    while len(set(names)) < len(names) and depth < max(len(path.parts) for path in paths):
        depth += 1
        counts = {name: names.count(name) for name in names}
        names = ["/".join(path.parts[-depth:]) if counts[name] > 1 else name for path, name in zip(paths, names)]
    return names


def validation_group(spec: str) -> tuple[str, list[Path]]:
    """NAME=DIR, or NAME=DIR/* for a set kept as one directory per base scene: the group's name
    and its labelled files."""
    name, _, where = spec.partition("=")
    if not name or not where:
        raise ValueError(f"expected NAME=DIR or NAME=DIR/*, got {spec!r}")
    root = Path(where.removesuffix("/*"))
    folders = sorted(p for p in root.iterdir() if p.is_dir()) if where.endswith("/*") else [root]
    return name, labelled_files(folders)
