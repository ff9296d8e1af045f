"""Writing a text scan's kept lines: runs of them copied from the file's bytes, gathered into
large writes (model/scan_io/text_lines.TextLines holds the bytes)."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from model.scan_io.text_lines import PARSE_CHUNK_LINES, TextLines

# BatchedWriter's gathered pieces: with a mask of scattered points each is one line of ~30 bytes,
# and 16 MB of them held about 60 MB as Python objects.
BATCH_BYTES = 1 << 20


def run_bounds(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The starts and the stops of the runs of True in a boolean mask."""
    edges = np.flatnonzero(np.diff(np.concatenate([[False], mask, [False]]).astype(np.int8)))
    return edges[::2], edges[1::2]


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in a boolean mask."""
    starts, stops = run_bounds(mask)
    return list(zip(starts.tolist(), stops.tolist()))


class BatchedWriter:
    """A binary file handle for output made of many small pieces (runs of a scan's kept lines,
    runs of no-returns, header lines): the pieces are gathered and written about `chunk_bytes` at
    a time; a run longer than that is copied from its lines a chunk at a time (TextLines.write).
    A write per run (a flush, a search and two writes, about 9 us) made a mask of scattered
    points cost the writers per run: with every tenth point virtual, 1M runs each way, a 10M PTS's
    two outputs took 18.7 s. Call flush() (or use it as a context manager) when done."""

    def __init__(self, handle, chunk_bytes: int | None = None):
        self._out, self._chunk = handle, chunk_bytes or BATCH_BYTES
        self._pieces: list[bytes] = []
        self._size = 0

    def __enter__(self) -> "BatchedWriter":
        return self

    def __exit__(self, kind, value, traceback) -> None:
        if kind is None:
            self.flush()

    def text(self, text: str) -> None:
        self._add(text.encode("utf-8"))

    def lines(self, lines: Sequence[str], start: int, stop: int) -> None:
        """Lines start .. stop - 1 of `lines`, each followed by \\n."""
        stop = min(stop, len(lines))
        if stop > start:
            self._runs(lines, np.array([start]), np.array([stop]))

    def kept_runs(self, lines: Sequence[str], keep: np.ndarray, offset: int = 0,
                  removed_as: bytes | None = None) -> None:
        """The lines offset + k for every k where `keep` is True, in order; with `removed_as`, each
        line not kept is written as those bytes instead (a PTX grid's no-return line)."""
        starts, stops = run_bounds(keep)
        self._runs(lines, offset + starts, offset + stops, removed_as, (offset, offset + len(keep)))

    def _runs(self, lines: Sequence[str], starts: np.ndarray, stops: np.ndarray,
              removed_as: bytes | None = None, span: tuple[int, int] = (0, 0)) -> None:
        filler = removed_as or b""
        # The lines not kept before each run, and after the last one within the span.
        gaps = starts - np.concatenate([[span[0]], stops[:-1]]).astype(starts.dtype)
        tail = span[1] - (int(stops[-1]) if stops.size else span[0])
        if isinstance(lines, TextLines):
            self._held_runs(lines, starts, stops, gaps, filler)
        else:
            self._listed_runs(lines, starts, stops, gaps, filler)
        if filler:
            self._repeated(filler, tail)

    def _held_runs(self, lines: TextLines, starts: np.ndarray, stops: np.ndarray, gaps: np.ndarray,
                   filler: bytes) -> None:
        begins, ends = lines.byte_bounds(starts, stops) if starts.size else (starts, stops)
        sizes = ends - begins + 1 + gaps * len(filler)
        # Runs of more than a chunk are copied alone; the short ones between them are joined into
        # strings of about a chunk (their bounds found at once, one slice a run).
        long = np.flatnonzero(sizes >= self._chunk)
        for a, b in zip(np.concatenate([[0], long + 1]).tolist(), np.append(long, starts.size).tolist()):
            group = np.cumsum(sizes[a:b]) // self._chunk
            cuts = [a, *(a + np.flatnonzero(np.diff(group)) + 1).tolist(), b]
            for g0, g1 in zip(cuts[:-1], cuts[1:]):
                if g1 > g0:
                    fills = [filler * g for g in gaps[g0:g1].tolist()] if filler else None
                    self._add(lines.joined_runs(begins[g0:g1], ends[g0:g1], fills))
            if b < starts.size:                  # the long run after them
                if filler:
                    self._repeated(filler, int(gaps[b]))
                self.flush()
                lines.write(self._out, int(starts[b]), int(stops[b]), self._chunk)

    def _listed_runs(self, lines: Sequence[str], starts: np.ndarray, stops: np.ndarray, gaps: np.ndarray,
                     filler: bytes) -> None:
        """Lines held as a list of strings (a file of unusual line breaks): a run at a time."""
        for start, stop, gap in zip(starts.tolist(), stops.tolist(), gaps.tolist()):
            if filler:
                self._repeated(filler, gap)
            for k in range(start, stop, PARSE_CHUNK_LINES):
                self.text("".join(line + "\n" for line in lines[k:min(stop, k + PARSE_CHUNK_LINES)]))

    def _repeated(self, piece: bytes, times: int) -> None:
        per_write = max(1, self._chunk // max(1, len(piece)))
        for k in range(0, times, per_write):
            self._add(piece * min(per_write, times - k))

    def _add(self, piece: bytes) -> None:
        self._pieces.append(piece)
        self._size += len(piece)
        if self._size >= self._chunk:
            self.flush()

    def flush(self) -> None:
        if self._pieces:
            self._out.write(b"".join(self._pieces))
            self._pieces, self._size = [], 0
