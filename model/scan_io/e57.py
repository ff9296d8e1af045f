"""E57 (ASTM E2807) through libE57, the library under pye57: every scan (data3D entry) of a file,
cartesian or spherical, with all its point fields, pose, images and extensions.

pye57's own readers refuse fields they do not know (testWithNormals.e57's `nor:normalX`, unless
told `ignore_unsupported_fields`) and its writer keeps only a few fields in single precision, so
this module talks to libE57 directly (model/scan_io/e57_tree.py) and reads every field the
prototype declares. Each scan becomes a Station: its pose (rotation quaternion, translation) takes
its points from the scan's own frame into the file's. `Scan.points` is in the file's frame.

Points whose cartesianInvalidState / sphericalInvalidState is not 0 (no return, or direction only)
are in no station: the method never sees them, the writer keeps them like any kept point.

Writing rebuilds the file's whole tree: same scans, names, GUIDs, poses, bounds, prototypes
(precision, scaled integers), images and extensions, with the kept points; a structured scan's
groupingByLine table is recomputed for them. --mark adds the extension field `vpr:virtual`
(an Integer 0..1 under the namespace below): E57 has no classification of its own.
"""
from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np

from model.errors import ScanInputError
from model.scan_io.pose import matrix_quaternion, quaternion_matrix
from model.scan_io.scan import Scan, Station
from model.scan_io.table import Table, common_name, number_columns

VPR_PREFIX = "vpr"
VPR_URI = "urn:vpr:e57:virtual-points:1.0"
VIRTUAL_FIELD = f"{VPR_PREFIX}:virtual"
CARTESIAN = ("cartesianX", "cartesianY", "cartesianZ")
SPHERICAL = ("sphericalRange", "sphericalAzimuth", "sphericalElevation")
INVALID = ("cartesianInvalidState", "sphericalInvalidState")
GROUPS = "/pointGroupingSchemes/groupingByLine/groups"


def _libe57():
    from pye57 import libe57  # imported on use, as the other format libraries

    return libe57


def _message(error: Exception) -> str:
    text = str(error).strip().splitlines()
    return text[0].strip() if text else type(error).__name__


def _open(path: Path):
    libe57 = _libe57()
    try:
        return libe57.ImageFile(str(path), "r")
    except Exception as error:  # E57Exception for a bad checksum, signature, length or XML
        raise ScanInputError(f"{path.name}: not a readable E57 file ({_message(error)})") from None


def read_e57(path: Path) -> Scan:
    from model.scan_io import e57_tree

    imf = _open(path)
    data: dict[str, dict[str, np.ndarray]] = {}
    blocks: dict[str, np.ndarray] = {}

    def on_cv(cv_path, prototype, node):
        block = _cartesian_block(prototype, node.childCount())
        into = None
        if block is not None:
            blocks[cv_path] = block
            into = dict(zip(CARTESIAN, block.T))
        data[cv_path] = e57_tree.read_cv(imf, node, prototype, into=into)
        if block is not None:
            for array in (block, *into.values()):
                array.flags.writeable = False   # the file's fields, which the writer keeps
        return cv_path

    try:
        tree = e57_tree.snapshot(imf.root(), imf, on_cv)
        extensions = [(imf.extensionsPrefix(i), imf.extensionsUri(i)) for i in range(imf.extensionsCount())]
    except ScanInputError as error:
        raise ScanInputError(f"{path.name}: {error}") from None
    except Exception as error:
        raise ScanInputError(f"{path.name}: not a readable E57 file ({_message(error)})") from None
    finally:
        imf.close()
    scans = (e57_tree.get(tree, "data3D") or ("vector", True, []))[2]
    if not scans:
        raise ScanInputError(f"{path.name}: the E57 file holds no scans (data3D is empty)")
    points, stations, layout, labels = [], [], [], []
    offset = 0
    for number, scan_tree in enumerate(scans):
        cv = e57_tree.get(scan_tree, "points")
        if cv is None or cv[0] != "cv":
            raise ScanInputError(f"{path.name}: E57 scan {number} has no points")
        fields = data[cv[3]]
        world, station = _scan_points(scan_tree, cv[1], fields, number, offset, path.name, blocks.get(cv[3]))
        points.append(world)
        stations.append(station)
        count = len(world)
        layout.append((cv[3], offset, count))
        labels.append(fields.get(VIRTUAL_FIELD))
        offset += count
    if offset == 0:
        raise ScanInputError(f"{path.name}: the file holds no points (its scans are empty)")
    scan = Scan(points=points[0] if len(points) == 1 else np.concatenate(points), format="e57", stations=stations,
                source={"tree": tree, "extensions": extensions, "data": data, "scans": layout})
    if all(label is not None for label in labels):
        scan.labels = (np.concatenate(labels) > 0).astype(np.uint8)
    return scan


def _field(fields: dict, prototype: tuple, name: str) -> np.ndarray:
    """A field's values as float64, scaled integers scaled."""
    leaf = dict(prototype[1])[name]
    values = fields[name].astype(np.float64)
    return values * leaf[4] + leaf[5] if leaf[0] == "sint" else values


def _cartesian_block(prototype: tuple, count: int) -> np.ndarray | None:
    """Where a scan's x, y, z are double-precision floats: one (count, 3) array, column-major, to
    read them into. Its columns are the fields the writer keeps and its rows the sensor-frame
    points the method reads, so a 10M-point scan holds its coordinates once (240 MB) instead of
    as fields and again as points."""
    leaves = dict(prototype[1])
    if not all(c in leaves and leaves[c][0] == "float" and leaves[c][2] for c in CARTESIAN):
        return None
    return np.empty((count, 3), dtype=np.float64, order="F")


def _scan_points(scan_tree, prototype, fields, number, offset, name, block=None):
    """The scan's points in the file's frame, and its Station. `block`: its x, y, z as read
    (_cartesian_block), shared with `fields` and never written to."""
    from model.scan_io import e57_tree

    if block is not None:
        local = block
        spherical = False
    elif all(c in fields for c in CARTESIAN):
        local = np.column_stack([_field(fields, prototype, c) for c in CARTESIAN])
        spherical = False
    elif all(c in fields for c in SPHERICAL):
        r, azimuth, elevation = (_field(fields, prototype, c) for c in SPHERICAL)
        local = np.column_stack([r * np.cos(elevation) * np.cos(azimuth),
                                 r * np.cos(elevation) * np.sin(azimuth), r * np.sin(elevation)])
        spherical = True
    else:
        raise ScanInputError(f"{name}: E57 scan {number} has neither cartesian nor spherical coordinates "
                             f"(fields {sorted(fields)})")
    state = INVALID[1] if spherical else INVALID[0]
    invalid = fields[state] != 0 if state in fields else np.zeros(len(local), dtype=bool)
    pose = e57_tree.get(scan_tree, "pose")
    q = [e57_tree.value(scan_tree, f"pose/rotation/{k}", d) for k, d in zip("wxyz", (1.0, 0.0, 0.0, 0.0))]
    rotation = quaternion_matrix(q)
    translation = np.array([e57_tree.value(scan_tree, f"pose/translation/{k}", 0.0) for k in "xyz"])
    # In place where the pose allows (a 10M-point scan's coordinates are 240 MB per copy), never
    # in the block: it is the file's fields.
    world = local if np.allclose(rotation, np.eye(3)) else local @ rotation.T
    if translation.any():
        if world is block:
            world = world + translation
        else:
            world += translation
    if invalid.any():
        rows = np.flatnonzero(invalid)
        if not np.isfinite(world[rows]).all():
            world = world.copy() if world is block else world
            world[rows] = np.nan_to_num(world[rows])
    # Spherical coordinates are the sensor's own by definition; cartesian ones only with a pose.
    pose_known = pose is not None or spherical
    station = Station(index=offset + np.flatnonzero(~invalid), rotation=rotation, translation=translation,
                      name=str(e57_tree.value(scan_tree, "name", f"scan {number}")), pose_known=pose_known,
                      sensor_frame=block if pose_known and block is not None and world is not block else None,
                      sensor_first=offset)
    return world, station


def probe_e57(path: Path) -> dict:
    imf = _open(path)
    try:
        root = imf.root()
        if not root.isDefined("data3D"):
            raise ScanInputError(f"{path.name}: the E57 file holds no scans (no data3D)")
        data3d = root["data3D"]  # indexing casts to the node's own type
        counts = []
        for i in range(data3d.childCount()):
            scan = data3d[i]
            counts.append(scan["points"].childCount() if scan.isDefined("points") else 0)
    except ScanInputError:
        raise
    except Exception as error:
        raise ScanInputError(f"{path.name}: not a readable E57 file ({_message(error)})") from None
    finally:
        imf.close()
    if not counts:
        raise ScanInputError(f"{path.name}: the E57 file holds no scans (data3D is empty)")
    if sum(counts) == 0:
        raise ScanInputError(f"{path.name}: the file holds no points (its scans are empty)")
    return {"points": int(sum(counts)), "stations": len(counts)}


def columns_e57(scan: Scan) -> dict[str, np.ndarray]:
    """Per-point fields common to every scan (scaled integers scaled), coordinates excluded."""
    from model.scan_io import e57_tree

    src = scan.source
    scans = e57_tree.get(src["tree"], "data3D")[2]
    per_scan = []
    for scan_tree, (key, _, _) in zip(scans, src["scans"]):
        prototype = e57_tree.get(scan_tree, "points")[1]
        fields = src["data"][key]
        skip = set(CARTESIAN) | set(SPHERICAL) | set(INVALID) | {VIRTUAL_FIELD}
        per_scan.append({name: _field(fields, prototype, name) if dict(prototype[1])[name][0] != "int"
                         else fields[name] for name in fields if name not in skip})
    shared = set.intersection(*(set(p) for p in per_scan)) if per_scan else set()
    return number_columns({common_name(name): np.concatenate([p[name] for p in per_scan])
                           for name in per_scan[0] if name in shared} if per_scan else {})


def _replace(tree: tuple, path: list[str], new) -> tuple:
    """A copy of a snapshot with the node at `path` replaced."""
    if not path:
        return new
    head, rest = path[0], path[1:]
    if tree[0] == "struct":
        children = [(name, _replace(child, rest, new) if name == head else child) for name, child in tree[1]]
        return ("struct", children)
    children = list(tree[2])
    children[int(head)] = _replace(children[int(head)], rest, new)
    return ("vector", tree[1], children)


def _with_virtual_field(tree: tuple, layout) -> tuple:
    from model.scan_io import e57_tree

    for number in range(len(layout)):
        cv = e57_tree.get(tree, f"data3D/{number}/points")
        fields = [(n, c) for n, c in cv[1][1] if n != VIRTUAL_FIELD] + [(VIRTUAL_FIELD, ("int", 0, 0, 1))]
        tree = _replace(tree, ["data3D", str(number), "points"], ("cv", ("struct", fields), cv[2], cv[3]))
    return tree


def write_e57(scan: Scan, keep: np.ndarray, path: Path, mark: np.ndarray | None = None) -> None:
    src = scan.source
    tree, extensions = src["tree"], list(src["extensions"])
    if mark is not None:
        tree = _with_virtual_field(tree, src["scans"])
        if VPR_PREFIX not in (prefix for prefix, _ in extensions):
            extensions.append((VPR_PREFIX, VPR_URI))
    by_key = {key: (offset, count) for key, offset, count in src["scans"]}

    def cv_data(key):
        arrays = src["data"].get(key, {})
        base = key[: -len(GROUPS)] + "/points" if key.endswith(GROUPS) else None
        if key in by_key:
            offset, count = by_key[key]
            kept = keep[offset:offset + count]
            out = {name: values[kept] for name, values in arrays.items()}
            if mark is not None:
                out[VIRTUAL_FIELD] = np.asarray(mark[offset:offset + count][kept], dtype=np.uint8)
            return out, int(kept.sum())
        if base in by_key:  # a grouping table: lines as runs of point indices, moved to the kept ones
            offset, count = by_key[base]
            before = np.concatenate([[0], np.cumsum(keep[offset:offset + count])])
            start = np.clip(arrays["startPointIndex"].astype(np.int64), 0, count)
            end = np.clip(start + arrays["pointCount"].astype(np.int64), 0, count)
            out = dict(arrays)
            out["startPointIndex"] = before[start].astype(arrays["startPointIndex"].dtype)
            out["pointCount"] = (before[end] - before[start]).astype(arrays["pointCount"].dtype)
            return out, len(start)
        count = len(next(iter(arrays.values()))) if arrays else 0
        return arrays, count

    write_tree(path, tree, extensions, cv_data)


def write_tree(path: Path, tree: tuple, extensions, cv_data) -> None:
    """A new E57 file holding `tree`; compressed vectors get their records from cv_data(key)."""
    libe57 = _libe57()
    from model.scan_io import e57_tree

    imf = libe57.ImageFile(str(path), "w")
    try:
        for prefix, uri in extensions:
            imf.extensionsAdd(prefix, uri)
        root = imf.root()
        pending: list = []
        for name, child in tree[1]:
            root.set(name, e57_tree.build(child, imf, pending, f"/{name}"))
        for _, node, snap in pending:
            if snap[0] == "blob":
                e57_tree.write_blob(node, snap[1])
            else:
                arrays, count = cv_data(snap[3])
                e57_tree.write_cv(imf, node, snap[1], arrays, count)
        imf.close()
    except BaseException:
        imf.cancel()  # removes the half-written file
        raise


# Table columns (common names) -> E57 standard point fields.
E57_FIELDS = {"intensity": "intensity", "red": "colorRed", "green": "colorGreen", "blue": "colorBlue",
              "row": "rowIndex", "column": "columnIndex", "return_index": "returnIndex",
              "return_number": "returnIndex", "number_of_returns": "returnCount", "gps_time": "timeStamp"}


def _leaf(values: np.ndarray) -> tuple:
    if np.issubdtype(values.dtype, np.integer) or values.dtype == bool:
        low, high = (int(values.min()), int(values.max())) if values.size else (0, 0)
        return ("int", low, low, high)
    return ("float", 0.0, True, float(np.finfo(np.float64).min), float(np.finfo(np.float64).max))


def write_e57_table(table: Table, path: Path) -> None:
    """Any scan as E57: one data3D scan per station, its points in its sensor frame (double
    precision) under its pose; intensity, colour, row/column, returns and time as E57's fields."""
    columns = number_columns(table.columns)
    fields = {}
    for name, values in columns.items():
        target = E57_FIELDS.get(name)
        if target and target not in fields.values():
            fields[name] = target
    if "return_number" in fields and np.asarray(columns["return_number"]).min(initial=1) >= 1:
        columns = {**columns, "return_number": np.asarray(columns["return_number"]) - 1}  # E57 counts from 0
    table.dropped += [name for name in columns if name not in fields]
    stations = table.stations or [None]
    double = ("float", 0.0, True, float(np.finfo(np.float64).min), float(np.finfo(np.float64).max))
    scans, data = [], {}
    for number, station in enumerate(stations):
        index = np.arange(len(table)) if station is None else station.index
        rotation = np.eye(3) if station is None else station.rotation
        translation = np.zeros(3) if station is None else station.translation
        local = (table.points[index] - translation) @ rotation
        arrays = {c: local[:, k] for k, c in enumerate(CARTESIAN)}
        arrays.update({fields[n]: np.asarray(columns[n])[index] for n in fields})
        if table.mark is not None:
            arrays[VIRTUAL_FIELD] = np.asarray(table.mark, dtype=np.uint8)[index]
        prototype = [(c, double) for c in CARTESIAN] + [(fields[n], _leaf(np.asarray(columns[n]))) for n in fields]
        if table.mark is not None:
            prototype.append((VIRTUAL_FIELD, ("int", 0, 0, 1)))
        key = f"/data3D/{number}/points"
        data[key] = (arrays, len(index))
        w, x, y, z = matrix_quaternion(rotation)
        scans.append(("struct", [
            ("guid", ("str", "{%s}" % uuid.uuid4())),
            ("name", ("str", station.name if station is not None and station.name else f"scan {number}")),
            ("pose", ("struct", [
                ("rotation", ("struct", [(k, ("float", float(v), True, double[3], double[4]))
                                         for k, v in zip("wxyz", (w, x, y, z))])),
                ("translation", ("struct", [(k, ("float", float(v), True, double[3], double[4]))
                                            for k, v in zip("xyz", translation)]))])),
            ("points", ("cv", ("struct", prototype), ("vector", True, []), key)),
        ]))
    tree = ("struct", [
        ("formatName", ("str", "ASTM E57 3D Imaging Data File")),
        ("guid", ("str", "{%s}" % uuid.uuid4())),
        ("versionMajor", ("int", 1, 0, 2 ** 31)), ("versionMinor", ("int", 0, 0, 2 ** 31)),
        ("coordinateMetadata", ("str", "")),
        ("data3D", ("vector", True, scans)), ("images2D", ("vector", True, [])),
    ])
    extensions = [(VPR_PREFIX, VPR_URI)] if table.mark is not None else []
    write_tree(path, tree, extensions, lambda key: data[key])
