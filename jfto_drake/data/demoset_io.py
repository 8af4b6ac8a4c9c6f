"""Reading and writing demonstration-set directories (the format is in data/README.md).

Layout of one set::

    <dir>/task.json          metadata, schema version, list of demonstrations
    <dir>/demo_000.npz ...   t (T,), X_WO (T,4,4), optional X_WH (4,4), hand_keypoints_W (21,3)
    <dir>/object_points.ply  object cloud in O
    <dir>/object_mesh.ply    optional triangle mesh in O
    <dir>/scene_points.ply   scene cloud in W

Loading writes nothing and raises DemoFormatError naming the file, demonstration and
field. Saving validates first (nothing is written for bad input), writes into a
temporary directory beside the target and renames it into place. numpy only.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import uuid
from pathlib import Path

import numpy as np

from jfto_drake.data import validate as V
from jfto_drake.data.demoset import DEFAULT_WIDTH_LIMITS, OBJECT_PHYSICS_KEYS, SCHEMA_VERSION, SUPPORTED_SCHEMA_VERSIONS, DemoSet, Demonstration, TaskMetadata
from jfto_drake.data.ply import read_ply, write_ply
from jfto_drake import fileio
from jfto_drake.errors import DemoFormatError

TASK_FILE = "task.json"
OBJECT_POINTS_FILE = "object_points.ply"
OBJECT_MESH_FILE = "object_mesh.ply"
SCENE_POINTS_FILE = "scene_points.ply"
FORMAT_NAME = "jfto-demoset"
_DEMO_FILE_RE = re.compile(r"demo_\d{3,}\.npz")
_DEMO_KEYS_REQUIRED = ("t", "X_WO")
_DEMO_KEYS_OPTIONAL = ("X_WH", "hand_keypoints_W")
_TASK_KEYS = {
    "format", "schema_version", "name", "description", "object_width_limits", "X_WB", "extra",
    "has_object_mesh", "demonstrations", *OBJECT_PHYSICS_KEYS,
}


def demo_file_name(i: int) -> str:
    return f"demo_{i:03d}.npz"


def is_set_file(name: str) -> bool:
    """Whether a file name in a set directory is one of the format's own files (task.json, a
    demonstration, the object's cloud or mesh, the scene cloud), not something written beside them."""
    return name in (TASK_FILE, OBJECT_POINTS_FILE, OBJECT_MESH_FILE, SCENE_POINTS_FILE) or \
        _DEMO_FILE_RE.fullmatch(name) is not None


@contextlib.contextmanager
def _in_file(file: Path):
    """Prefix DemoFormatErrors that do not yet name a file with ``file``."""
    try:
        yield
    except DemoFormatError as err:
        msg = str(err)
        if msg.startswith("file "):
            raise
        raise DemoFormatError(f"file {file}, {msg}") from None


# -- load --------------------------------------------------------------------------------
def _read_task_json(path: Path) -> dict:
    task_file = path / TASK_FILE
    if not task_file.is_file():
        raise DemoFormatError(
            f"file {task_file}: missing; a demonstration-set directory needs {TASK_FILE} (see data/README.md)"
        )
    doc = fileio.read_json(task_file, error=DemoFormatError, top=dict, todo="see data/README.md for the format")
    where = V.Where(file=str(task_file))
    if "schema_version" not in doc:
        raise where.error("schema_version", "missing; add \"schema_version\": %d" % SCHEMA_VERSION)
    ver = doc["schema_version"]
    if isinstance(ver, bool) or ver not in SUPPORTED_SCHEMA_VERSIONS:
        raise where.error(
            "schema_version",
            f"unknown schema version {ver!r}; this jfto_drake reads {list(SUPPORTED_SCHEMA_VERSIONS)} "
            "(a newer jfto_drake may have written it: upgrade)",
        )
    if doc.get("format", FORMAT_NAME) != FORMAT_NAME:
        raise where.error("format", f"is {doc['format']!r}, expected {FORMAT_NAME!r}")
    unknown = sorted(set(doc) - _TASK_KEYS)
    if unknown:
        raise where.error(unknown[0], f"unknown key(s) {unknown}; known: {sorted(_TASK_KEYS)}; put custom fields under 'extra'")
    for key in ("name", "demonstrations"):
        if key not in doc:
            raise where.error(key, "missing (required)")
    if not isinstance(doc["demonstrations"], list) or not doc["demonstrations"]:
        raise where.error("demonstrations", "must be a non-empty list of {\"name\": ..., \"file\": \"demo_000.npz\"}")
    if not isinstance(doc.get("has_object_mesh", False), bool):
        raise where.error("has_object_mesh", "must be true or false")
    return doc


def _load_demo(path: Path, i: int, entry) -> Demonstration:
    task_where = V.Where(file=str(path / TASK_FILE), demo=i)
    if not isinstance(entry, dict) or not isinstance(entry.get("file"), str):
        raise task_where.error("demonstrations", f"entry {i} must be an object with a 'file' name, got {entry!r}")
    name = entry.get("name", Path(entry["file"]).stem)
    if not isinstance(name, str):
        raise task_where.error("name", f"must be a str, got {name!r}")
    fname = entry["file"]
    if not _DEMO_FILE_RE.fullmatch(fname):
        raise task_where.error("file", f"{fname!r} is not a demo file name like 'demo_000.npz' in the set directory")
    file = path / fname
    where = V.Where(file=str(file), demo=i, demo_name=name)
    if not file.is_file() and not file.is_symlink():  # a dangling link is reported as one by read_npz
        raise DemoFormatError(f"file {file}: missing (listed as demonstration {i} ({name!r}) in {TASK_FILE})")
    arrays = fileio.read_npz(file, error=DemoFormatError, todo="write the set again with DemoSet.save")
    keys = list(arrays)
    missing = [k for k in _DEMO_KEYS_REQUIRED if k not in keys]
    if missing:
        raise where.error(missing[0], f"missing from the file (it holds {keys}); required: {list(_DEMO_KEYS_REQUIRED)}")
    unknown = [k for k in keys if k not in _DEMO_KEYS_REQUIRED + _DEMO_KEYS_OPTIONAL]
    if unknown:
        raise where.error(unknown[0], f"unknown array(s) {unknown}; allowed: {list(_DEMO_KEYS_REQUIRED + _DEMO_KEYS_OPTIONAL)}")
    demo = Demonstration(
        arrays["t"], arrays["X_WO"], arrays.get("X_WH"), arrays.get("hand_keypoints_W"), name, _where=where
    )
    if "frames" in entry and (isinstance(entry["frames"], bool) or entry["frames"] != demo.n_frames):
        raise where.error("X_WO", f"has {demo.n_frames} frames but {TASK_FILE} says {entry['frames']!r}")
    # task.json's flags say which optional arrays the file holds; a disagreement means one was lost
    for flag, key in (("has_X_WH", "X_WH"), ("has_hand_keypoints", "hand_keypoints_W")):
        if flag in entry:
            if not isinstance(entry[flag], bool):
                raise task_where.error(flag, f"must be true or false, got {entry[flag]!r:.40}")
            if entry[flag] != (key in arrays):
                raise where.error(key, f"{'missing from' if entry[flag] else 'present in'} the file, but "
                                  f"{TASK_FILE} says {flag}: {str(entry[flag]).lower()}; write the set again with DemoSet.save")
    return demo


def _load_ply(path: Path, fname: str, field: str, *, mesh: bool = False):
    file = path / fname
    if not file.is_file() and not file.is_symlink():  # read_ply reports a dangling link as one
        raise DemoFormatError(f"file {file}: missing; field '{field}' is required (see data/README.md)")
    Vtx, F = read_ply(file)
    where = V.Where(file=str(file))
    if mesh:
        if F is None:
            raise where.error(field, "has no faces; store a point cloud as object_points.ply, or triangulate the mesh")
        return V.check_mesh((Vtx, F), where)
    return V.check_points(Vtx, field, where, frame="object" if field == "object_points_O" else "world")


def load_demoset(path: str | os.PathLike) -> DemoSet:
    """Read the demonstration set in directory ``path``. Writes nothing."""
    path = Path(path)
    if not path.is_dir():
        raise DemoFormatError(f"file {path}: missing; no demonstration-set directory there")
    doc = _read_task_json(path)
    task_file = path / TASK_FILE
    with _in_file(task_file):
        metadata = TaskMetadata(
            name=doc["name"],
            schema_version=doc["schema_version"],
            object_width_limits=doc.get("object_width_limits", DEFAULT_WIDTH_LIMITS),
            X_WB=doc.get("X_WB", np.eye(4)),
            description=doc.get("description", ""),
            extra=doc.get("extra", {}),
            **{k: doc[k] for k in OBJECT_PHYSICS_KEYS if k in doc},
        )
    demos = [_load_demo(path, i, e) for i, e in enumerate(doc["demonstrations"])]
    listed = {e["file"] for e in doc["demonstrations"]}
    if len(listed) != len(doc["demonstrations"]):
        raise V.Where(file=str(task_file)).error("demonstrations", "lists the same file twice")
    stray = sorted(p.name for p in path.glob("demo_*.npz") if p.name not in listed)
    if stray:
        raise DemoFormatError(
            f"file {path / stray[0]}: not listed in {TASK_FILE} 'demonstrations' ({len(stray)} such file(s)); "
            "add it there or remove it"
        )
    object_points_O = _load_ply(path, OBJECT_POINTS_FILE, "object_points_O")
    scene_points_W = _load_ply(path, SCENE_POINTS_FILE, "scene_points_W")
    object_mesh = None
    if doc.get("has_object_mesh", False):
        object_mesh = _load_ply(path, OBJECT_MESH_FILE, "object_mesh", mesh=True)
    elif (path / OBJECT_MESH_FILE).exists():
        raise DemoFormatError(
            f"file {path / OBJECT_MESH_FILE}: present but {TASK_FILE} says \"has_object_mesh\": false; "
            "set it to true or remove the file"
        )
    with _in_file(path):
        return DemoSet(demos, object_points_O, scene_points_W, object_mesh, metadata)


# -- save --------------------------------------------------------------------------------
def _write_demo(file: Path, d: Demonstration) -> None:
    arrays = {"t": d.t, "X_WO": d.X_WO}
    if d.X_WH is not None:
        arrays["X_WH"] = d.X_WH
    if d.hand_keypoints_W is not None:
        arrays["hand_keypoints_W"] = d.hand_keypoints_W
    with open(file, "wb") as f:
        np.savez_compressed(f, **arrays)


def _task_doc(ds: DemoSet) -> dict:
    doc = {"format": FORMAT_NAME, "schema_version": ds.metadata.schema_version}
    doc.update(ds.metadata.to_json_dict())
    doc["has_object_mesh"] = ds.object_mesh is not None
    doc["demonstrations"] = [
        {
            "name": d.name,
            "file": demo_file_name(i),
            "frames": d.n_frames,
            "has_X_WH": d.X_WH is not None,
            "has_hand_keypoints": d.hand_keypoints_W is not None,
        }
        for i, d in enumerate(ds)
    ]
    return doc


def _write_all(ds: DemoSet, out: Path) -> None:
    for i, d in enumerate(ds):
        _write_demo(out / demo_file_name(i), d)
    write_ply(out / OBJECT_POINTS_FILE, ds.object_points_O)
    if ds.object_mesh is not None:
        write_ply(out / OBJECT_MESH_FILE, *ds.object_mesh)
    write_ply(out / SCENE_POINTS_FILE, ds.scene_points_W)
    (out / TASK_FILE).write_text(_format_task_json(_task_doc(ds)), encoding="utf-8")


def _format_task_json(doc: dict) -> str:
    """JSON with one line per top-level key, one line per demonstration and per X_WB row."""

    def dumps(v, **kw):
        return json.dumps(v, allow_nan=False, **kw)

    lines = []
    for k, v in doc.items():
        if k == "demonstrations":
            body = ",\n".join("    " + dumps(e) for e in v)
            lines.append(f'  "{k}": [\n{body}\n  ]')
        elif k == "X_WB":
            body = ",\n".join("    " + dumps(row) for row in v)
            lines.append(f'  "{k}": [\n{body}\n  ]')
        elif k == "extra" and v:
            lines.append(f'  "{k}": ' + dumps(v, indent=2).replace("\n", "\n  "))
        else:
            lines.append(f'  "{k}": {dumps(v)}')
    return "{\n" + ",\n".join(lines) + "\n}\n"


def save_demoset(ds: DemoSet, path: str | os.PathLike, *, overwrite: bool = True) -> None:
    """Write ``ds`` to directory ``path`` atomically (see :meth:`DemoSet.save`)."""
    ds.validate()  # bad input: nothing is written
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise DemoFormatError(f"file {path}: exists and is not a directory; choose another path")
        if any(path.iterdir()) and not (path / TASK_FILE).is_file():
            raise DemoFormatError(
                f"file {path}: exists, is not empty and holds no {TASK_FILE}; refusing to replace a directory "
                "that is not a demonstration set (choose another path or remove it yourself)"
            )
        if not overwrite:
            raise DemoFormatError(f"file {path}: exists; pass overwrite=True to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-", dir=path.parent))
    try:
        os.chmod(tmp, 0o755)  # mkdtemp makes it 0700
        _write_all(ds, tmp)
        if path.exists():
            old = path.parent / f".{path.name}.old-{uuid.uuid4().hex[:8]}"
            os.rename(path, old)
            try:
                os.rename(tmp, path)
            except BaseException:
                os.rename(old, path)
                raise
            shutil.rmtree(old)
        else:
            os.rename(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
