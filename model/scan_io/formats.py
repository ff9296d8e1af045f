"""Which reader and writer a file gets: recognised from its content, the extension only as a hint.

Each format's module gives a reader, a faithful writer (the same file back with only the removed
points missing, --mark honoured or refused), a cheap probe, per-point columns and a writer of a
Table (what `--output-format` converts through: model/scan_io/table.py).
"""
from __future__ import annotations

import re
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from model.errors import ScanInputError
from model.projection import check_points
from model.scan_io import e57, las, npy, pcd, ply, ptx, pts, text
from model.scan_io.scan import Scan
from model.scan_io.table import Table, common_name
from model.scan_io.text_lines import FileLines, LinesReadOnce


@dataclass(frozen=True)
class Format:
    read: Callable[[Path], Scan]
    write: Callable[..., None]            # (scan, keep, path, mark=None): faithful
    probe: Callable[[Path], dict]         # {"points", "stations"} from the header where there is one
    columns: Callable[[Scan], dict]       # per-point attributes, for conversion
    write_table: Callable[[Table, Path], None] | None  # None: not a conversion target


def _probe_text(path: Path) -> dict:
    return {"points": len(text.read_text(path)), "stations": 1}


def _refuse_ptx(table: Table, path: Path) -> None:
    raise ScanInputError("PTX output needs the scanner's grid (columns x rows per scan), which only a "
                         "PTX input has; choose another --output-format (las, ply, e57, pts, ...)")


FORMATS: dict[str, Format] = {
    "npy": Format(npy.read_npy, npy.write_npy, npy.probe_npy, npy.columns_npy, npy.write_npy_table),
    "ply": Format(ply.read_ply, ply.write_ply, ply.probe_ply, ply.columns_ply, ply.write_ply_table),
    "text": Format(text.read_text, text.write_text, _probe_text, text.columns_text, text.write_text_table),
    "pts": Format(pts.read_pts, pts.write_pts, pts.probe_pts, pts.columns_pts, pts.write_pts_table),
    "ptx": Format(ptx.read_ptx, ptx.write_ptx, ptx.probe_ptx, ptx.columns_ptx, _refuse_ptx),
    "pcd": Format(pcd.read_pcd, pcd.write_pcd, pcd.probe_pcd, pcd.columns_pcd, pcd.write_pcd_table),
    "las": Format(las.read_las, las.write_las, las.probe_las, las.columns_las,
                  lambda table, path: las.write_las_table(table, path, compress=False)),
    "laz": Format(las.read_las, las.write_las, las.probe_las, las.columns_las,
                  lambda table, path: las.write_las_table(table, path, compress=True)),
    "e57": Format(e57.read_e57, e57.write_e57, e57.probe_e57, e57.columns_e57, e57.write_e57_table),
}
ALIASES = {"xyz": "text", "txt": "text", "csv": "text"}
SUPPORTED = "E57, LAS, LAZ, PLY, PCD, PTX, PTS, XYZ/TXT text, NPY"
EXTENSIONS = {".e57": "e57", ".las": "las", ".laz": "laz", ".ply": "ply", ".pcd": "pcd", ".ptx": "ptx",
              ".pts": "pts", ".xyz": "text", ".txt": "text", ".csv": "text", ".npy": "npy"}

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_INT_LINE = re.compile(r"^\s*\d+\s*$")


def _numbers_line(line: str, count: int) -> bool:
    return re.fullmatch(rf"\s*{_NUMBER}(?:[\s,]+{_NUMBER}){{{count - 1}}}\s*", line) is not None


def _text_kind(head: bytes) -> str:
    """PTX: columns and rows as integers, then 4 lines of 3 numbers and 4 of 4. PTS: a first line
    that is one integer. Anything else: XYZ/TXT."""
    lines = head.decode("utf-8", errors="replace").splitlines()
    if len(lines) >= 10 and _INT_LINE.match(lines[0]) and _INT_LINE.match(lines[1]) \
            and all(_numbers_line(lines[k], 3) for k in range(2, 6)) \
            and all(_numbers_line(lines[k], 4) for k in range(6, 10)):
        return "ptx"
    if lines and _INT_LINE.match(lines[0]):
        return "pts"
    return "text"


def _is_pcd(head: bytes) -> bool:
    for line in head.split(b"\n", 12)[:12]:
        line = line.strip()
        if not line:
            continue
        if line.startswith(b"#"):
            if b".PCD" in line.upper():
                return True
            continue
        return line.split(b" ", 1)[0] in (b"VERSION", b"FIELDS")
    return False


def detect_format(path: Path) -> str:
    """The format of a file from its first bytes (an XYZ named .ply is still read as text)."""
    path = Path(path)
    with open(path, "rb") as handle:
        head = handle.read(4096)
    if not head:
        raise ScanInputError(f"{path.name}: the file is empty")
    if head.startswith(b"\x93NUMPY"):
        return "npy"
    if head.startswith(b"ASTM-E57"):
        return "e57"
    if head.startswith(b"LASF"):
        # LAZ sets bit 7 (and laszip bit 6) of the point data format id, byte 104 of the header.
        return "laz" if len(head) > 104 and head[104] & 0xC0 else "las"
    if head.split(b"\n", 1)[0].strip() == b"ply":  # some writers put a space or \r after "ply"
        return "ply"
    if _is_pcd(head):
        return "pcd"
    try:
        if b"\0" in head:  # text never holds NUL bytes; binary formats nearly always do
            raise UnicodeDecodeError("utf-8", head, 0, 1, "NUL byte")
        head[:-4].decode("utf-8")  # the last bytes may cut a multi-byte character
    except UnicodeDecodeError:
        raise ScanInputError(f"{path.name}: unrecognised scan format; supported: {SUPPORTED}") from None
    return _text_kind(head)


def _check_path(path: Path) -> None:
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory, not a scan file")
    if not path.exists():
        raise FileNotFoundError(f"scan file not found: {path}")


def _as_scan_error(reader, path: Path, kind: str):
    """A reader's or probe's result; the library errors a malformed file raises become one line."""
    try:
        return reader(path)
    except ScanInputError:
        raise
    except (ValueError, OSError, EOFError, IndexError, KeyError) as error:
        raise ScanInputError(f"{path.name}: not a readable {kind.upper()} file ({error})") from None


def probe_scan(path: Path | str) -> dict:
    """format, points, stations, cheaply (headers where the format has them): what the service
    checks before queuing a job. Raises ScanInputError for an empty, corrupt or truncated file."""
    path = Path(path)
    _check_path(path)
    kind = detect_format(path)
    summary = _as_scan_error(FORMATS[kind].probe, path, kind)
    if summary["points"] <= 0:
        raise ScanInputError(f"{path.name}: the file holds no points")
    return {"format": kind, **summary}


def _over_limit(path: Path, points: int, max_points: int) -> ScanInputError:
    return ScanInputError(f"{path.name}: the scan holds {points:,} points, over the limit of "
                          f"{max_points:,} points (max_points)")


def read_scan(path: Path | str, max_points: int | None = None) -> Scan:
    path = Path(path)
    _check_path(path)
    kind = detect_format(path)
    if max_points is not None:
        summary = probe_scan(path)
        if summary["points"] > max_points:
            raise _over_limit(path, summary["points"], max_points)
    scan = _as_scan_error(FORMATS[kind].read, path, kind)
    if len(scan) == 0:
        raise ScanInputError(f"{path.name}: the file holds no points")
    if max_points is not None and len(scan) > max_points:
        raise _over_limit(path, len(scan), max_points)
    seen = seen_index(scan)
    if seen.size == 0:
        raise ScanInputError(f"{path.name}: every point is marked invalid (no return); nothing to clean")
    try:
        check_points(scan.points if seen.size == len(scan) else scan.points[seen])
    except ScanInputError as error:
        raise ScanInputError(f"{path.name}: {error}") from None
    return scan


def seen_index(scan: Scan) -> np.ndarray:
    """The points some station holds (what the method sees), in file order."""
    stations = scan.station_list()
    if len(stations) == 1:
        return stations[0].index
    return np.sort(np.concatenate([s.index for s in stations]))


def resolve_output_format(name: str | None, scan: Scan) -> str:
    if name is None or name == "same":
        return scan.format
    key = ALIASES.get(name.lower(), name.lower())
    if key not in FORMATS:
        raise ScanInputError(f"unknown output format {name!r}; choose from "
                             f"{', '.join(sorted(set(FORMATS) | set(ALIASES)))}")
    return key


def _table(scan: Scan, keep: np.ndarray, mark: np.ndarray | None) -> Table:
    """The kept points the method saw (a PTX or E57 no-return has no position to convert), their
    columns, and their stations re-indexed."""
    seen = np.zeros(len(scan), dtype=bool)
    seen[seen_index(scan)] = True
    rows = np.flatnonzero(keep & seen)
    new_index = np.full(len(scan), -1, dtype=np.int64)
    new_index[rows] = np.arange(rows.size)
    columns: dict[str, np.ndarray] = {}
    for name, values in FORMATS[scan.format].columns(scan).items():
        common = common_name(name)
        columns[common if common not in columns else name] = np.asarray(values)[rows]
    stations = []
    for station in scan.stations:
        index = new_index[station.index]
        stations.append(type(station)(index=index[index >= 0], rotation=station.rotation,
                                      translation=station.translation, name=station.name,
                                      pose_known=station.pose_known))
    return Table(points=scan.points[rows], columns=columns, stations=stations,
                 mark=None if mark is None else np.asarray(mark, dtype=np.uint8)[rows])


@contextmanager
def one_read_for_writes(scan: Scan):
    """Several write_scan calls of one scan inside the block (the cleaned scan and its virtual
    points) read a text scan's file at most once between them (not at all where no writer copies
    lines: another output format); after it the scan reads its file again as before."""
    source = scan.source if isinstance(scan.source, dict) else {}
    origin = source.get("lines")
    if not isinstance(origin, FileLines):
        yield
        return
    source["lines"] = LinesReadOnce(origin)
    try:
        yield
    finally:
        source["lines"] = origin


def write_scan(scan: Scan, keep: np.ndarray, path: Path | str, output_format: str | None = None,
               mark: np.ndarray | None = None) -> list[str]:
    """Writes the kept points, atomically (no partial output on failure), in the scan's own format
    unless `output_format` names another; `mark` (N,) 1 = virtual is recorded in the file. Returns
    notes on what the target format could not hold (also added to scan.info["warnings"])."""
    path = Path(path)
    keep = np.asarray(keep, dtype=bool)
    if keep.shape != (len(scan),):
        raise ValueError(f"keep mask has shape {keep.shape}, expected ({len(scan)},)")
    if mark is not None and np.shape(mark) != (len(scan),):
        raise ValueError(f"mark has shape {np.shape(mark)}, expected ({len(scan)},)")
    target = resolve_output_format(output_format, scan)
    tmp = path.with_name(f".{path.name}.partial")
    notes: list[str] = []
    try:
        if target == scan.format:
            FORMATS[target].write(scan, keep, tmp, mark=mark)
        elif {target, scan.format} <= {"las", "laz"}:  # the same records, compressed or not
            las.write_las(scan, keep, tmp, mark=mark, compress=target == "laz")
        else:
            table = _table(scan, keep, mark)
            FORMATS[target].write_table(table, tmp)
            if table.dropped:
                notes.append(f"{target.upper()} output has no place for: {', '.join(table.dropped)}")
        # np.save appends .npy to names without it
        written = tmp if tmp.exists() else tmp.with_name(tmp.name + ".npy")
        written.replace(path)
    finally:
        for leftover in (tmp, tmp.with_name(tmp.name + ".npy")):
            if leftover.exists():
                leftover.unlink()
    warnings = scan.info.setdefault("warnings", []) if notes else []
    warnings += [note for note in notes if note not in warnings]
    return notes
