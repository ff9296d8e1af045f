"""Prepared training maps on disk: each scan prepared once, loaded one at a time, sized to the disk.

An entry is one scan's prepared sample as an uncompressed .npz (no pickle: every member is a plain
array, loaded with allow_pickle=False), under a key that hashes everything the sample depends on:
the scan file (resolved path, size, mtime in ns), the PipelineConfig fields that preparation reads
(all but `threshold` and `unprojection`), the path levels, the kind of entry and the source of the
modules that compute it. Change any of them and the key changes, so a stale map is never read.

Entries are written to a temporary file and renamed into place (a reader never sees half an entry;
two processes writing the same entry write the same bytes). Least recently used entries are
evicted when the cache would exceed its limit, but never an entry the current run uses (`pin`):
a training set larger than the limit keeps what fits and prepares the rest on the fly rather than
evicting its own maps in a circle.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
import typing
import zipfile
from pathlib import Path
from typing import Callable

import numpy as np

from model.scan_io.origin import sidecar_text

FORMAT = 1
GB = 1024 ** 3
DEFAULT_MAX_BYTES = 20 * GB
DEFAULT_DISK_SHARE = 0.5
# The code that decides what a prepared sample holds: the source of each of these modules and
# objects is hashed into every key, so changing how a map is computed retires the maps computed the
# old way. Only the sample-building parts of model.training count: changing the training loop must
# not throw the maps away.
# The scan readers (model.scan_io) are left out on purpose: they change often for formats a given
# scan is not in, and the file's own size and mtime are in the key. A change to a reader that
# changes the points it reads, or to how entries are stored, bumps FORMAT.
_SOURCES = ("model.config", "model.prepare", "model.projection", "model.normals", "model.features",
            "model.ray_paths", "model.unprojection")
_OBJECTS = (("model.training", ("Sample", "NetworkSample", "load_labelled", "prepare_sample", "network_sample")),)
_code_digest: str | None = None


def default_directory() -> Path:
    """$XDG_CACHE_HOME/vpr/maps, else ~/.cache/vpr/maps."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "vpr" / "maps"


def code_digest() -> str:
    """A hash of the source (read from the files, not from live objects) of the code in _SOURCES
    and _OBJECTS."""
    global _code_digest
    if _code_digest is None:
        import ast
        import importlib.util

        digest = hashlib.sha256()
        for name in _SOURCES:
            file = Path(importlib.util.find_spec(name).origin)
            digest.update(name.encode() + b"\0" + file.read_bytes())
        for name, objects in _OBJECTS:
            text = Path(importlib.util.find_spec(name).origin).read_text()
            for node in ast.parse(text).body:
                if getattr(node, "name", None) in objects:
                    digest.update(f"{name}.{node.name}".encode() + b"\0" +
                                  ast.get_source_segment(text, node).encode())
        _code_digest = digest.hexdigest()
    return _code_digest


def entry_key(path: Path, pipeline, levels, kind: str) -> str:
    """The key of one scan's entry: any change to the file, its SCAN.origin, the settings or the
    code changes it."""
    stat = Path(path).stat()
    description = {
        "format": FORMAT, "kind": kind, "code": code_digest(),
        "file": {"path": str(Path(path).resolve()), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns},
        "origin": sidecar_text(path),       # where the scanner stood, for files without a pose
        # Settings applied after the map is prepared do not key it.
        "pipeline": pipeline.model_dump(mode="json", exclude={"threshold", "unprojection", "elevation_band_deg",
                                                              "flip_average"}),
        "levels": [int(level) for level in levels],
    }
    return hashlib.sha256(json.dumps(description, sort_keys=True).encode()).hexdigest()[:32]


# -- dataclasses of arrays <-> flat dicts of arrays ----------------------------------------------
def pack(value, prefix: str = "", out: dict | None = None) -> dict:
    """Dataclasses (nested), lists, arrays and scalars as {"a.b.0.c": array}."""
    out = {} if out is None else out
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            raise TypeError(f"{prefix!r} is an object array: entries hold plain arrays only (no pickle)")
        out[prefix] = value
    elif dataclasses.is_dataclass(value):
        for field in dataclasses.fields(value):
            pack(getattr(value, field.name), f"{prefix}.{field.name}" if prefix else field.name, out)
    elif isinstance(value, (list, tuple)):
        out[f"{prefix}.#"] = np.array(len(value))
        for i, item in enumerate(value):
            pack(item, f"{prefix}.{i}", out)
    elif isinstance(value, (bool, int, float, str, np.generic)):
        out[prefix] = np.array(value)
    else:
        raise TypeError(f"cannot store {type(value).__name__} at {prefix!r}")
    return out


def unpack(cls, arrays, prefix: str = ""):
    """The inverse of `pack` for a value of type `cls` (annotations say what each field is)."""
    origin = typing.get_origin(cls)
    if origin is list:
        (item,) = typing.get_args(cls)
        return [unpack(item, arrays, f"{prefix}.{i}") for i in range(int(arrays[f"{prefix}.#"]))]
    if dataclasses.is_dataclass(cls):
        hints = typing.get_type_hints(cls)
        return cls(**{f.name: unpack(hints[f.name], arrays, f"{prefix}.{f.name}" if prefix else f.name)
                      for f in dataclasses.fields(cls)})
    value = arrays[prefix]
    if cls in (int, float, str, bool):
        return cls(value[()])
    return value


class CacheEntryError(Exception):
    """An entry that cannot be read (truncated, corrupt, another key): it is removed, not used."""


class MapCache:
    """A directory of prepared samples, at most `max_bytes` in all (None: the disk-sized default)."""

    def __init__(self, directory: Path | None = None, max_bytes: int | None = None,
                 warn: Callable[[str], None] | None = None):
        self.directory = Path(directory) if directory is not None else default_directory()
        self.directory.mkdir(parents=True, exist_ok=True)
        self.max_bytes = self.disk_limit() if max_bytes is None else int(max_bytes)
        self.warn = warn or (lambda message: None)
        self.pinned: set[str] = set()
        self._warned_full = False
        self.skipped: set[str] = set()   # keys that did not fit this run (prepared on the fly)

    def disk_limit(self) -> int:
        """min(20 GB, half of what is free or already the cache's own on that disk)."""
        free = shutil.disk_usage(self.directory).free
        return int(min(DEFAULT_MAX_BYTES, DEFAULT_DISK_SHARE * (free + self.size())))

    # -- the directory ------------------------------------------------------------------------
    def path(self, key: str) -> Path:
        return self.directory / f"{key}.npz"

    def entries(self) -> list[tuple[float, int, Path]]:
        """(last use, bytes, file) of every entry, oldest use first."""
        found = []
        for file in self.directory.glob("*.npz"):
            try:
                stat = file.stat()
            except FileNotFoundError:   # evicted by another process meanwhile
                continue
            found.append((stat.st_mtime, stat.st_size, file))
        return sorted(found)

    def size(self) -> int:
        return sum(size for _, size, _ in self.entries())

    def touch(self, key: str) -> bool:
        """Whether the entry exists (not whether it reads); marks it used."""
        try:
            os.utime(self.path(key))
            return True
        except FileNotFoundError:
            return False

    def pin(self, key: str) -> None:
        """The current run uses this entry: eviction leaves it alone."""
        self.pinned.add(key)

    # -- reading and writing ------------------------------------------------------------------
    def get(self, key: str, cls):
        """The stored value of type `cls`, or None (missing or unreadable). A hit marks the entry used."""
        file = self.path(key)
        try:
            with np.load(file, allow_pickle=False) as arrays:
                if str(arrays["__key__"][()]) != key:
                    raise CacheEntryError(f"{file.name} holds another key")
                value = unpack(cls, arrays)
        except FileNotFoundError:
            return None
        except (CacheEntryError, KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile) as error:
            self.warn(f"warning: map cache entry {file.name} is unreadable ({error}); preparing it again")
            file.unlink(missing_ok=True)
            return None
        try:
            os.utime(file)    # least recently used = oldest mtime
        except FileNotFoundError:
            pass
        return value

    def put(self, key: str, value) -> bool:
        """Stores `value` (atomically), evicting least recently used unpinned entries to make room.
        False when it cannot fit: the caller keeps preparing that scan on the fly."""
        arrays = pack(value)
        arrays["__key__"] = np.array(key)
        needed = sum(a.nbytes for a in arrays.values()) + 256 * len(arrays) + 1024   # npz headers
        if not self._make_room(needed, key):
            self.skipped.add(key)
            if not self._warned_full:
                self._warned_full = True
                self.warn(f"warning: a {needed / 2**20:.0f} MB map does not fit in the map cache "
                          f"({self.directory}, limit {self.max_bytes / GB:.2f} GB, the rest held by this run's "
                          f"own maps): maps that do not fit are prepared again whenever they are needed "
                          f"(slower). Raise --cache-max-gb to cache them all")
            return False
        fd, tmp = tempfile.mkstemp(dir=self.directory, prefix=f".{key}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as handle:
                np.savez(handle, **arrays)
            os.replace(tmp, self.path(key))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return True

    def trim(self) -> None:
        """Evicts least recently used unpinned entries until the cache is within its limit (a
        smaller --cache-max-gb than last time), and removes temporary files an interrupted write
        left behind over an hour ago."""
        import time

        for tmp in self.directory.glob(".*.tmp"):
            try:
                if time.time() - tmp.stat().st_mtime > 3600:
                    tmp.unlink()
            except FileNotFoundError:
                pass
        self._make_room(0, "")

    def _make_room(self, needed: int, key: str) -> bool:
        if needed > self.max_bytes:
            return False
        entries = self.entries()
        used = sum(size for _, size, file in entries if file.stem != key)
        for _, size, file in entries:
            if used + needed <= self.max_bytes:
                break
            if file.stem in self.pinned or file.stem == key:
                continue
            file.unlink(missing_ok=True)
            used -= size
        return used + needed <= self.max_bytes
