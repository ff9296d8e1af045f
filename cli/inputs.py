"""Expanding the file and directory arguments of the commands that read labelled scans."""
from __future__ import annotations

from pathlib import Path

LABELLED_SUFFIXES = (".npy", ".txt", ".xyz", ".ply", ".las", ".laz", ".pcd", ".e57")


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
