"""DemoSet on disk: bit-exact round trips, bad files, atomic saving, light imports."""
from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jfto_drake import geometry as G
from jfto_drake.data import demoset_io
from jfto_drake.data.demoset import DemoSet, Demonstration, TaskMetadata
from jfto_drake.data.ply import write_ply
from jfto_drake.errors import DemoFormatError


def random_poses(T, rng, scale=0.4):
    return G.make_pose(G.random_rotations(T, rng), rng.uniform(-scale, scale, (T, 3)))


def full_set(seed=0) -> DemoSet:
    """Three demonstrations of different lengths; grasp and keypoints on some; a mesh; metadata."""
    rng = np.random.default_rng(seed)
    demos = [
        Demonstration(np.cumsum(rng.uniform(0.01, 0.1, 8)), random_poses(8, rng), random_poses(1, rng)[0],
                      rng.uniform(-0.5, 0.5, (21, 3)), name="first"),
        Demonstration(np.linspace(0.0, 2.0, 13), random_poses(13, rng), name="second"),
        Demonstration(np.linspace(0.3, 0.9, 5), random_poses(5, rng), random_poses(1, rng)[0], name="third"),
    ]
    V = rng.normal(0, 0.05, (30, 3))
    F = rng.integers(0, 30, (40, 3))
    meta = TaskMetadata(name="testtask", object_width_limits=(0.01, 0.06), X_WB=random_poses(1, rng)[0],
                        description="a test set", extra={"generator": {"seed": seed, "note": "ü"}})
    return DemoSet(demos, rng.normal(0, 0.05, (100, 3)), rng.uniform(-1.5, 1.5, (400, 3)), (V, F), meta)


def assert_same(a: DemoSet, b: DemoSet) -> None:
    """Bit-for-bit equal arrays (dtype, shape, bytes) and equal metadata."""
    def same(x, y):
        assert (x is None) == (y is None)
        if x is not None:
            x, y = np.asarray(x), np.asarray(y)
            assert x.shape == y.shape and x.dtype.kind == y.dtype.kind and x.tobytes() == y.astype(x.dtype).tobytes()

    assert len(a) == len(b) and a.metadata == b.metadata
    for d, e in zip(a, b):
        assert d.name == e.name
        for k in ("t", "X_WO", "X_WH", "hand_keypoints_W"):
            same(getattr(d, k), getattr(e, k))
            if getattr(d, k) is not None:
                assert getattr(e, k).dtype == np.float64
    same(a.object_points_O, b.object_points_O)
    same(a.scene_points_W, b.scene_points_W)
    same(a.object_mesh[0] if a.object_mesh else None, b.object_mesh[0] if b.object_mesh else None)
    same(a.object_mesh[1] if a.object_mesh else None, b.object_mesh[1] if b.object_mesh else None)


def snapshot(root: Path) -> dict[str, str]:
    """Every file under ``root`` (including hidden leftovers) -> sha256."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(root.rglob("*"))}


def test_round_trip_bit_exact(tmp_path):
    ds = full_set()
    ds.save(tmp_path / "set")
    names = sorted(p.name for p in (tmp_path / "set").iterdir())
    assert names == ["demo_000.npz", "demo_001.npz", "demo_002.npz", "object_mesh.ply", "object_points.ply",
                     "scene_points.ply", "task.json"]
    back = DemoSet.load(tmp_path / "set")
    assert_same(ds, back)
    doc = json.loads((tmp_path / "set" / "task.json").read_text())
    assert doc["schema_version"] == 1 and doc["demonstrations"][1] == {
        "name": "second", "file": "demo_001.npz", "frames": 13, "has_X_WH": False, "has_hand_keypoints": False}
    # save(load(x)) writes identical bytes
    back.save(tmp_path / "again")
    assert snapshot(tmp_path / "set") == snapshot(tmp_path / "again")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again", "set"]  # no temp leftovers


finite = st.floats(-0.9, 0.9, allow_nan=False, width=64)


@st.composite
def demo_sets(draw):
    n = draw(st.integers(1, 3))
    demos = []
    for i in range(n):
        T = draw(st.integers(2, 6))
        dt = np.array(draw(st.lists(st.floats(1e-3, 10.0), min_size=T, max_size=T)))
        phi = np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=T, max_size=T))) * 3.4
        p = np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=T, max_size=T)))
        X_WH = G.make_pose(G.so3_exp(p[0] * 3), p[-1]) if draw(st.booleans()) else None
        kp = np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=21, max_size=21))) \
            if draw(st.booleans()) else None
        demos.append(Demonstration(np.cumsum(dt) - 1.0, G.make_pose(G.so3_exp(phi), p), X_WH, kp, name=f"n{i}"))
    pts = np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=20)))
    mesh = (pts, np.zeros((1, 3), int)) if draw(st.booleans()) else None
    return DemoSet(demos, pts, pts * 2, mesh, {"name": draw(st.text(min_size=1, max_size=8))})


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ds=demo_sets())
def test_round_trip_property(ds, tmp_path_factory):
    out = tmp_path_factory.mktemp("h") / "set"
    ds.save(out)
    assert_same(ds, DemoSet.load(out))


# -- bad files on disk: each names the file, demonstration and field, and changes nothing ----------------
def _rewrite_npz(path: Path, **changes):
    with np.load(path) as z:
        arrays = dict(z)
    for k, v in changes.items():
        if v is None:
            arrays.pop(k, None)
        else:
            arrays[k] = v
    np.savez(path, **arrays)


def _edit_task(path: Path, fn):
    doc = json.loads((path / "task.json").read_text())
    fn(doc)
    (path / "task.json").write_text(json.dumps(doc))


def _X(path):  # X_WO of demo_001 (13 frames)
    with np.load(path / "demo_001.npz") as z:
        return z["X_WO"].copy(), z["t"].copy()


def _notortho(p):
    X, _ = _X(p); X[4, :3, :3] *= 1.02; _rewrite_npz(p / "demo_001.npz", X_WO=X)


def _lastrow(p):
    X, _ = _X(p); X[2, 3, 1] = 1.0; _rewrite_npz(p / "demo_001.npz", X_WO=X)


def _nan(p):
    X, _ = _X(p); X[7, 0, 3] = np.nan; _rewrite_npz(p / "demo_001.npz", X_WO=X)


def _t_inf(p):
    _, t = _X(p); t[5] = -np.inf; _rewrite_npz(p / "demo_001.npz", t=t)


def _mismatch(p):
    _, t = _X(p); _rewrite_npz(p / "demo_001.npz", t=t[:-1])


def _nonincreasing(p):
    _, t = _X(p); t[6] = t[5]; _rewrite_npz(p / "demo_001.npz", t=t)


def _too_few(p):
    X, t = _X(p); _rewrite_npz(p / "demo_001.npz", t=t[:1], X_WO=X[:1])
    _edit_task(p, lambda d: d["demonstrations"][1].update(frames=1))


def _mm(p):
    X, _ = _X(p); X[:, :3, 3] = X[:, :3, 3] * 1000 + 200; _rewrite_npz(p / "demo_001.npz", X_WO=X)


def _shape(p):
    X, _ = _X(p); _rewrite_npz(p / "demo_001.npz", X_WO=X[:, :3])


def _xwh_shape(p):
    _rewrite_npz(p / "demo_001.npz", X_WH=np.eye(4)[:3])


def _kp_shape(p):
    _rewrite_npz(p / "demo_001.npz", hand_keypoints_W=np.zeros((21, 2)))


def _missing_X(p):
    _rewrite_npz(p / "demo_001.npz", X_WO=None)


def _unknown_array(p):
    _rewrite_npz(p / "demo_001.npz", colour=np.zeros(3))


def _frames_disagree(p):
    _edit_task(p, lambda d: d["demonstrations"][1].update(frames=12))


DEMO_FILE_CASES = [
    (_notortho, "X_WO", "not orthonormal at frame 4"),
    (_lastrow, "X_WO", "last row .* at frame 2"),
    (_nan, "X_WO", "NaN at index \\[7, 0, 3\\]"),
    (_t_inf, "t", "Inf at index \\[5\\]"),
    (_mismatch, "t", "12 timestamps but X_WO has 13"),
    (_nonincreasing, "t", "increase strictly: t\\[5\\]"),
    (_too_few, "t", "at least 2"),
    (_mm, "X_WO", "looks like millimetres, divide by 1000"),
    (_shape, "X_WO", "shape \\(13, 3, 4\\)"),
    (_xwh_shape, "X_WH", "shape \\(3, 4\\)"),
    (_kp_shape, "hand_keypoints_W", "shape \\(21, 2\\), expected \\(21, 3\\)"),
    (_missing_X, "X_WO", "missing from the file"),
    (_unknown_array, "colour", "unknown array"),
    (_frames_disagree, "X_WO", "13 frames but task.json says 12"),
]


@pytest.fixture
def saved(tmp_path) -> Path:
    full_set().save(tmp_path / "set")
    return tmp_path / "set"


@pytest.mark.parametrize("case", DEMO_FILE_CASES, ids=[c[0].__name__.strip("_") for c in DEMO_FILE_CASES])
def test_bad_demo_file(saved, case):
    corrupt, field, pattern = case
    corrupt(saved)
    before = snapshot(saved.parent)
    with pytest.raises(DemoFormatError, match=pattern) as info:
        DemoSet.load(saved)
    msg = str(info.value)
    assert f"file {saved / 'demo_001.npz'}, demonstration 1 ('second'), field '{field}'" in msg, msg
    assert snapshot(saved.parent) == before


def _write_empty(name):
    return lambda p: write_ply(p / name, np.zeros((0, 3)))


SET_FILE_CASES = [
    (_write_empty("object_points.ply"), "object_points.ply", "object_points_O", "is empty"),
    (_write_empty("scene_points.ply"), "scene_points.ply", "scene_points_W", "is empty"),
    (lambda p: write_ply(p / "object_points.ply", np.random.default_rng(0).normal(0, 50.0, (9, 3))),
     "object_points.ply", "object_points_O", "looks like millimetres, divide by 1000"),
    (lambda p: write_ply(p / "scene_points.ply", np.full((3, 3), 900.0)), "scene_points.ply", "scene_points_W",
     "looks like millimetres"),
    (lambda p: write_ply(p / "object_mesh.ply", np.zeros((3, 3))), "object_mesh.ply", "object_mesh", "no faces"),
    (lambda p: (p / "object_points.ply").unlink(), "object_points.ply", "object_points_O", "missing"),
    (lambda p: (p / "scene_points.ply").unlink(), "scene_points.ply", "scene_points_W", "missing"),
    (lambda p: (p / "object_mesh.ply").unlink(), "object_mesh.ply", "object_mesh", "missing"),
    (lambda p: (p / "scene_points.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\n"
                                                    b"property double x\nproperty double y\nproperty double z\n"
                                                    b"end_header\n" + bytes(20)),
     "scene_points.ply", None, "truncated"),
    (lambda p: (p / "demo_001.npz").unlink(), "demo_001.npz", None, "missing.*demonstration 1 \\('second'\\)"),
    (lambda p: (p / "task.json").unlink(), "task.json", None, "missing"),
    (lambda p: (p / "task.json").write_text("{not json"), "task.json", None, "not valid JSON"),
    (lambda p: _edit_task(p, lambda d: d.update(schema_version=2)), "task.json", "schema_version",
     "unknown schema version 2"),
    (lambda p: _edit_task(p, lambda d: d.pop("schema_version")), "task.json", "schema_version", "missing"),
    (lambda p: _edit_task(p, lambda d: d.update(X_WB=[[1, 0, 0], [0, 1, 0]])), "task.json", "X_WB", "shape"),
    (lambda p: _edit_task(p, lambda d: d.update(object_width_limits=[0.1])), "task.json", "object_width_limits",
     "shape"),
    (lambda p: _edit_task(p, lambda d: d.update(colour="red")), "task.json", "colour", "unknown key"),
    (lambda p: _edit_task(p, lambda d: d.update(demonstrations=[])), "task.json", "demonstrations", "non-empty"),
    (lambda p: _edit_task(p, lambda d: d["demonstrations"][0].update(file="../x.npz")), "task.json", "file",
     "not a demo file name"),
    (lambda p: _edit_task(p, lambda d: d["demonstrations"][2].update(name="first")), "", "name", "unique"),
    (lambda p: (p / "demo_007.npz").write_bytes((p / "demo_000.npz").read_bytes()), "demo_007.npz", None,
     "not listed in task.json"),
    (lambda p: (p / "demo_002.npz").write_bytes(b"PK\x03\x04garbage"), "demo_002.npz", None, "not a readable"),
    (lambda p: _edit_task(p, lambda d: d.update(has_object_mesh=False)), "object_mesh.ply", None,
     "has_object_mesh\": false"),
]


@pytest.mark.parametrize("case", SET_FILE_CASES, ids=[f"{i}-{c[1] or 'set'}" for i, c in enumerate(SET_FILE_CASES)])
def test_bad_set_file(saved, case):
    corrupt, fname, field, pattern = case
    corrupt(saved)
    before = snapshot(saved.parent)
    with pytest.raises(DemoFormatError, match=pattern) as info:
        DemoSet.load(saved)
    msg = str(info.value)
    assert msg.startswith(f"file {saved / fname}".rstrip("/")), msg
    if field:
        assert f"field '{field}'" in msg, msg
    assert snapshot(saved.parent) == before


def test_missing_directory(tmp_path):
    with pytest.raises(DemoFormatError, match="missing"):
        DemoSet.load(tmp_path / "nope")


# -- saving -------------------------------------------------------------------------------------
def test_save_bad_data_writes_nothing(saved):
    before = snapshot(saved.parent)
    ds = full_set(seed=1)
    ds[1].X_WO[3, 0, 0] = np.nan  # edited in place after construction
    with pytest.raises(DemoFormatError, match="demonstration 1 \\('second'\\), field 'X_WO'.*NaN"):
        ds.save(saved)
    with pytest.raises(DemoFormatError):
        ds.save(saved.parent / "new")
    assert snapshot(saved.parent) == before


def test_save_replaces_an_existing_set(saved):
    new = full_set(seed=2)
    new.save(saved)
    assert_same(new, DemoSet.load(saved))
    assert sorted(p.name for p in saved.parent.iterdir()) == ["set"]
    with pytest.raises(DemoFormatError, match="overwrite=True"):
        full_set(seed=3).save(saved, overwrite=False)
    assert_same(new, DemoSet.load(saved))


def test_save_refuses_to_replace_other_directories(tmp_path):
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    with pytest.raises(DemoFormatError, match="not a demonstration set"):
        full_set().save(other)
    assert (other / "notes.txt").read_text() == "keep me" and len(list(tmp_path.iterdir())) == 1
    (tmp_path / "file").write_text("x")
    with pytest.raises(DemoFormatError, match="not a directory"):
        full_set().save(tmp_path / "file")
    empty = tmp_path / "empty"
    empty.mkdir()
    full_set().save(empty)  # an empty directory is fine
    assert len(DemoSet.load(empty)) == 3


@pytest.mark.parametrize("target_exists", [True, False])
def test_planted_crash_leaves_old_set_intact(saved, monkeypatch, target_exists):
    target = saved if target_exists else saved.parent / "fresh"
    before = snapshot(saved.parent)
    calls = []

    def crashing_write_ply(*args, **kw):
        calls.append(args[0])
        if len(calls) == 2:  # midway: demos and object points written, mesh not
            raise RuntimeError("planted crash")
        return write_ply(*args, **kw)

    monkeypatch.setattr(demoset_io, "write_ply", crashing_write_ply)
    with pytest.raises(RuntimeError, match="planted crash"):
        full_set(seed=4).save(target)
    assert len(calls) == 2 and ".tmp-" in str(calls[1])  # it was writing into a temp dir beside the target
    assert snapshot(saved.parent) == before  # old set intact, no temp leftovers, no new dir
    assert_same(full_set(), DemoSet.load(saved))


def test_load_imports_no_heavy_modules(saved):
    code = (
        "import sys; from jfto_drake import DemoSet; ds = DemoSet.load(sys.argv[1]); ds.resample(5);"
        "print(len(ds), sorted(m for m in ('torch', 'pydrake', 'open3d') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code, str(saved)], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["3", "[]"], out.stdout + out.stderr


def test_object_mass_inertia_and_friction_round_trip_and_are_checked(tmp_path):
    """The object's physics in task.json: saved only when given (a set without them keeps its
    task.json bytes and so its model-cache key), loaded back exactly, bad values named."""
    ds = full_set()
    ds.save(tmp_path / "plain")
    doc = json.loads((tmp_path / "plain" / "task.json").read_text())
    assert not {"object_mass_kg", "object_inertia_kg_m2", "object_friction"} & set(doc)
    assert DemoSet.load(tmp_path / "plain").metadata.object_mass_kg is None

    I = np.array([[4.0e-4, 1.0e-5, 0.0], [1.0e-5, 3.5e-4, 0.0], [0.0, 0.0, 1.2e-4]])
    ds.metadata.object_mass_kg, ds.metadata.object_inertia_kg_m2, ds.metadata.object_friction = 0.55, I, 0.8
    ds.save(tmp_path / "heavy")
    doc = json.loads((tmp_path / "heavy" / "task.json").read_text())
    assert doc["object_mass_kg"] == 0.55 and doc["object_friction"] == 0.8
    back = DemoSet.load(tmp_path / "heavy")
    assert_same(ds, back)
    m = back.metadata
    assert m.object_mass_kg == 0.55 and m.object_friction == 0.8 and np.array_equal(m.object_inertia_kg_m2, I)

    def edit(**kv):
        d = json.loads((tmp_path / "heavy" / "task.json").read_text())
        d.update(kv)
        (tmp_path / "heavy" / "task.json").write_text(json.dumps(d))

    for kv, words in [({"object_mass_kg": -0.2}, "'object_mass_kg': must be a positive mass in kg"),
                      ({"object_mass_kg": 550.0}, "give the mass in kg"),
                      ({"object_mass_kg": "heavy"}, "'object_mass_kg': must be a numeric"),
                      ({"object_inertia_kg_m2": [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 5e-4]]}, "triangle inequality"),
                      ({"object_inertia_kg_m2": [1e-4, 1e-4, 1e-4]}, "has shape (3,), expected (3, 3)"),
                      ({"object_friction": 0.0}, "'object_friction': must be a positive friction coefficient")]:
        edit(**{"object_mass_kg": 0.55, "object_inertia_kg_m2": I.tolist(), "object_friction": 0.8, **kv})
        with pytest.raises(DemoFormatError, match="task.json") as err:
            DemoSet.load(tmp_path / "heavy")
        assert words in str(err.value), (kv, str(err.value))
