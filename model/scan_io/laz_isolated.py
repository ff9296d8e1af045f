"""LAZ point records decompressed in a separate process.

The LAZ decompressor (lazrs, in Rust) aborts the whole process on some corrupt inputs instead of
raising: found by fuzzing mutated LAZ files. A scan a user uploads must never take down `vpr
clean` or a worker, so the records are decompressed by a child interpreter that writes them raw to
a file; a child that dies is a corrupt file, reported as such.

    python -m model.scan_io.laz_isolated SOURCE.laz RECORDS.bin COUNT
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from model.errors import ScanInputError

CHUNK = 1_000_000
_CHILD = ["-m", "model.scan_io.laz_isolated"]  # what runs in the child interpreter
_REFUSED = 3  # the child's exit code for a file it could read no further, with the reason on stderr


def decompress_records(path: Path, dtype: np.dtype, count: int, scratch: Path) -> np.ndarray:
    """The `count` point records of a LAZ file as one structured array of `dtype`."""
    handle, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".records", dir=scratch)
    os.close(handle)
    raw = Path(name)
    try:
        # Generous: about 15 s per 100 MB of LAZ is the normal pace here; a stream that takes
        # far longer is corrupt in a way that makes the decompressor spin.
        limit = 120 + 2 * path.stat().st_size / 1e6
        try:
            child = subprocess.run([sys.executable, *_CHILD, str(path), str(raw), str(count)], capture_output=True, text=True, timeout=limit)
        except subprocess.TimeoutExpired:
            raise ScanInputError(f"{path.name}: decompressing the points took over {limit:.0f} s; the "
                                 "compressed data is corrupt") from None
        if child.returncode == _REFUSED:
            raise ScanInputError(f"{path.name}: {child.stderr.strip().splitlines()[-1]}")
        if child.returncode != 0:
            raise ScanInputError(f"{path.name}: the compressed point data is corrupt (the LAZ decompressor "
                                 f"crashed on it, exit {child.returncode})")
        records = np.fromfile(raw, dtype=dtype)
    finally:
        raw.unlink(missing_ok=True)
    if len(records) < count:
        raise ScanInputError(f"{path.name}: the header promises {count} points but the file holds only "
                             f"{len(records)} (truncated?)")
    return records


def _child(source: str, target: str, count: int) -> int:
    import laspy

    done = 0
    try:
        with laspy.open(source) as reader, open(target, "wb") as out:
            for chunk in reader.chunk_iterator(CHUNK):
                n = min(len(chunk), count - done)
                out.write(chunk.array[:n].tobytes())
                done += n
                if done == count:
                    break
    except Exception as error:  # noqa: BLE001 - any failure of the stream is the file's
        text = str(error).splitlines()[0] if str(error) else type(error).__name__
        print(f"the point data is unreadable after {done} of {count} points ({text})", file=sys.stderr)
        return _REFUSED
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1], sys.argv[2], int(sys.argv[3])))
