"""The on-disk map cache: what comes back is what was prepared, keys that follow the file and the
settings, eviction within the limit, and training that reads the cache like the in-memory list."""
import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
import torch

import model.training as training
from model.config import PipelineConfig
from model.map_cache import MapCache, entry_key, pack
from model.network import NetworkConfig, VirtualPointNet
from model.ray_paths import PathConfig, PathKeys
from model.training import (CachedScans, NetworkSample, Sample, SampleLoader, TrainConfig, network_sample,
                            prepare_sample, train_network)
from tests.conftest import mirror_room

PIPELINE = PipelineConfig(height=64, width=128, normals="gradient")
LEVELS = NetworkConfig.preset("cpu").path_levels


def write_room(path: Path, seed: int = 0) -> Path:
    points, labels = mirror_room(seed)
    np.save(path, np.column_stack([points, labels]).astype(np.float32))
    return path


def assert_same(a, b, where="sample"):
    """Equal field by field: arrays equal in value, dtype and shape; nested dataclasses and lists too."""
    assert type(a) is type(b), where
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), where
    elif dataclasses.is_dataclass(a):
        for field in dataclasses.fields(a):
            assert_same(getattr(a, field.name), getattr(b, field.name), f"{where}.{field.name}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}.{i}")
    else:
        assert a == b, where


def test_a_cached_sample_is_the_prepared_one(tmp_path):
    scan = write_room(tmp_path / "room.npy")
    cache = MapCache(tmp_path / "cache", max_bytes=10**9)
    full = prepare_sample(scan, PIPELINE, LEVELS)
    assert cache.put("full", full) and cache.put("net", network_sample(full))
    assert_same(cache.get("full", Sample), full)
    assert_same(cache.get("net", NetworkSample), network_sample(full))
    # The loaders give back freshly prepared maps the first time and the same arrays from disk after.
    loader = SampleLoader(PIPELINE, LEVELS, cache)
    first, again = loader.load(scan), loader.load(scan)
    assert loader.prepared == 1
    assert_same(first, full) and assert_same(again, full)
    scans = CachedScans([scan], PIPELINE, LEVELS, cache, in_memory=0)
    assert not scans.ensure(0) and scans.ensure(0)
    assert_same(scans[0], network_sample(full))
    assert scans.prepared == 1


def test_entries_hold_plain_arrays_only(tmp_path):
    cache = MapCache(tmp_path, max_bytes=10**6)
    with pytest.raises(TypeError):
        pack(np.array([{"a": 1}], dtype=object))
    # A file that is not an entry (or is truncated) is never used: it is removed and prepared again.
    cache.put("k", PathKeys(np.arange(3), np.arange(3), 2, 2))
    data = cache.path("k").read_bytes()
    cache.path("k").write_bytes(data[: len(data) // 2])
    messages = []
    cache.warn = messages.append
    assert cache.get("k", PathKeys) is None and not cache.path("k").exists()
    assert "unreadable" in messages[0]


def test_the_key_follows_the_file_and_the_settings(tmp_path):
    scan = write_room(tmp_path / "room.npy")
    key = entry_key(scan, PIPELINE, LEVELS, "network")
    assert entry_key(scan, PIPELINE, LEVELS, "network") == key
    # What preparation does not read does not change it...
    assert entry_key(scan, PIPELINE.model_copy(update={"threshold": 0.8, "unprojection": "eq5", "flip_average": True}),
                     LEVELS, "network") == key
    # ...everything it reads does.
    changed = [
        entry_key(scan, PIPELINE.model_copy(update={"height": 32}), LEVELS, "network"),
        entry_key(scan, PIPELINE.model_copy(update={"normals": "pca"}), LEVELS, "network"),
        entry_key(scan, PIPELINE.model_copy(update={"paths": PathConfig(k_nearest=1)}), LEVELS, "network"),
        entry_key(scan, PIPELINE, [0, 1], "network"),
        entry_key(scan, PIPELINE, LEVELS, "sample"),
    ]
    stat = scan.stat()
    os.utime(scan, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))        # touched
    changed.append(entry_key(scan, PIPELINE, LEVELS, "network"))
    write_room(scan, seed=1)                                                 # rewritten
    changed.append(entry_key(scan, PIPELINE, LEVELS, "network"))
    other = tmp_path / "elsewhere.npy"
    other.write_bytes(scan.read_bytes())                                     # another file
    changed.append(entry_key(other, PIPELINE, LEVELS, "network"))
    assert len({key, *changed}) == len(changed) + 1


@dataclasses.dataclass
class Blob:
    data: np.ndarray


def test_eviction_keeps_the_cache_within_its_limit(tmp_path):
    blob = Blob(np.zeros(100_000, np.uint8))      # about 0.1 MB an entry
    messages = []
    cache = MapCache(tmp_path, max_bytes=350_000, warn=messages.append)
    for key in "abc":
        assert cache.put(key, blob)
    cache.get("a", Blob)                          # a is now the most recently used, b the least
    old = os.stat(cache.path("b")).st_mtime - 10
    os.utime(cache.path("b"), (old, old))
    os.utime(cache.path("c"), (old + 1, old + 1))
    assert cache.put("d", blob)
    assert sorted(p.stem for p in tmp_path.glob("*.npz")) == ["a", "c", "d"]
    assert cache.size() <= cache.max_bytes
    # The current run's own entries are never evicted: what does not fit is not cached, with one warning.
    for key in "acd":
        cache.pin(key)
    assert not cache.put("e", blob) and not cache.put("f", blob)
    assert len(messages) == 1 and "does not fit" in messages[0] and cache.skipped == {"e", "f"}
    assert not cache.put("huge", Blob(np.zeros(400_000, np.uint8)))
    assert cache.size() <= cache.max_bytes
    # A smaller limit next time trims what is not pinned.
    smaller = MapCache(tmp_path, max_bytes=150_000)
    smaller.pin("d")
    smaller.trim()
    assert [p.stem for p in tmp_path.glob("*.npz")] == ["d"]


def test_the_default_limit_is_sized_to_the_disk(tmp_path):
    import shutil

    cache = MapCache(tmp_path)
    expected = min(20 * 2**30, 0.5 * shutil.disk_usage(tmp_path).free)
    assert abs(cache.max_bytes - expected) < 0.01 * expected   # other processes write meanwhile
    assert MapCache(tmp_path, max_bytes=12345).max_bytes == 12345


def test_training_from_the_cache_is_training_from_memory(tmp_path):
    scans = [write_room(tmp_path / f"room_{seed}.npy", seed) for seed in (0, 1)]
    config = TrainConfig(steps=4, lr=3e-3, validate_every=2, checkpoint_every=100)

    def run(train, name):
        torch.manual_seed(0)
        network = VirtualPointNet(NetworkConfig.preset("cpu"))
        return train_network(network, train, [], PIPELINE, config, tmp_path / f"{name}.ckpt", log=lambda m: None)

    in_memory = run([network_sample(prepare_sample(p, PIPELINE, LEVELS)) for p in scans], "memory")
    cached = CachedScans(scans, PIPELINE, LEVELS, MapCache(tmp_path / "cache", max_bytes=10**9), in_memory=0)
    for i in range(len(cached)):
        cached.ensure(i)
    from_disk = run(cached, "disk")
    # A map too big for the cache is prepared on the fly each time it is drawn: the same training.
    tiny = MapCache(tmp_path / "tiny", max_bytes=1000)
    on_the_fly = CachedScans(scans, PIPELINE, LEVELS, tiny, in_memory=0)
    uncached = run(on_the_fly, "fly")
    assert on_the_fly.prepared == config.steps and tiny.skipped == set(on_the_fly.keys)
    losses = [entry["loss"] for entry in in_memory]
    assert len(losses) == 2
    assert [entry["loss"] for entry in from_disk] == losses
    assert [entry["loss"] for entry in uncached] == losses


def test_a_second_fit_prepares_nothing(tmp_path, monkeypatch):
    train = [write_room(tmp_path / "room_0.npy", 0)]
    val = [write_room(tmp_path / "room_1.npy", 1)]
    calls = []
    real = training.prepare_sample

    def counting(path, pipeline, levels):
        calls.append(Path(path).name)
        return real(path, pipeline, levels)

    monkeypatch.setattr(training, "prepare_sample", counting)
    config = TrainConfig(steps=2, validate_every=2, refine_steps=2)
    messages = []
    for run in (1, 2):
        torch.manual_seed(0)
        cache = MapCache(tmp_path / "cache", max_bytes=10**9)
        training.fit(train, val, train, PIPELINE, VirtualPointNet(NetworkConfig.preset("cpu")), config,
                     tmp_path / f"run{run}.ckpt", "tiny", log=messages.append, cache=cache)
        if run == 1:
            # training map, validation sample, refinement sample of the training scan
            assert sorted(calls) == ["room_0.npy", "room_0.npy", "room_1.npy"]
            calls.clear()
    assert calls == []
    assert "(0 prepared, 2 from the map cache" in [m for m in messages if "ready in" in m][-1]
