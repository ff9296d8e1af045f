"""A text file's lines without a Python string per line.

The text formats keep their lines for the writer, which copies the kept ones verbatim. As a list
of strings a 10M-point PTX (300 MB of text) held about 1.1 GB, and parsing it joined the lines
into one more string and a StringIO of four bytes a character. TextLines keeps the file's bytes
and where each line starts and ends (int32 offsets below 2 GB): a line is decoded when it is
asked for, and a block of lines is parsed a chunk at a time.

The lines are those of `str.splitlines()` for files whose line breaks are \\n or \\r\\n; a file
with any other break splitlines() knows (a lone \\r, \\v, \\f, \\x1c-\\x1e, U+0085, U+2028/9)
is read as a list of strings, as before (`read_text_lines`).
"""
from __future__ import annotations

import codecs
import io
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain, repeat
from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.indices import compact_indices

_OTHER_BREAKS = (b"\x0b", b"\x0c", b"\x1c", b"\x1d", b"\x1e", b"\xc2\x85", b"\xe2\x80\xa8", b"\xe2\x80\xa9")
_VALIDATE_CHUNK = 16 << 20
PARSE_CHUNK_LINES = 500_000


class TextLines(Sequence):
    """Lines `first` .. `first + count - 1` of a text held as bytes (`data`), with the start and
    end offset of every line of it (ends exclude the line break)."""

    def __init__(self, data: bytes, starts: np.ndarray, ends: np.ndarray, first: int = 0, count: int | None = None):
        self._data, self._starts, self._ends = data, starts, ends
        self._first = first
        self._count = len(starts) - first if count is None else count

    @classmethod
    def of_bytes(cls, data: bytes) -> "TextLines":
        buffer = np.frombuffer(data, dtype=np.uint8)
        limit = len(data) + 1
        # The line breaks a chunk at a time: `buffer == 10` over 300 MB of text is a 300 MB mask.
        breaks = np.concatenate([np.zeros(0, np.int64)] + [
            compact_indices(start + np.flatnonzero(buffer[start:start + _VALIDATE_CHUNK] == 10), limit)
            for start in range(0, len(data), _VALIDATE_CHUNK)])
        breaks = compact_indices(breaks, limit)
        starts = np.concatenate([np.zeros(1, breaks.dtype), breaks + 1])
        ends = np.concatenate([breaks, np.full(1, len(data), breaks.dtype)])
        if len(data) and data.endswith(b"\n"):
            starts, ends = starts[:-1], ends[:-1]   # no empty line after the last break (splitlines)
        elif not data:
            starts, ends = starts[:0], ends[:0]
        if b"\r" in data:                            # \r\n: the \r is part of the break
            carriage = ends > starts
            carriage[carriage] = buffer[ends[carriage] - 1] == 13
            ends -= carriage.astype(ends.dtype)
        return cls(data, starts, ends)

    def __len__(self) -> int:
        return self._count

    def __getitem__(self, key):
        if isinstance(key, slice):
            start, stop, step = key.indices(self._count)
            if step != 1:
                return [self[k] for k in range(start, stop, step)]
            return TextLines(self._data, self._starts, self._ends, self._first + start, max(0, stop - start))
        k = int(key)
        if k < 0:
            k += self._count
        if not 0 <= k < self._count:
            raise IndexError(key)
        j = self._first + k
        return self._data[self._starts[j]:self._ends[j]].decode("utf-8")

    def __iter__(self):
        for k in range(self._count):
            yield self[k]

    def write(self, out, start: int, stop: int, chunk_bytes: int = _VALIDATE_CHUNK) -> None:
        """Lines start .. stop - 1 to a binary file handle, each followed by \\n: their bytes as they
        are (a \\r\\n break as \\n), at most `chunk_bytes` at a time, never decoded: a 10M-line run
        as one string, then encoded again, was 1.2 GB at once."""
        stop = min(stop, self._count)
        if stop <= start:
            return
        k = start
        while k < stop:
            a = self._first + k
            # As many lines as fit in chunk_bytes (at least one).
            limit = int(self._starts[a]) + chunk_bytes
            last = self._first + stop - 1
            b = min(last, max(a, int(np.searchsorted(self._ends[a:last + 1], limit, side="right")) + a - 1))
            piece = self._data[self._starts[a]:self._ends[b]]
            out.write(piece.replace(b"\r\n", b"\n") if b"\r" in piece else piece)
            out.write(b"\n")
            k = b - self._first + 1

    def first_bytes(self) -> np.ndarray:
        """Each line's first byte (int16), -1 for an empty line: to sort lines without decoding them."""
        starts = self._starts[self._first:self._first + self._count]
        ends = self._ends[self._first:self._first + self._count]
        out = np.full(self._count, -1, dtype=np.int16)
        filled = ends > starts
        out[filled] = np.frombuffer(self._data, dtype=np.uint8)[starts[filled]]
        return out

    def byte_bounds(self, starts: np.ndarray, stops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For runs of lines starts[k] .. stops[k] - 1 (stops > starts), where each run's bytes
        begin and end (its last line's break excluded)."""
        return self._starts[self._first + starts], self._ends[self._first + stops - 1]

    def joined_runs(self, begins: np.ndarray, ends: np.ndarray, fills: list[bytes] | None = None) -> bytes:
        """The bytes begins[k] .. ends[k] - 1 of each run (byte_bounds), each followed by \\n, a
        \\r\\n break as \\n, as one string; with `fills`, fills[k] goes before run k."""
        data = self._data
        runs = [data[a:b] for a, b in zip(begins.tolist(), ends.tolist())]
        if fills is None:
            block = b"\n".join(runs) + b"\n"
        else:
            block = b"".join(chain.from_iterable(zip(fills, runs, repeat(b"\n", len(runs)))))
        return block.replace(b"\r\n", b"\n") if b"\r" in block else block

    def text(self, start: int = 0, stop: int | None = None) -> str:
        """Lines start .. stop - 1, each followed by \\n: one decode of their bytes."""
        stop = self._count if stop is None else min(stop, self._count)
        if stop <= start:
            return ""
        a, b = self._first + start, self._first + stop - 1
        block = self._data[self._starts[a]:self._ends[b]].decode("utf-8")
        return (block.replace("\r\n", "\n") if "\r" in block else block) + "\n"


@dataclass(frozen=True)
class FileLines:
    """Where a scan's text came from, so that its writer reads the lines again instead of every
    text scan holding its file in memory until it is written (a 10M-point PTX: 300 MB of text and
    80 MB of line offsets). The file must not change in between: its size and time are checked."""
    path: Path
    kind: str
    size: int
    mtime_ns: int

    @classmethod
    def of(cls, path: Path, kind: str) -> "FileLines":
        """Taken before the file is read, so a change while it is read is caught too."""
        stat = path.stat()
        return cls(Path(path).resolve(), kind, stat.st_size, stat.st_mtime_ns)

    def lines(self) -> Sequence[str]:
        try:
            stat = self.path.stat()
        except FileNotFoundError:
            raise ScanInputError(f"{self.path.name}: the {self.kind} file is gone since it was read, "
                                 "and its writer copies its lines") from None
        if (stat.st_size, stat.st_mtime_ns) != (self.size, self.mtime_ns):
            raise ScanInputError(f"{self.path.name}: the {self.kind} file changed since it was read; "
                                 "read it again before writing")
        return read_text_lines(self.path, self.kind)


class LinesReadOnce:
    """A FileLines read at most once: while one scan's outputs are written (the cleaned scan, then
    its virtual points) the second writer uses the lines the first read. Reading a 10M-point PTX's
    300 MB again took about 2.5 s; holding them between the two writes costs no more memory than
    the first write already held."""

    def __init__(self, origin: FileLines):
        self.origin = origin
        self._lines: Sequence[str] | None = None

    def lines(self) -> Sequence[str]:
        if self._lines is None:
            self._lines = self.origin.lines()
        return self._lines


def source_lines(lines) -> Sequence[str]:
    """A text scan's lines as its source keeps them: read again (FileLines), read once for several
    writers (LinesReadOnce) or held."""
    return lines.lines() if isinstance(lines, (FileLines, LinesReadOnce)) else lines


def read_text_lines(path: Path, kind: str) -> Sequence[str]:
    """The file's lines (TextLines, or a list of strings for unusual line breaks), or one clear
    error for bytes that are not UTF-8 text."""
    data = path.read_bytes()
    try:
        return text_lines_of(data)
    except UnicodeDecodeError:
        raise ScanInputError(f"{path.name}: not a {kind} file (bytes that are not UTF-8 text)") from None


def text_lines_of(data: bytes) -> Sequence[str]:
    """The lines of UTF-8 bytes (UnicodeDecodeError where they are not), as read_text_lines."""
    decoder = codecs.getincrementaldecoder("utf-8")()
    for start in range(0, len(data), _VALIDATE_CHUNK):   # validated a chunk at a time: no 2nd copy
        decoder.decode(data[start:start + _VALIDATE_CHUNK])
    decoder.decode(b"", final=True)
    if any(mark in data for mark in _OTHER_BREAKS) or _lone_carriage_return(data):
        return data.decode("utf-8").splitlines()
    return TextLines.of_bytes(data)


def nonblank_rows(lines: Sequence[str]) -> np.ndarray:
    """The lines holding anything but whitespace; for TextLines only those whose first byte is
    whitespace are decoded."""
    if not isinstance(lines, TextLines):
        return np.array([i for i, line in enumerate(lines) if line.strip()], dtype=np.int64)
    first = lines.first_bytes()
    unsure = np.isin(first, np.frombuffer(b" \t\x0b\x0c", dtype=np.uint8))
    keep = (first >= 0) & ~unsure
    for k in np.flatnonzero(unsure):
        keep[k] = bool(lines[int(k)].strip())
    return np.flatnonzero(keep)


def rows_at(lines: Sequence[str], rows: np.ndarray) -> Sequence[str]:
    """Those lines: a slice where they follow one another (the usual file), else a list."""
    first, last = int(rows[0]), int(rows[-1])
    if last - first + 1 == len(rows):
        return lines[first:last + 1]
    return [lines[int(i)] for i in rows]


def _lone_carriage_return(data: bytes) -> bool:
    return data.count(b"\r") != data.count(b"\r\n")


def load_table(lines: Sequence[str], delimiter: str | None, min_columns: int) -> np.ndarray | None:
    """numpy's C parser over the lines, PARSE_CHUNK_LINES at a time into one table; None where the
    rows are not all alike (another width, something not a number): the caller splits them itself."""
    if not isinstance(lines, TextLines):
        lines = TextLines.of_bytes("\n".join(lines).encode("utf-8"))
    table = None
    for start in range(0, len(lines), PARSE_CHUNK_LINES):
        stop = min(start + PARSE_CHUNK_LINES, len(lines))
        try:
            chunk = np.loadtxt(io.StringIO(lines.text(start, stop)), delimiter=delimiter, dtype=np.float64, ndmin=2)
        except ValueError:
            return None
        if chunk.shape[0] != stop - start or chunk.shape[1] < min_columns:
            return None   # blank or comment lines, which loadtxt skips, or too few columns
        if table is None:
            table = np.empty((len(lines), chunk.shape[1]))
        elif chunk.shape[1] != table.shape[1]:
            return None
        table[start:stop] = chunk
    return table
