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
