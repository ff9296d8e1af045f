"""LZF, the compression of PCL's `DATA binary_compressed` PCD files, in plain Python.

No LZF package is among the project's dependencies, and the format is small enough to decode here:
a control byte below 32 starts a run of (ctrl + 1) literal bytes; any other is a back-reference of
length (ctrl >> 5) + 2 (7 means a length byte follows) to distance ((ctrl & 31) << 8 | next) + 1.
The encoder writes literal runs only: a valid LZF stream that every decoder (PCL's included) reads,
3% larger than the data, traded for not carrying a compressor.
"""
from __future__ import annotations


class LZFError(ValueError):
    """The compressed bytes are not a valid LZF stream of the promised size."""


def decompress(data: bytes, expected_size: int) -> bytes:
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:
            run = ctrl + 1
            if i + run > n:
                raise LZFError("a literal run goes past the end of the compressed data")
            out += data[i:i + run]
            i += run
        else:
            length = ctrl >> 5
            if length == 7:
                if i >= n:
                    raise LZFError("a back-reference is cut off")
                length += data[i]
                i += 1
            if i >= n:
                raise LZFError("a back-reference is cut off")
            start = len(out) - (((ctrl & 31) << 8) | data[i]) - 1
            i += 1
            if start < 0:
                raise LZFError("a back-reference points before the start of the data")
            length += 2
            if start + length <= len(out):
                out += out[start:start + length]
            else:  # overlapping copy: a repeated pattern, byte by byte
                for k in range(length):
                    out.append(out[start + k])
        if len(out) > expected_size:
            raise LZFError("the data decompresses to more bytes than the header says")
    if len(out) != expected_size:
        raise LZFError(f"the data decompresses to {len(out)} bytes, the header says {expected_size}")
    return bytes(out)


def compress_literal(data: bytes) -> bytes:
    """`data` as LZF literal runs of 32 bytes (see the module's docstring for why no matching)."""
    import numpy as np

    raw = np.frombuffer(data, dtype=np.uint8)
    whole = raw.size // 32 * 32
    runs = np.empty((whole // 32, 33), dtype=np.uint8)  # one control byte (31: 32 literals) per run
    runs[:, 0] = 31
    runs[:, 1:] = raw[:whole].reshape(-1, 32)
    tail = raw[whole:]
    head = bytes([tail.size - 1]) + tail.tobytes() if tail.size else b""
    return runs.tobytes() + head
