"""Every broken file of every format ends in the format's own error naming the file.

One test per kind of breakage: demonstration sets (npz that are not zips, pickles, links
to text, lying headers; deep task.json; PLY counts that disagree with the data),
recordings (bad recording.json, truncated or pickled npz), checkpoints of the density,
grasp and field models (unreadable safetensors, JSON lists, non-UTF-8, missing or
mistyped settings, NaN weights, a wrong format name), and the CLI's output checks.
Small files written in tmp_path by ``_file_fixtures``; nothing is trained.
"""
from __future__ import annotations

import json
import os
import pickle
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import _file_fixtures as FX  # noqa: E402

from jfto_drake.errors import CheckpointError, DemoFormatError, RecordingError  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _raises(error, fn, path, *needles):
    """``fn()`` raises ``error`` naming ``path`` and every needle; returns the message."""
    with pytest.raises(error) as info:
        fn()
    msg = str(info.value)
    assert type(info.value) is error or isinstance(info.value, error)
    assert str(path) in msg, msg
    for n in needles:
        assert n in msg, msg
    return msg


# -- demonstration sets ------------------------------------------------------------------
@pytest.fixture
def demoset(tmp_path):
    return FX.write_demoset(tmp_path / "set")


def _load_set(d):
    from jfto_drake.data.demoset import DemoSet

    return lambda: DemoSet.load(d)


@pytest.mark.parametrize("content, needle", [
    (bytes(range(256)) * 4, "not an .npz archive"),
    (pickle.dumps({"t": np.zeros(3)}), "pickle"),
    (b"", "empty"),
])
def test_demo_npz_that_is_not_a_zip(demoset, content, needle):
    f = demoset / "demo_000.npz"
    f.write_bytes(content)
    msg = _raises(DemoFormatError, _load_set(demoset), f, needle)
    assert "allow_pickle" not in msg


def test_demo_npz_linked_to_a_text_file(demoset):
    f = demoset / "demo_001.npz"
    f.unlink()
    (demoset / "notes.txt").write_text("hello\n")
    os.symlink(demoset / "notes.txt", f)
    _raises(DemoFormatError, _load_set(demoset), f, "not an .npz archive", "starts with b'hello")
    f.unlink()
    os.symlink(demoset / "nowhere.npz", f)
    _raises(DemoFormatError, _load_set(demoset), f, "link to", "not a file")


def test_demo_npz_header_declaring_a_huge_array(demoset):
    """10**14 floats declared, 64 bytes held: refused from the header, nothing allocated."""
    import io

    f = demoset / "demo_000.npz"
    with np.load(f) as z:
        arrays = {k: z[k] for k in z.files}
    h = io.BytesIO()
    np.lib.format.write_array_header_1_0(h, {"descr": "<f8", "fortran_order": False, "shape": (10**7, 10**7)})
    with zipfile.ZipFile(f, "w") as zf:
        for k, v in arrays.items():
            if k == "X_WO":
                zf.writestr("X_WO.npy", h.getvalue() + bytes(64))
            else:
                g = io.BytesIO()
                np.lib.format.write_array(g, v)
                zf.writestr(k + ".npy", g.getvalue())
    _raises(DemoFormatError, _load_set(demoset), f, "'X_WO'", "800000000000000 bytes", "more than the")


@pytest.mark.parametrize("depth", [65, 100_000])
def test_deeply_nested_task_json(demoset, depth):
    doc = json.loads((demoset / "task.json").read_text())
    doc["extra"] = json.loads("[" * 3 + "]" * 3)
    (demoset / "task.json").write_text(json.dumps(doc)[:-1] + ', "x": ' + "[" * depth + "]" * depth + "}")
    _raises(DemoFormatError, _load_set(demoset), demoset / "task.json", f"nested {depth + 1} levels")


@pytest.mark.parametrize("ascii_", [False, True])
@pytest.mark.parametrize("count, needle", [(11, "more row(s)|bytes after"), (13, "truncated|1 of"),
                                           (-12, "negative count")])
def test_ply_vertex_count_disagrees_with_the_data(demoset, ascii_, count, needle):
    from jfto_drake.data.ply import write_ply

    f = demoset / "object_points.ply"
    P = np.random.default_rng(0).normal(0, 0.03, (12, 3))
    write_ply(f, P, ascii=ascii_)
    data = f.read_bytes().replace(b"element vertex 12\n", f"element vertex {count}\n".encode())
    f.write_bytes(data)
    with pytest.raises(DemoFormatError) as info:
        DemoSet_load(demoset)
    msg = str(info.value)
    assert str(f) in msg and any(n in msg for n in needle.split("|")), msg


def DemoSet_load(d):
    from jfto_drake.data.demoset import DemoSet

    return DemoSet.load(d)


# -- recordings --------------------------------------------------------------------------
@pytest.fixture
def recording(tmp_path):
    return FX.write_recording(tmp_path / "rec")


@pytest.mark.parametrize("text, needle", [
    ('{"format": "jfto-recording", "format_version": 1, ', "not valid JSON"),
    ("[1, 2, 3]", "holds a JSON array, expected a JSON object"),
    (None, "field 'cameras': missing"),
])
def test_bad_recording_json(recording, text, needle):
    f = recording / "recording.json"
    if text is None:
        doc = json.loads(f.read_text())
        del doc["cameras"]
        text = json.dumps(doc)
    f.write_text(text)
    _raises(RecordingError, lambda: FX.load_recording(recording), f, needle)


@pytest.mark.parametrize("name", ["hand_keypoints.npz", "ground_truth.npz"])
@pytest.mark.parametrize("how", ["truncated", "pickled"])
def test_truncated_or_pickled_recording_npz(recording, name, how):
    f = recording / name
    if how == "truncated":
        b = f.read_bytes()
        f.write_bytes(b[: len(b) // 2])
        needle = "truncated"
    else:
        np.savez(f, keypoints_C=np.array([{"a": 1}], dtype=object), X_WO=np.array([None], dtype=object))
        needle = "object arrays would need pickle"
    _raises(RecordingError, lambda: FX.load_recording(recording), f, needle)


# -- checkpoints -------------------------------------------------------------------------
CHECKPOINTS = {  # kind -> (writer, loader, JSON file, safetensors file)
    "density": (FX.write_density, FX.load_density, "density.json", "density.safetensors"),
    "grasp": (FX.write_grasp, FX.load_grasp, "grasp_model.json", "grasp_model.safetensors"),
    "field": (FX.write_field, FX.load_field, "config.json", "model.safetensors"),
}


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    root = tmp_path_factory.mktemp("checkpoints")
    return {k: w(root / k) for k, (w, _, _, _) in CHECKPOINTS.items()}


def _copy(checkpoints, kind, tmp_path):
    import shutil

    return Path(shutil.copytree(checkpoints[kind], tmp_path / kind))


@pytest.mark.parametrize("kind", list(CHECKPOINTS))
def test_checkpoint_round_trip_of_the_fixture(checkpoints, kind, tmp_path):
    assert CHECKPOINTS[kind][1](_copy(checkpoints, kind, tmp_path)) is True


@pytest.mark.parametrize("kind", list(CHECKPOINTS))
@pytest.mark.parametrize("how", ["garbage_header", "truncated", "huge_header_length"])
def test_unreadable_safetensors_names_the_file(checkpoints, kind, how, tmp_path):
    d = _copy(checkpoints, kind, tmp_path)
    f = d / CHECKPOINTS[kind][3]
    b = f.read_bytes()
    n = struct.unpack("<Q", b[:8])[0]
    if how == "garbage_header":
        f.write_bytes(b[:8] + b"x" * n + b[8 + n:])  # SafetensorError from safetensors itself
        needle = "SafetensorError"
    elif how == "truncated":
        f.write_bytes(b[: 8 + n + 5])
        needle = "safetensors"
    else:
        f.write_bytes(struct.pack("<Q", 2**60) + b[8:])
        needle = "header length"
    _raises(CheckpointError, lambda: CHECKPOINTS[kind][1](d), f, needle)


@pytest.mark.parametrize("kind", list(CHECKPOINTS))
@pytest.mark.parametrize("content, needle", [(b"[1, 2]", "holds a JSON array"),
                                             ('{"format": "\u00fc"}'.encode("latin-1"), "not UTF-8")])
def test_checkpoint_json_list_or_not_utf8(checkpoints, kind, content, needle, tmp_path):
    d = _copy(checkpoints, kind, tmp_path)
    f = d / CHECKPOINTS[kind][2]
    f.write_bytes(content)
    _raises(CheckpointError, lambda: CHECKPOINTS[kind][1](d), f, needle)


@pytest.mark.parametrize("change, needle", [
    (lambda m: m.pop("config"), "field 'config': missing"),
    (lambda m: m["config"].update(hidden="8"), "field 'config.hidden': is '8'"),
    (lambda m: m["config"].update(n_phase=4.5), "field 'config.n_phase'"),
    (lambda m: m["config"].update(bandwidth_t="1cm"), "field 'config.bandwidth_t'"),   # None is valid: chosen from the data
    (lambda m: m["config"].update(layers_of_doom=3), "unknown settings ['layers_of_doom']"),
    (lambda m: m.update(has_fast="yes"), "field 'has_fast'"),
    (lambda m: m.update(config=[1, 2]), "field 'config'"),
])
def test_density_config_missing_or_mistyped(checkpoints, change, needle, tmp_path):
    d = _copy(checkpoints, "density", tmp_path)
    f = d / "density.json"
    meta = json.loads(f.read_text())
    change(meta)
    f.write_text(json.dumps(meta))
    _raises(CheckpointError, lambda: FX.load_density(d), f, needle)


def _set_tensor(f: Path, fn) -> str:
    """Rewrite the safetensors file ``f`` with ``fn`` applied to its first float tensor; its name."""
    from safetensors.numpy import load_file, save_file

    t = load_file(str(f))
    k = sorted(n for n in t if t[n].dtype.kind == "f" and t[n].size > 1)[0]
    t[k] = fn(t[k].copy())
    save_file(t, str(f))
    return k


@pytest.mark.parametrize("kind", list(CHECKPOINTS))
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_weights_are_refused(checkpoints, kind, value, tmp_path):
    d = _copy(checkpoints, kind, tmp_path)
    f = d / CHECKPOINTS[kind][3]

    def poison(a):
        a.reshape(-1)[1] = value
        return a

    k = _set_tensor(f, poison)
    _raises(CheckpointError, lambda: CHECKPOINTS[kind][1](d), f, f"field '{k}'", "1 NaN/inf values")


@pytest.mark.parametrize("fmt", ["jfto-flow-density", None, 3, "jfto_learned_distance_fields"])
def test_field_loader_checks_its_format(checkpoints, fmt, tmp_path):
    d = _copy(checkpoints, "field", tmp_path)
    f = d / "config.json"
    meta = json.loads(f.read_text())
    if fmt is None:
        del meta["format"]
    else:
        meta["format"] = fmt
    f.write_text(json.dumps(meta))
    _raises(CheckpointError, lambda: FX.load_field(d), f, "field 'format'", "'jfto_learned_distance_field'")


def test_field_config_declaring_huge_grids_is_refused_without_allocating(checkpoints, tmp_path):
    """levels=30 at a 1 mm cell would be terabytes; refused from the config before any allocation."""
    d = _copy(checkpoints, "field", tmp_path)
    f = d / "config.json"
    meta = json.loads(f.read_text())
    meta["config"].update(levels=30, finest_cell=1e-6)
    f.write_text(json.dumps(meta))
    _raises(CheckpointError, lambda: FX.load_field(d), d)


# -- the CLI -----------------------------------------------------------------------------
def _cli(args, tmp_path):
    """Run ``jfto ARGS`` in a fresh interpreter; (exit code, stderr, whether torch was imported)."""
    code = ("import sys; from jfto_drake.cli.main import main; rc = main(sys.argv[1:]); "
            "print('torch loaded' if 'torch' in sys.modules else 'no torch'); sys.exit(rc)")
    env = dict(os.environ, PYTHONPATH=str(ROOT), JFTO_CACHE=str(tmp_path / "cache"))
    p = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, timeout=120,
                       cwd=tmp_path)
    return p.returncode, p.stderr, "torch loaded" in p.stdout, p.stdout


@pytest.mark.parametrize("extra, needle", [
    (["--waypoints", "0"], "--waypoints must be an integer >= 2, got 0"),
    (["--out", "/proc/jfto_plan_out"], "--out /proc/jfto_plan_out: cannot write in /proc"),
])
def test_plan_fails_before_any_model_is_loaded(tmp_path, extra, needle):
    args = ["plan", "--task", "cup", "--out", str(tmp_path / "out"), *extra]
    rc, err, torch_loaded, _ = _cli(args, tmp_path)
    assert rc == 2 and "Traceback" not in err and needle in err, err
    assert not torch_loaded                      # nothing trained, not even torch imported
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


def test_data_show_to_an_unwritable_path(tmp_path):
    rc, err, _, _ = _cli(["data", "show", "--task", "cup", "--out", "/proc/x.png"], tmp_path)
    assert rc == 2 and "Traceback" not in err and "/proc/x.png" in err and "cannot write" in err, err


def test_out_of_reach_task_fails_within_seconds(tmp_path):
    """Every frame 1.5 m beyond the shipped tasks: the task check stops ``jfto plan`` (exit 3) with
    the unreachable phases named, before any model is trained."""
    import time

    from jfto_drake.data.demoset import DemoSet

    d = FX.write_demoset(tmp_path / "far")
    ds = DemoSet.load(d)
    for x in ds:
        x.X_WO[:, 0, 3] += 1.5
    ds.save(d)
    t0 = time.perf_counter()
    rc, err, _, out = _cli(["plan", "--task", str(d), "--out", str(tmp_path / "out")], tmp_path)
    assert rc == 3 and "Traceback" not in err + out, err + out
    assert "reach" in out + err, out + err
    assert time.perf_counter() - t0 < 120, err
    assert not (tmp_path / "cache").exists()


