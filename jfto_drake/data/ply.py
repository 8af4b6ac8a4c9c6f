"""A small numpy reader and writer for PLY point clouds and triangle meshes.

Only what demonstration sets need: vertex positions ``x, y, z`` and optional
triangle faces. Light: numpy only (no open3d), so loading a demonstration set stays
fast and dependency-free.

Reads
    ``ascii 1.0``, ``binary_little_endian 1.0`` and ``binary_big_endian 1.0`` files
    with any number of elements and properties (scalar or list, every PLY scalar type
    and its ``int8``/``float32``... aliases), e.g. the files ``open3d.io.write_point_cloud``
    and ``write_triangle_mesh`` write (with normals and colours). Only ``vertex.x/y/z``
    and ``face.vertex_indices`` (or ``vertex_index``) are returned; other properties
    (normals, colours, ...) and other elements are read past and dropped.
Writes
    ``binary_little_endian`` (default, ``double`` coordinates: bit-exact round trip)
    or ``ascii`` (``%.17g``: also exact) with ``element vertex`` (x, y, z) and,
    when faces are given, ``element face`` with ``property list uchar int vertex_indices``.
Limits
    Faces are returned only when every face is a triangle (polygons with another
    vertex count raise :class:`PlyError`); no texture coordinates, no ``obj_info``
    semantics, no point colours or normals on output. Binary files with list
    properties whose lengths vary are read with a slower per-row loop.
"""
from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jfto_drake.errors import DemoFormatError

_SCALAR = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
MAX_PLY_BYTES = 2 << 30  #: largest PLY file read (bytes)
_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


class PlyError(DemoFormatError):
    """A PLY file is malformed or uses a feature this reader does not support."""


@dataclass
class _Property:
    name: str
    dtype: str  # numpy type code without byte order
    count_dtype: str | None = None  # set for list properties


@dataclass
class _Element:
    name: str
    count: int
    properties: list[_Property]


def _parse_header(f, path: Path) -> tuple[str, list[_Element]]:
    magic = f.readline()
    if magic.strip() != b"ply":
        raise PlyError(f"file {path}: not a PLY file (first line is {magic[:20]!r}, expected b'ply')")
    fmt = None
    elements: list[_Element] = []
    while True:
        raw = f.readline()
        if not raw:
            raise PlyError(f"file {path}: header has no 'end_header' line (truncated file?)")
        words = raw.decode("ascii", errors="replace").split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        key = words[0]
        if key == "end_header":
            break
        if key == "format":
            if len(words) < 2 or words[1] not in _FORMATS:
                raise PlyError(f"file {path}: unknown PLY format line {raw!r}; expected ascii or binary_*_endian")
            fmt = words[1]
        elif key == "element":
            try:
                elements.append(_Element(words[1], int(words[2]), []))
            except (IndexError, ValueError):
                raise PlyError(f"file {path}: malformed element line {raw!r}") from None
            if elements[-1].count < 0:
                raise PlyError(f"file {path}: element '{words[1]}' declares a negative count {words[2]}; "
                               "the header is corrupt: write the file again")
        elif key == "property":
            if not elements:
                raise PlyError(f"file {path}: property line {raw!r} before any element")
            try:
                if words[1] == "list":
                    prop = _Property(words[4], _SCALAR[words[3]], _SCALAR[words[2]])
                else:
                    prop = _Property(words[2], _SCALAR[words[1]])
            except (IndexError, KeyError):
                raise PlyError(f"file {path}: unsupported property line {raw!r}") from None
            elements[-1].properties.append(prop)
        else:
            raise PlyError(f"file {path}: unexpected header line {raw!r}")
    if fmt is None:
        raise PlyError(f"file {path}: header has no 'format' line")
    return fmt, elements


def _read_binary_element(buf: memoryview, offset: int, el: _Element, bo: str, path: Path):
    """Returns ({property name: array}, new offset). Lists come back as (count, k) arrays."""
    if el.count == 0:
        out = {p.name: np.zeros((0,) if p.count_dtype is None else (0, 0)) for p in el.properties}
        return out, offset
    if all(p.count_dtype is None for p in el.properties):
        dt = np.dtype([(p.name, bo + p.dtype) for p in el.properties])
        need = dt.itemsize * el.count
        if offset + need > len(buf):
            raise PlyError(f"file {path}: element '{el.name}' needs {need} bytes, file is truncated")
        rec = np.frombuffer(buf, dtype=dt, count=el.count, offset=offset)
        return {p.name: rec[p.name].copy() for p in el.properties}, offset + need
    # Fast path: every list in the first row has a length; assume all rows share it, then check.
    fields, cur = [], offset
    for p in el.properties:
        if p.count_dtype is None:
            fields.append((p.name, bo + p.dtype))
            cur += np.dtype(p.dtype).itemsize
        else:
            if cur + np.dtype(p.count_dtype).itemsize > len(buf):
                raise PlyError(f"file {path}: element '{el.name}' is truncated")
            k = int(np.frombuffer(buf, dtype=bo + p.count_dtype, count=1, offset=cur)[0])
            fields.append((p.name + "#n", bo + p.count_dtype))
            fields.append((p.name, bo + p.dtype, (k,)))
            cur += np.dtype(p.count_dtype).itemsize + k * np.dtype(p.dtype).itemsize
    dt = np.dtype(fields)
    need = dt.itemsize * el.count
    if offset + need <= len(buf):
        rec = np.frombuffer(buf, dtype=dt, count=el.count, offset=offset)
        uniform = all(
            np.all(rec[p.name + "#n"] == rec[p.name].shape[1]) for p in el.properties if p.count_dtype
        )
        if uniform:
            return {p.name: rec[p.name].copy().reshape(el.count, -1) for p in el.properties}, offset + need
    # Slow path: lists of varying length.
    out: dict[str, list] = {p.name: [] for p in el.properties}
    for _ in range(el.count):
        for p in el.properties:
            try:
                if p.count_dtype is None:
                    out[p.name].append(np.frombuffer(buf, dtype=bo + p.dtype, count=1, offset=offset)[0])
                    offset += np.dtype(p.dtype).itemsize
                else:
                    k = int(np.frombuffer(buf, dtype=bo + p.count_dtype, count=1, offset=offset)[0])
                    offset += np.dtype(p.count_dtype).itemsize
                    out[p.name].append(np.frombuffer(buf, dtype=bo + p.dtype, count=k, offset=offset).copy())
                    offset += k * np.dtype(p.dtype).itemsize
            except ValueError:
                raise PlyError(f"file {path}: element '{el.name}' is truncated") from None
    return {p.name: (np.array(out[p.name]) if p.count_dtype is None else out[p.name]) for p in el.properties}, offset


def _read_ascii_element(lines, el: _Element, path: Path):
    out: dict[str, list] = {p.name: [] for p in el.properties}
    for row in range(el.count):
        try:
            words = next(lines).split()
        except StopIteration:
            raise PlyError(f"file {path}: element '{el.name}' has {row} of {el.count} rows (truncated file)") from None
        i = 0
        try:
            for p in el.properties:
                if p.count_dtype is None:
                    out[p.name].append(float(words[i]))
                    i += 1
                else:
                    k = int(words[i])
                    out[p.name].append([float(w) for w in words[i + 1 : i + 1 + k]])
                    if len(out[p.name][-1]) != k:
                        raise IndexError
                    i += 1 + k
        except (IndexError, ValueError):
            raise PlyError(f"file {path}: element '{el.name}' row {row} is malformed: {' '.join(words)[:80]!r}") from None
    res = {}
    for p in el.properties:
        vals = out[p.name]
        if p.count_dtype is None:
            res[p.name] = np.asarray(vals, dtype=p.dtype)
        elif not vals:
            res[p.name] = np.zeros((0, 0), dtype=p.dtype)
        elif len({len(v) for v in vals}) == 1:
            res[p.name] = np.asarray(vals, dtype=p.dtype).reshape(el.count, -1)
        else:
            res[p.name] = [np.asarray(v, dtype=p.dtype) for v in vals]
    return res


def read_ply(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a PLY file -> ``(V (N,3) float64 vertex positions, F (M,3) int64 triangles or None)``.

    ``F`` is None when the file has no ``face`` element. Raises :class:`PlyError`
    (a :class:`~jfto_drake.errors.DemoFormatError`) naming the file for anything
    malformed, truncated or unsupported, and ``FileNotFoundError`` when it is missing.
    """
    path = Path(path)
    if path.is_symlink() and not Path(os.path.realpath(path)).is_file():
        raise PlyError(f"file {path}: is a link to {os.path.realpath(path)}, which is not a file")
    if path.exists() and not path.is_file():
        raise PlyError(f"file {path}: is not a regular file (a directory, device or pipe)")
    if path.exists() and path.stat().st_size > MAX_PLY_BYTES:
        raise PlyError(f"file {path}: {path.stat().st_size} bytes, more than the {MAX_PLY_BYTES} a cloud may hold")
    data = path.read_bytes()
    f = io.BytesIO(data)
    fmt, elements = _parse_header(f, path)
    bo = _FORMATS[fmt]
    values: dict[str, dict] = {}
    if bo is None:
        lines = iter(ln for ln in f.read().decode("ascii", errors="replace").splitlines() if ln.strip())
        for el in elements:
            values[el.name] = _read_ascii_element(lines, el, path)
        extra = sum(1 for _ in lines)
        if extra:
            raise PlyError(f"file {path}: {extra} more row(s) than the header's element counts declare "
                           f"({', '.join(f'{e.name} {e.count}' for e in elements)}); fix the counts or write the file again")
    else:
        buf = memoryview(data)
        offset = f.tell()
        for el in elements:
            values[el.name], offset = _read_binary_element(buf, offset, el, bo, path)
        if offset != len(buf):
            raise PlyError(f"file {path}: {len(buf) - offset} bytes after the elements the header declares "
                           f"({', '.join(f'{e.name} {e.count}' for e in elements)}); fix the counts or write the file again")
    if "vertex" not in values:
        raise PlyError(f"file {path}: no 'vertex' element")
    vert = values["vertex"]
    missing = [c for c in "xyz" if c not in vert]
    if missing:
        raise PlyError(f"file {path}: vertex element lacks propert{'y' if len(missing) == 1 else 'ies'} {missing}")
    V = np.stack([np.asarray(vert[c], dtype=np.float64) for c in "xyz"], axis=-1).reshape(-1, 3)
    F = None
    if "face" in values:
        face = values["face"]
        key = "vertex_indices" if "vertex_indices" in face else "vertex_index" if "vertex_index" in face else None
        if key is None:
            raise PlyError(f"file {path}: face element lacks a 'vertex_indices' list property")
        idx = face[key]
        if isinstance(idx, list) or (idx.ndim == 2 and idx.shape[1] != 3 and idx.shape[0] > 0):
            raise PlyError(f"file {path}: faces are not all triangles; triangulate the mesh first")
        F = np.asarray(idx, dtype=np.int64).reshape(-1, 3)
    return V, F


def write_ply(
    path: str | os.PathLike,
    vertices: np.ndarray,
    faces: np.ndarray | None = None,
    *,
    ascii: bool = False,
    comment: str = "written by jfto_drake",
) -> None:
    """Write vertex positions (N,3) (as ``double``) and optional triangles (M,3) to ``path``.

    Binary little-endian by default (bit-exact); ``ascii=True`` writes ``%.17g`` text
    (also exact for float64). Face indices must fit in ``int32``.
    """
    V = np.ascontiguousarray(vertices, dtype="<f8")
    if V.ndim != 2 or V.shape[1] != 3:
        raise PlyError(f"file {path}: vertices must have shape (N, 3), got {V.shape}")
    F = None
    if faces is not None:
        F = np.asarray(faces)
        if F.ndim != 2 or F.shape[1] != 3:
            raise PlyError(f"file {path}: faces must have shape (M, 3), got {F.shape}")
        if F.size and (F.min() < 0 or F.max() >= max(len(V), 1) or F.max() > np.iinfo(np.int32).max):
            raise PlyError(f"file {path}: face indices must lie in [0, {len(V) - 1}]")
        F = F.astype("<i4")
    header = ["ply", f"format {'ascii' if ascii else 'binary_little_endian'} 1.0"]
    if comment:
        header.append(f"comment {comment}")
    header += [f"element vertex {len(V)}", "property double x", "property double y", "property double z"]
    if F is not None:
        header += [f"element face {len(F)}", "property list uchar int vertex_indices"]
    header.append("end_header")
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        if ascii:
            if len(V):
                np.savetxt(f, V, fmt="%.17g")
            if F is not None and len(F):
                np.savetxt(f, np.hstack([np.full((len(F), 1), 3), F]), fmt="%d")
        else:
            f.write(V.tobytes())
            if F is not None:
                rec = np.empty(len(F), dtype=[("n", "u1"), ("i", "<i4", (3,))])
                rec["n"] = 3
                rec["i"] = F
                f.write(rec.tobytes())
