"""LAS 1.0-1.4 and LAZ (laspy, lazrs backend): every point format, extra-bytes dimensions,
VLRs and EVLRs, scales and offsets.

The reader keeps the point records as the file stores them (one structured array, filled chunk by
chunk so a large file is never in memory twice) and the header. The writer writes the kept
records under a copy of that same header: same version, point format, scales, offsets, VLRs and
EVLRs; laspy recomputes only what depends on which points are there (count, bounds, returns).

--mark writes ASPRS classification 7, "Low Point (noise)", on the virtual points: it is defined in
every LAS version and point format (18, "High Noise", exists only for 1.4's formats 6-10), and it
is the class LAS users' noise filters drop (LAStools' -drop_class 7, PDAL's Classification![7:7]).
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.scan_io.laz_isolated import decompress_records
from model.scan_io.scan import Scan
from model.scan_io.table import COORDINATES, Table, number_columns

VIRTUAL_CLASS = 7
CHUNK = 1_000_000
LABEL_DIMENSIONS = ("label", "virtual")
_RAW = {"X", "Y", "Z"}
_CREATION_DATE_OFFSET = 90  # day of year and year, two uint16, in every LAS version's header


def _laspy():
    import laspy  # imported on use: `vpr clean` on a PLY does not pay for it

    return laspy


def _open_error(path: Path, error: Exception) -> ScanInputError:
    text = str(error).splitlines()[0] if str(error) else type(error).__name__
    return ScanInputError(f"{path.name}: not a readable LAS/LAZ file ({text})")


def _check_size(path: Path, header) -> None:
    """An uncompressed file must hold the records its header promises; a LAZ file must reach its
    chunk table, whose offset laszip writes as the first 8 bytes of the point data (-1: none)."""
    file_size = path.stat().st_size
    if header.offset_to_point_data > file_size:
        raise ScanInputError(f"{path.name}: the file ends before its point data starts (truncated?)")
    if header.are_points_compressed:
        with open(path, "rb") as handle:
            handle.seek(header.offset_to_point_data)
            table = int.from_bytes(handle.read(8), "little", signed=True)
        if table >= file_size:
            raise ScanInputError(f"{path.name}: the compressed points end before the chunk table the header "
                                 f"points to (truncated?)")
        return
    size = header.point_format.size
    held = max(0, path.stat().st_size - header.offset_to_point_data) // size
    if held < header.point_count:
        raise ScanInputError(f"{path.name}: the header promises {header.point_count} points but the file "
                             f"holds only {held} (truncated?)")


def _check_header(path: Path) -> None:
    """The public header's own counts, checked before laspy reads it: laspy trusts them (a
    corrupt VLR count of 450 million makes it loop for hours)."""
    size = path.stat().st_size
    with open(path, "rb") as handle:
        head = handle.read(375)
    if len(head) < 227:
        raise ScanInputError(f"{path.name}: the LAS header is cut off (truncated?)")
    header_size = int.from_bytes(head[94:96], "little")
    offset = int.from_bytes(head[96:100], "little")
    vlrs = int.from_bytes(head[100:104], "little")
    if not 227 <= header_size <= offset <= size:
        raise ScanInputError(f"{path.name}: the LAS header's sizes are inconsistent (header {header_size} "
                             f"bytes, points at byte {offset}, file {size} bytes)")
    if vlrs * 54 > offset - header_size:  # every VLR has a 54-byte header, all before the points
        raise ScanInputError(f"{path.name}: the LAS header promises {vlrs} VLRs, more than fit before its points")
    if head[25] >= 4 and len(head) >= 375:  # LAS 1.4: extended VLRs after the points
        evlr_start = int.from_bytes(head[235:243], "little")
        evlrs = int.from_bytes(head[243:247], "little")
        if evlrs and (evlr_start > size or evlrs * 60 > size - evlr_start):
            raise ScanInputError(f"{path.name}: the LAS header promises {evlrs} EVLRs the file does not hold")


def read_las(path: Path) -> Scan:
    laspy = _laspy()
    _check_header(path)
    try:
        reader = laspy.open(str(path))
    except Exception as error:  # laspy, lazrs and struct raise many types for a bad header
        raise _open_error(path, error) from None
    with reader:
        header = reader.header
        count = int(header.point_count)
        if count == 0:
            raise ScanInputError(f"{path.name}: the file holds no points")
        _check_size(path, header)
        dtype = header.point_format.dtype()
        if header.are_points_compressed:
            records = decompress_records(path, dtype, count, _scratch_dir(path))
        else:
            try:
                records = np.empty(count, dtype=dtype)
            except (MemoryError, ValueError):
                raise ScanInputError(f"{path.name}: the header promises {count} points, more than this "
                                     f"machine can hold") from None
            _read_records(reader, records, path)
    xyz = np.empty((count, 3), dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):  # absurd scales: refused as inf later
        for start in range(0, count, CHUNK):
            part = records[start:start + CHUNK]
            for axis, raw in enumerate("XYZ"):
                xyz[start:start + len(part), axis] = part[raw] * header.scales[axis] + header.offsets[axis]
    fmt = "laz" if header.are_points_compressed else "las"
    return Scan(points=xyz, format=fmt, labels=_labels(records, header),
                source={"header": header, "records": records})


def _read_records(reader, records: np.ndarray, path: Path) -> None:
    """Uncompressed records, chunk by chunk into the one array (never the file twice in memory)."""
    count, done = len(records), 0
    try:
        for chunk in reader.chunk_iterator(CHUNK):
            n = min(len(chunk), count - done)
            records[done:done + n] = chunk.array[:n]
            done += n
            if done == count:
                break
    except Exception as error:  # a stream cut or corrupt midway
        raise ScanInputError(f"{path.name}: the point data is unreadable after {done} of {count} "
                             f"points ({str(error).splitlines()[0] if str(error) else type(error).__name__})") \
            from None
    if done < count:
        raise ScanInputError(f"{path.name}: the header promises {count} points but the file holds only "
                             f"{done} (truncated?)")


def _scratch_dir(path: Path) -> Path:
    """Where the decompressed records go for a moment: beside the file if writable, else /tmp."""
    import os
    import tempfile

    return path.parent if os.access(path.parent, os.W_OK) else Path(tempfile.gettempdir())


def _labels(records: np.ndarray, header) -> np.ndarray | None:
    """Ground truth for `vpr evaluate`: a label/virtual extra dimension, else classification 7
    where any point has it (a --mark output)."""
    laspy = _laspy()
    for name in header.point_format.extra_dimension_names:
        if name.lower() in LABEL_DIMENSIONS:
            return (np.asarray(records[name]) > 0).astype(np.uint8)
    classes = np.asarray(laspy.PackedPointRecord(records, header.point_format).classification)
    virtual = classes == VIRTUAL_CLASS
    return virtual.astype(np.uint8) if virtual.any() else None


def probe_las(path: Path) -> dict:
    laspy = _laspy()
    _check_header(path)
    try:
        with laspy.open(str(path)) as reader:
            header = reader.header
    except Exception as error:
        raise _open_error(path, error) from None
    if header.point_count == 0:
        raise ScanInputError(f"{path.name}: the file holds no points")
    _check_size(path, header)
    return {"points": int(header.point_count), "stations": 1}


def columns_las(scan: Scan) -> dict[str, np.ndarray]:
    laspy = _laspy()
    header = scan.source["header"]
    record = laspy.PackedPointRecord(scan.source["records"], header.point_format)
    return number_columns({name: np.asarray(record[name]) for name in header.point_format.dimension_names
                           if name not in _RAW})


def write_las(scan: Scan, keep: np.ndarray, path: Path, mark: np.ndarray | None = None,
              compress: bool | None = None) -> None:
    laspy = _laspy()
    header = copy.deepcopy(scan.source["header"])
    records = scan.source["records"]
    compress = header.are_points_compressed if compress is None else compress
    with open(path, "w+b") as handle:  # read back too: the fixes below patch the written header
        with laspy.LasWriter(handle, header, do_compress=compress, closefd=False) as writer:
            for start in range(0, len(records), CHUNK):
                part = keep[start:start + CHUNK]
                chunk = laspy.PackedPointRecord(records[start:start + CHUNK][part], header.point_format)
                if mark is not None:
                    virtual = np.asarray(mark[start:start + CHUNK][part], dtype=bool)
                    chunk.classification[virtual] = VIRTUAL_CLASS
                writer.write_points(chunk)
            if header.evlrs:
                writer.write_evlrs(header.evlrs)
        _restore_unused_extra_bytes_bounds(handle, scan.source["header"])
        if scan.source["header"].creation_date is None:
            # The input's creation day and year were 0 (unknown); laspy would write today's date.
            handle.seek(_CREATION_DATE_OFFSET)
            handle.write(b"\0\0\0\0")


def _restore_unused_extra_bytes_bounds(handle, source_header) -> None:
    """laspy resets every extra-bytes dimension's min and max, also those whose options say they
    are unused (the input's writer left zeros there), and reads an undocumented dimension's size
    as flags: put the input's bytes back for those, so the Extra Bytes VLR is the input's except
    for bounds that are meant to describe the points."""
    original = next((v for v in source_header.vlrs
                     if v.user_id == "LASF_Spec" and v.record_id == 4), None)
    if original is None:
        return
    old = original.record_data_bytes()
    handle.seek(94)
    header_size = int.from_bytes(handle.read(2), "little")
    handle.seek(100)
    count = int.from_bytes(handle.read(4), "little")
    position = header_size
    for _ in range(count):
        handle.seek(position)
        vlr = handle.read(54)
        length = int.from_bytes(vlr[20:22], "little")
        if vlr[2:18].rstrip(b"\0") == b"LASF_Spec" and int.from_bytes(vlr[18:20], "little") == 4 \
                and length == len(old):
            new = bytearray(handle.read(length))
            for start in range(0, length, 192):  # one 192-byte struct per dimension
                # Data type 0 (undocumented bytes) uses `options` for its size, not as flags.
                options = old[start + 3] if old[start + 2] else 0
                if not options & 0x02:  # min unused: bytes 64-87 of the struct
                    new[start + 64:start + 88] = old[start + 64:start + 88]
                if not options & 0x04:  # max unused: bytes 88-111
                    new[start + 88:start + 112] = old[start + 88:start + 112]
            handle.seek(position + 54)
            handle.write(bytes(new))
            return
        position += 54 + length


def write_las_table(table: Table, path: Path, compress: bool) -> None:
    """Any scan as LAS 1.4 point format 6 (7 with colour): millimetre scales, the offset at the
    bounding box's lower corner; intensity, colour, classification, returns and GPS time in their
    LAS fields, every other numeric attribute as an extra-bytes dimension."""
    laspy = _laspy()
    columns = number_columns(table.columns)
    colour = all(c in columns for c in ("red", "green", "blue"))
    header = laspy.LasHeader(point_format=7 if colour else 6, version="1.4")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.floor(table.points.min(axis=0)) if len(table) else np.zeros(3)
    standard = set(header.point_format.dimension_names)
    extra = {name: values for name, values in columns.items()
             if name not in standard and name.lower() not in COORDINATES}
    for name, values in extra.items():
        header.add_extra_dim(laspy.ExtraBytesParams(name=name, type=_extra_type(values)))
    data = laspy.LasData(header)
    data.x, data.y, data.z = table.points.T
    for name, values in columns.items():
        if name in standard and name not in ("X", "Y", "Z"):
            info = np.iinfo(data[name].dtype) if np.issubdtype(data[name].dtype, np.integer) else None
            data[name] = np.clip(values, info.min, info.max) if info else values
    for name, values in extra.items():
        data[name] = values
    if table.mark is not None:
        data.classification = np.where(table.mark > 0, VIRTUAL_CLASS, np.asarray(data.classification))
    with open(path, "wb") as handle:  # given a name, laspy would choose compression by its suffix
        data.write(handle, do_compress=compress)


def _extra_type(values: np.ndarray) -> np.dtype:
    dtype = values.dtype
    if dtype == bool:
        return np.dtype("u1")
    return dtype
