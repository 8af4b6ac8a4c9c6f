"""Opening the project's files safely: npz/npy, JSON, safetensors, and output paths.

Every reader takes the error class of the format it serves (``DemoFormatError``,
``RecordingError``, ``CheckpointError``, ``PlanFormatError``) and turns every
low-level failure (a truncated zip, a pickle, a header that declares 10**12 floats,
JSON nested 100000 deep, a link to a text file, NaN weights) into that error, with the
file, the field and what to do. Sizes and shapes are read from headers and bounded
before any array is allocated; nothing is unpickled; nothing on disk is written.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import stat
import struct
import tempfile
import zipfile
import zlib
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from jfto_drake.errors import JftoError

#: Largest array one npz member may declare (bytes). Demonstrations, plans and
#: recordings hold at most a few MB; the bound keeps a lying header from allocating.
MAX_ARRAY_BYTES = 1 << 30
#: Largest sum of the arrays of one npz archive (bytes).
MAX_ARCHIVE_BYTES = 1 << 31
#: Most members one npz archive may hold.
MAX_ARCHIVE_MEMBERS = 256
#: Largest JSON file read (bytes): report.json and simulation.json stay below a few MB.
MAX_JSON_BYTES = 64 << 20
#: Deepest bracket nesting accepted in a JSON file (our files nest at most 5 deep).
MAX_JSON_DEPTH = 64
#: Largest safetensors header (bytes); safetensors itself allows 100 MB.
MAX_SAFETENSORS_HEADER = 100 << 20
#: Largest safetensors file read (bytes).
MAX_SAFETENSORS_BYTES = 4 << 30

_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
_NPY_MAGIC = b"\x93NUMPY"
_NUMERIC_KINDS = "biuf"
#: Deflate expands at most ~1032:1, so a member declaring more lies about its size.
_MAX_DEFLATE_RATIO = 1100


class OutputPathError(JftoError):
    """An output location (``--out``) cannot be written."""


def fail(error: type[JftoError], path, what: str, field: str | None = None, todo: str | None = None) -> JftoError:
    """The error ``error("file PATH: field 'F': WHAT; TODO")`` (field and todo optional)."""
    msg = f"file {path}: "
    if field is not None:
        msg += f"field '{field}': "
    msg += what
    if todo:
        msg += f"; {todo}"
    return error(msg)


def _describe_magic(head: bytes) -> str:
    if not head:
        return "the file is empty"
    if head[:1] == b"\x80":
        return "it is a Python pickle (never unpickled)"
    if head.startswith(_NPY_MAGIC):
        return "it is a single .npy array, not an .npz archive"
    if head.lstrip()[:1] in (b"{", b"["):
        return "it looks like JSON text"
    return f"it starts with {head[:8]!r}"


def check_regular_file(path, error: type[JftoError], *, todo: str | None = None) -> Path:
    """``path`` as a Path when it is a regular file or a link to one; ``error`` otherwise.

    A link is followed (content-addressed stores link to files named by hash); what it
    points to is then checked by its contents, not its name.
    """
    p = Path(path)
    if p.is_symlink():
        target = Path(os.path.realpath(p))
        if not target.is_file():
            raise fail(error, p, f"is a link to {target}, which is not a file (missing, a directory or a loop)",
                       todo=todo or "replace the link by the file")
    try:
        st = p.stat()
    except FileNotFoundError:
        raise fail(error, p, "missing", todo=todo) from None
    except OSError as err:
        raise fail(error, p, f"cannot be opened ({err.strerror or err})", todo=todo) from None
    if not stat.S_ISREG(st.st_mode):
        raise fail(error, p, "is not a regular file (a directory, device or pipe)", todo=todo)
    return p


# -- npz / npy ---------------------------------------------------------------------------
def _read_npy_header(f, name: str, error, path, max_bytes: int, kinds: str):
    """(shape, fortran_order, dtype, data bytes) from an .npy stream, bounded before allocation."""
    try:
        version = np.lib.format.read_magic(f)
    except ValueError as err:
        raise fail(error, path, f"not an .npy array ({err})", field=name, todo="rewrite the file with numpy.savez") from None
    try:
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f, max_header_size=10000)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f, max_header_size=10000)
        else:
            raise fail(error, path, f".npy format version {version} is not one numpy writes (1.0, 2.0, 3.0)",
                       field=name, todo="rewrite the file with numpy.savez")
    except (ValueError, SyntaxError, TypeError, struct.error, EOFError) as err:
        raise fail(error, path, f"malformed .npy header ({err})", field=name,
                   todo="rewrite the file with numpy.savez") from None
    if dtype.hasobject or dtype.fields is not None or dtype.kind not in kinds:
        raise fail(error, path, f"has dtype {dtype}, not a plain numeric array (object arrays would need pickle)",
                   field=name, todo="store a numeric array")
    if any(int(s) < 0 for s in shape):
        raise fail(error, path, f"header declares a negative shape {shape}", field=name)
    count = math.prod(int(s) for s in shape)
    nbytes = count * dtype.itemsize
    if nbytes > max_bytes:
        raise fail(error, path, f"header declares shape {shape} of {dtype} ({nbytes} bytes), more than the "
                   f"{max_bytes} bytes allowed", field=name, todo="the file is corrupt or not one of ours")
    return shape, fortran, dtype, nbytes


def _read_npy_data(f, shape, fortran, dtype, nbytes, name, error, path) -> np.ndarray:
    buf = bytearray(nbytes)
    got = f.readinto(buf) if nbytes else 0
    while 0 < got < nbytes:  # a stream may return less than asked
        more = f.readinto(memoryview(buf)[got:])
        if not more:
            break
        got += more
    if got != nbytes:
        raise fail(error, path, f"data truncated: header declares {nbytes} bytes, the file holds {got}", field=name,
                   todo="the file is truncated: write it again")
    if f.read(1):
        raise fail(error, path, f"holds more data than its header's shape {shape} declares", field=name,
                   todo="the file is corrupt: write it again")
    arr = np.frombuffer(buf, dtype=dtype) if nbytes else np.zeros(0, dtype=dtype)
    return arr.reshape(shape, order="F" if fortran else "C")


def read_npz(path, *, error: type[JftoError], allowed: Iterable[str] | None = None, required: Iterable[str] = (),
             kinds: str = _NUMERIC_KINDS, max_array_bytes: int | None = None, todo: str | None = None) -> dict[str, np.ndarray]:
    """Every array of the .npz archive ``path`` as ``{name: array}``; ``error`` for anything malformed.

    ``allowed`` (None: any) and ``required`` name the arrays; ``kinds`` are the numpy
    dtype kinds accepted (default bool/int/uint/float). Headers are read and bounded
    (``max_array_bytes``, default :data:`MAX_ARRAY_BYTES`) before each array is read.
    """
    max_array_bytes = MAX_ARRAY_BYTES if max_array_bytes is None else max_array_bytes
    p = check_regular_file(path, error, todo=todo)
    try:
        with open(p, "rb") as f:
            head = f.read(8)
        if head[:4] not in _ZIP_MAGIC:
            raise fail(error, p, f"not an .npz archive ({_describe_magic(head)})",
                       todo=todo or "write it with numpy.savez / numpy.savez_compressed")
        out: dict[str, np.ndarray] = {}
        with zipfile.ZipFile(p) as zf:
            infos = zf.infolist()
            if len(infos) > MAX_ARCHIVE_MEMBERS:
                raise fail(error, p, f"archive holds {len(infos)} members, more than {MAX_ARCHIVE_MEMBERS}")
            declared = sum(i.file_size for i in infos)
            if declared > MAX_ARCHIVE_BYTES:
                raise fail(error, p, f"archive declares {declared} bytes of arrays, more than {MAX_ARCHIVE_BYTES}")
            allowed_set = None if allowed is None else set(allowed)
            for info in infos:
                if not info.filename.endswith(".npy") or info.is_dir():
                    raise fail(error, p, f"archive member {info.filename!r} is not an .npy array",
                               todo=todo or "an .npz holds only .npy members: write it with numpy.savez")
                name = info.filename[:-4]
                if name in out:
                    raise fail(error, p, "archive holds the array twice", field=name)
                if allowed_set is not None and name not in allowed_set:
                    raise fail(error, p, f"unknown array (allowed: {sorted(allowed_set)})", field=name,
                               todo=todo or "remove it")
                if info.compress_type == zipfile.ZIP_STORED and info.compress_size != info.file_size:
                    raise fail(error, p, f"stored member declares {info.file_size} bytes but holds "
                               f"{info.compress_size}", field=name, todo="the file is corrupt: write it again")
                if info.file_size > _MAX_DEFLATE_RATIO * info.compress_size + 4096:
                    raise fail(error, p, f"member declares {info.file_size} bytes from {info.compress_size} "
                               "compressed bytes, more than deflate can expand", field=name,
                               todo="the file is corrupt: write it again")
                with zf.open(info) as f:
                    shape, fortran, dtype, nbytes = _read_npy_header(f, name, error, p, max_array_bytes, kinds)
                    header_len = f.tell()
                    if info.file_size != header_len + nbytes:
                        raise fail(error, p, f"header declares shape {shape} of {dtype} ({nbytes} bytes) but the "
                                   f"archive holds {info.file_size - header_len} data bytes", field=name,
                                   todo="the file is corrupt: write it again")
                    out[name] = _read_npy_data(f, shape, fortran, dtype, nbytes, name, error, p)
    except JftoError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, NotImplementedError, RuntimeError,
            struct.error, OverflowError) as err:
        raise fail(error, p, f"not a readable .npz archive, truncated or corrupt ({type(err).__name__}: {err})",
                   todo=todo or "write it again") from None
    missing = [k for k in required if k not in out]
    if missing:
        raise fail(error, p, f"missing from the file (it holds {sorted(out)})", field=missing[0], todo=todo)
    return out


def read_npy(path, *, error: type[JftoError], kinds: str = _NUMERIC_KINDS, max_bytes: int | None = None,
             todo: str | None = None) -> np.ndarray:
    """The array in the .npy file ``path``; ``error`` for anything malformed."""
    p = check_regular_file(path, error, todo=todo)
    try:
        with open(p, "rb") as f:
            shape, fortran, dtype, nbytes = _read_npy_header(
                f, p.stem, error, p, MAX_ARRAY_BYTES if max_bytes is None else max_bytes, kinds)
            return _read_npy_data(f, shape, fortran, dtype, nbytes, p.stem, error, p)
    except JftoError:
        raise
    except (OSError, ValueError, EOFError) as err:
        raise fail(error, p, f"not a readable .npy array ({err})", todo=todo) from None


# -- JSON --------------------------------------------------------------------------------
_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.S)
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")


def json_depth(text: str) -> int:
    """Deepest nesting of ``[``/``{`` outside strings (no recursion, linear time)."""
    brackets = _NOT_BRACKET.sub("", _JSON_STRING.sub("", text))
    if not brackets:
        return 0
    b = np.frombuffer(brackets.encode("ascii"), dtype=np.uint8)
    steps = np.where((b == ord("[")) | (b == ord("{")), 1, -1)
    return int(np.cumsum(steps).max())


def read_json(path, *, error: type[JftoError], top: type | tuple = dict, max_bytes: int | None = None,
              max_depth: int | None = None, allow_nan: bool = True, todo: str | None = None) -> Any:
    """The JSON document in ``path`` (UTF-8, at most ``max_bytes``, nested at most ``max_depth``)."""
    max_bytes = MAX_JSON_BYTES if max_bytes is None else max_bytes
    max_depth = MAX_JSON_DEPTH if max_depth is None else max_depth
    p = check_regular_file(path, error, todo=todo)
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise fail(error, p, f"{size} bytes, more than the {max_bytes} a JSON file of ours may hold",
                       todo=todo or "the file is not one of ours")
        with open(p, "rb") as f:
            raw = f.read(max_bytes + 1)
    except JftoError:
        raise
    except OSError as err:
        raise fail(error, p, f"cannot be read ({err.strerror or err})", todo=todo) from None
    if len(raw) > max_bytes:
        raise fail(error, p, f"more than {max_bytes} bytes", todo=todo)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise fail(error, p, f"not UTF-8 text (byte {err.start})", todo=todo or "save it as UTF-8 JSON") from None
    depth = json_depth(text)
    if depth > max_depth:
        raise fail(error, p, f"JSON nested {depth} levels deep, more than {max_depth}", todo=todo or "the file is not one of ours")

    def no_constant(name):
        raise ValueError(f"{name} is not allowed here (write finite numbers)")

    try:
        doc = json.loads(text, parse_constant=None if allow_nan else no_constant)
    except (ValueError, RecursionError) as err:
        raise fail(error, p, f"not valid JSON ({err})", todo=todo or "fix or rewrite the file") from None
    if not isinstance(doc, top):
        want = top.__name__ if isinstance(top, type) else " or ".join(t.__name__ for t in top)
        names = {"dict": "object", "list": "array", "str": "string", "int": "number", "float": "number"}
        raise fail(error, p, f"holds a JSON {names.get(type(doc).__name__, type(doc).__name__)}, expected a JSON "
                   f"{names.get(want, want)}", todo=todo)
    return doc


def finite_number(v) -> bool:
    """A JSON number (not a bool) that is finite as a float (10**400 is not)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def _type_ok(value, annotation: str) -> bool | None:
    """Whether ``value`` fits a dataclass field annotation (None: not checked)."""
    a = annotation.replace(" ", "")
    if "|" in a and "[" not in a:  # "int | None": None or the other type
        parts = a.split("|")
        if value is None:
            return "None" in parts
        results = [_type_ok(value, q) for q in parts if q != "None"]
        return None if None in results else any(results)
    if a == "bool":
        return isinstance(value, bool)
    if a == "int":  # beyond int64 is not a count or size of ours
        return isinstance(value, int) and not isinstance(value, bool) and abs(value) < 2**63
    if a == "float":
        return finite_number(value)
    if a == "str":
        return isinstance(value, str)
    if a.startswith(("tuple[", "list[", "tuple", "list")):
        if not isinstance(value, list):
            return False
        inner = a[a.find("[") + 1:-1].split(",") if "[" in a else []
        kinds = {k for k in inner if k != "..."}
        if kinds <= {"float", "int"} and kinds:
            return all(finite_number(v) for v in value)
        return True
    return None


def check_config(doc, cls, path, error: type[JftoError], field: str = "config") -> dict:
    """``doc`` as keyword arguments of dataclass ``cls``: an object, known keys, each of its field's type.

    Keys missing from ``doc`` take the dataclass's default; a field without a default
    must be present.
    """
    if not isinstance(doc, dict):
        raise fail(error, path, f"must be a JSON object of settings, got {type(doc).__name__}", field=field,
                   todo="the file was not written by jfto_drake: retrain")
    fs = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(doc) - set(fs))
    if unknown:
        raise fail(error, path, f"unknown settings {unknown}", field=field,
                   todo="it was written by another jfto_drake version: retrain")
    for name, f in fs.items():
        if name not in doc:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise fail(error, path, "missing (required)", field=f"{field}.{name}", todo="retrain")
            continue
        ok = _type_ok(doc[name], f.type if isinstance(f.type, str) else getattr(f.type, "__name__", ""))
        if ok is False:
            raise fail(error, path, f"is {doc[name]!r}, expected a finite {f.type}", field=f"{field}.{name}",
                       todo="the file is corrupt or from another version: retrain")
    return dict(doc)


def require(doc: dict, key: str, types, path, error: type[JftoError], *, todo: str | None = None):
    """``doc[key]`` when present and of ``types`` (bools are not numbers), else ``error``."""
    if key not in doc:
        raise fail(error, path, "missing (required)", field=key, todo=todo)
    v = doc[key]
    types = types if isinstance(types, tuple) else (types,)
    if isinstance(v, bool) and bool not in types or not isinstance(v, types):
        raise fail(error, path, f"is {v!r:.80}, expected {' or '.join(t.__name__ for t in types)}", field=key, todo=todo)
    return v


def check_poses(value, path, error: type[JftoError], field: str, *, n: int | None = None, single: bool = False,
                todo: str | None = None) -> np.ndarray:
    """``value`` as rigid transforms ((n, 4, 4), or one (4, 4) with ``single``) in metres, else ``error``.

    The checks are those of the demonstration format (finite, last row [0, 0, 0, 1],
    orthonormal rotation, positions within 5 m), reported as ``error`` with the file.
    """
    from jfto_drake.data import validate as V
    from jfto_drake.errors import DemoFormatError

    try:
        return V.check_poses(value, field, V.Where(file=str(path)), n=n, single=single)
    except DemoFormatError as err:
        raise error(f"{err}" + (f"; {todo}" if todo else "")) from None


# -- safetensors -------------------------------------------------------------------------
def read_safetensors(path, *, error: type[JftoError], framework: str = "numpy", todo: str | None = None) -> dict:
    """Every tensor of the safetensors file ``path`` (numpy arrays or torch tensors); all must be finite."""
    p = check_regular_file(path, error, todo=todo)
    todo = todo or "retrain the model (the file is corrupt or not a safetensors file)"
    try:
        size = p.stat().st_size
        with open(p, "rb") as f:
            head = f.read(8)
        if len(head) < 8:
            raise fail(error, p, f"{size} bytes, too short for a safetensors file", todo=todo)
        n = int.from_bytes(head, "little")
        if n > MAX_SAFETENSORS_HEADER or 8 + n > size:
            raise fail(error, p, f"header length field says {n} bytes, the file holds {size}", todo=todo)
        if size > MAX_SAFETENSORS_BYTES:
            raise fail(error, p, f"{size} bytes, more than {MAX_SAFETENSORS_BYTES}", todo=todo)
        if framework == "pt":
            from safetensors.torch import load_file
        else:
            from safetensors.numpy import load_file
        tensors = load_file(str(p))
    except JftoError:
        raise
    except Exception as err:  # noqa: BLE001 - safetensors raises SafetensorError, a bare Exception subclass
        raise fail(error, p, f"not a readable safetensors file ({type(err).__name__}: {err})", todo=todo) from None
    for name, t in tensors.items():
        a = t.detach().cpu().numpy() if framework == "pt" else np.asarray(t)
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            raise fail(error, p, f"tensor holds {int(np.sum(~np.isfinite(a)))} NaN/inf values", field=name, todo=todo)
    return tensors


# -- outputs -----------------------------------------------------------------------------
def check_output_path(path, *, flag: str = "--out", kind: str = "dir") -> Path:
    """Fail fast when ``path`` (a directory, or a file when ``kind="file"``) cannot be written.

    The nearest existing directory (the directory itself, or the closest existing
    ancestor of what would be created) must be a writable directory: a probe file is
    created there with ``tempfile`` and removed at once, so nothing is left behind.
    Nothing is created when the check fails.
    """
    p = Path(path).expanduser()
    if p.exists():
        if kind == "dir" and not p.is_dir():
            raise OutputPathError(f"{flag} {p}: exists and is not a directory; choose a directory")
        if kind == "file" and p.is_dir():
            raise OutputPathError(f"{flag} {p}: is a directory; give a file name such as {p / 'figure.png'}")
    probe_dir = p if (kind == "dir" and p.is_dir()) else p.parent
    probe_dir = Path(os.path.abspath(probe_dir))
    while not probe_dir.exists():
        probe_dir = probe_dir.parent
    if not probe_dir.is_dir():
        raise OutputPathError(f"{flag} {p}: {probe_dir} is a file, so nothing can be created under it; choose another path")
    try:
        fd, name = tempfile.mkstemp(prefix=".jfto-write-probe-", dir=probe_dir)
    except OSError as err:
        raise OutputPathError(f"{flag} {p}: cannot write in {probe_dir} ({err.strerror or err}); "
                              "choose a writable location") from None
    os.close(fd)
    os.unlink(name)
    return p
