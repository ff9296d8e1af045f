"""E57 node trees as plain Python values, and back.

A Scan from an E57 file keeps the file's whole XML tree (every scan's metadata, poses, images,
extensions) as nested tuples, so the writer can rebuild the same tree around the kept points
without the input file still being open or even present. Compressed vectors (points, grouping
tables) are read into numpy arrays, field by field, in chunks.

  ("struct", [(name, child), ...])      ("vector", allow_hetero, [child, ...])
  ("int", value, min, max)              ("sint", raw, min, max, scale, offset)
  ("float", value, double, min, max)    ("str", value)
  ("blob", bytes)                       ("cv", prototype, codecs, key)  key: where its data is
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from pye57 import libe57
from pye57.utils import get_node

from model.errors import ScanInputError

CHUNK = 1 << 20
NodeT = libe57.NodeType


def _dtype(leaf: tuple) -> np.dtype:
    """The buffer type for one prototype field. libE57's bindings take b B h H q (not i/I/l: its
    'l' is 32-bit), f and d; scaled integers are read raw, so they are written back exactly."""
    kind = leaf[0]
    if kind == "float":
        return np.dtype(np.float64 if leaf[2] else np.float32)
    if kind in ("int", "sint"):
        low, high = leaf[2], leaf[3]
        for candidate in (np.int8, np.uint8, np.int16, np.uint16):
            info = np.iinfo(candidate)
            if kind == "int" and info.min <= low and high <= info.max:
                return np.dtype(candidate)
        return np.dtype(np.longlong)
    raise ScanInputError(f"E57 point fields of type {kind!r} are not supported")


def prototype_fields(prototype: tuple, prefix: str = "") -> list[tuple[str, tuple]]:
    """(path, leaf) of every field of a compressed vector's prototype, nested structures flattened."""
    fields = []
    for name, child in prototype[1]:
        path = f"{prefix}{name}"
        if child[0] == "struct":
            fields += prototype_fields(child, path + "/")
        elif child[0] in ("vector", "cv", "blob", "str"):
            raise ScanInputError(f"E57 point field {path!r} is a {child[0]}: not supported")
        else:
            fields.append((path, child))
    return fields


def snapshot(node, imf, on_cv: Callable[[str, tuple, object], str], path: str = "") -> tuple:
    # libE57's bindings hand out typed nodes (pye57.utils.get_node casts by type), so dispatch on class.
    if isinstance(node, libe57.Node):
        node = _typed(node)
    if isinstance(node, libe57.StructureNode):
        return ("struct", [(child.elementName(), snapshot(child, imf, on_cv, f"{path}/{child.elementName()}"))
                           for child in (get_node(node, i) for i in range(node.childCount()))])
    if isinstance(node, libe57.VectorNode):
        return ("vector", bool(node.allowHeteroChildren()),
                [snapshot(get_node(node, i), imf, on_cv, f"{path}/{i}") for i in range(node.childCount())])
    if isinstance(node, libe57.IntegerNode):
        return ("int", node.value(), node.minimum(), node.maximum())
    if isinstance(node, libe57.ScaledIntegerNode):
        return ("sint", node.rawValue(), node.minimum(), node.maximum(), node.scale(), node.offset())
    if isinstance(node, libe57.FloatNode):
        return ("float", node.value(), node.precision() == libe57.FloatPrecision.E57_DOUBLE,
                node.minimum(), node.maximum())
    if isinstance(node, libe57.StringNode):
        return ("str", node.value())
    if isinstance(node, libe57.BlobNode):
        data = np.empty(node.byteCount(), dtype=np.uint8)
        if data.size:
            node.read(data, 0, data.size)
        return ("blob", data.tobytes())
    if isinstance(node, libe57.CompressedVectorNode):
        prototype = snapshot(node.prototype(), imf, on_cv, path + "/prototype")
        codecs = snapshot(node.codecs(), imf, on_cv, path + "/codecs")
        return ("cv", prototype, codecs, on_cv(path, prototype, node))
    raise ScanInputError(f"unknown E57 node {node!r} at {path or '/'}")


_CASTS = {
    NodeT.E57_BLOB: "BlobNode", NodeT.E57_COMPRESSED_VECTOR: "CompressedVectorNode",
    NodeT.E57_FLOAT: "FloatNode", NodeT.E57_INTEGER: "IntegerNode",
    NodeT.E57_SCALED_INTEGER: "ScaledIntegerNode", NodeT.E57_STRING: "StringNode",
    NodeT.E57_STRUCTURE: "StructureNode", NodeT.E57_VECTOR: "VectorNode",
}


def _typed(node):
    return getattr(libe57, _CASTS[node.type()])(node)


def read_cv(imf, node, prototype: tuple, into: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Every field of a compressed vector, in its own dtype, read chunk by chunk; a field named in
    `into` is read into that array (of the field's dtype and the vector's length)."""
    count = node.childCount()
    fields = prototype_fields(prototype)
    into = into or {}
    out = {path: np.empty(count, dtype=_dtype(leaf)) for path, leaf in fields if path not in into}
    for path, leaf in fields:
        if path in into:
            if into[path].shape != (count,) or into[path].dtype != _dtype(leaf):
                raise ValueError(f"{path}: needs ({count},) {_dtype(leaf)}, not {into[path].shape} {into[path].dtype}")
            out[path] = into[path]
    if count == 0 or not fields:
        return out
    size = min(count, CHUNK)
    chunks = {path: np.empty(size, dtype=out[path].dtype) for path in out}
    buffers = libe57.VectorSourceDestBuffer()
    for path, leaf in fields:
        buffers.append(libe57.SourceDestBuffer(imf, path, chunks[path], size, True, leaf[0] != "sint"))
    reader = node.reader(buffers)
    try:
        done = 0
        while done < count:
            got = reader.read()
            if got == 0:
                break
            for path in out:
                out[path][done:done + got] = chunks[path][:got]
            done += got
    finally:
        reader.close()
    if done != count:
        raise ScanInputError(f"the E57 file holds {done} of the {count} records it promises (truncated?)")
    return out


def get(tree: tuple, path: str):
    """The child at a slash path of a snapshot, or None."""
    node = tree
    for part in path.strip("/").split("/"):
        if node is None:
            return None
        if node[0] == "struct":
            node = dict(node[1]).get(part)
        elif node[0] == "vector":
            node = node[2][int(part)] if part.isdigit() and int(part) < len(node[2]) else None
        else:
            return None
    return node


def value(tree: tuple, path: str, default=None):
    node = get(tree, path)
    if node is None:
        return default
    if node[0] == "sint":
        return node[1] * node[4] + node[5]
    return node[1] if node[0] in ("int", "float", "str") else default


def build(tree: tuple, imf, pending: list, path: str = ""):
    """The libE57 node of a snapshot. Compressed vectors and blobs can only be filled once
    attached to the file's tree, so they go to `pending` as (path, node, snapshot)."""
    kind = tree[0]
    if kind == "struct":
        node = libe57.StructureNode(imf)
        for name, child in tree[1]:
            node.set(name, build(child, imf, pending, f"{path}/{name}"))
        return node
    if kind == "vector":
        node = libe57.VectorNode(imf, tree[1])
        for i, child in enumerate(tree[2]):
            if child[0] == "blob":
                raise ScanInputError("an E57 vector of blobs cannot be written by libE57's bindings")
            node.append(build(child, imf, pending, f"{path}/{i}"))
        return node
    if kind == "int":
        return libe57.IntegerNode(imf, tree[1], tree[2], tree[3])
    if kind == "sint":
        return libe57.ScaledIntegerNode(imf, tree[1], tree[2], tree[3], tree[4], tree[5])
    if kind == "float":
        precision = libe57.FloatPrecision.E57_DOUBLE if tree[2] else libe57.FloatPrecision.E57_SINGLE
        return libe57.FloatNode(imf, tree[1], precision, tree[3], tree[4])
    if kind == "str":
        return libe57.StringNode(imf, tree[1])
    if kind == "blob":
        node = libe57.BlobNode(imf, len(tree[1]))
        pending.append((path, node, tree))
        return node
    if kind == "cv":
        node = libe57.CompressedVectorNode(imf, build(tree[1], imf, pending, path + "/prototype"),
                                           build(tree[2], imf, pending, path + "/codecs"))
        pending.append((path, node, tree))
        return node
    raise ValueError(f"unknown snapshot kind {kind!r}")


def write_cv(imf, node, prototype: tuple, data: dict[str, np.ndarray], count: int) -> None:
    fields = prototype_fields(prototype)
    size = max(1, min(count, CHUNK))
    chunks = {path: np.empty(size, dtype=_dtype(leaf)) for path, leaf in fields}
    buffers = libe57.VectorSourceDestBuffer()
    for path, leaf in fields:
        buffers.append(libe57.SourceDestBuffer(imf, path, chunks[path], size, True, leaf[0] != "sint"))
    writer = node.writer(buffers)
    try:
        for start in range(0, count, size):
            n = min(size, count - start)
            for path in chunks:
                chunks[path][:n] = data[path][start:start + n]
            writer.write(n)
    finally:
        writer.close()


def write_blob(node, data: bytes) -> None:
    if data:
        buffer = np.frombuffer(data, dtype=np.uint8).copy()
        node.write(buffer, 0, buffer.size)
