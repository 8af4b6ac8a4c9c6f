"""Seeded fuzzing of every file format the project reads.

Valid files of each format (``_file_fixtures``) are corrupted in many ways: truncation,
flipped bytes, appended garbage, a pickle in place of the file, links to text, to
nothing and to a directory; JSON values of the wrong type, NaN, huge numbers, missing
keys, a list at the top, deep nesting, non-UTF-8 text; npz arrays dropped, added, of the
wrong shape or dtype, NaN/inf, 0-d, object arrays, headers declaring 10**14 elements;
safetensors tensors with NaN, wrong shapes or dtypes, dropped, a lying header length;
PLY element counts too small, too large, negative. Every case must end either in the
format's own error with the case's directory in the message (a clear error) or in a
load whose result passes the format's independent checks (a harmless corruption, such
as a flipped bit in a float's last digit); another exception or a load of unusable
data fails the test, and so does any change on disk. ``python tests/test_fuzz_files.py``
prints the counts of every format.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import shutil
import struct
import sys
import zipfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
import _file_fixtures as FX  # noqa: E402

from jfto_drake.errors import CheckpointError, DemoFormatError, PlanFormatError, RecordingError  # noqa: E402

#: format -> (writer, loader-and-check, its error class, cases)
FORMATS = {
    "demoset": (FX.write_demoset, FX.load_demoset, DemoFormatError, 60),
    "recording": (FX.write_recording, FX.load_recording, RecordingError, 60),
    "density": (FX.write_density, FX.load_density, CheckpointError, 40),
    "grasp": (FX.write_grasp, FX.load_grasp, CheckpointError, 40),
    "field": (FX.write_field, FX.load_field, CheckpointError, 40),
    "plan": (FX.write_plan, FX.load_plan_dir, PlanFormatError, 40),
}
SEED = 20261224


# -- mutations ---------------------------------------------------------------------------
def _bytes_mutation(rng, data: bytes) -> tuple[str, bytes]:
    kind = rng.choice(["truncate", "flip", "append", "zero_head"])
    if kind == "truncate":
        return kind, data[: int(rng.integers(0, max(1, len(data))))]
    if kind == "flip":
        b = bytearray(data)
        for i in rng.integers(0, len(b), int(rng.integers(1, 9))):
            b[i] ^= int(rng.integers(1, 256))
        return kind, bytes(b)
    if kind == "append":
        return kind, data + rng.bytes(64)
    return kind, bytes(16) + data[16:]


def _nodes(doc, path=()):
    """Every (path, value) of a JSON document below the top."""
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else []
    for k, v in items:
        out.append((path + (k,), v))
        out.extend(_nodes(v, path + (k,)))
    return out


_BAD_VALUES = ["text", -1, 0, 10**30, 10**400, float("nan"), float("inf"), None, True, [], {}, [[1.0, 2.0]],
               [[[0]]], -0.5, 1.5]


def _json_mutation(rng, data: bytes) -> tuple[str, bytes]:
    doc = json.loads(data)
    kind = rng.choice(["value", "value", "value", "value", "drop", "top_list", "deep", "latin1", "trailing",
                       "version"])
    if kind == "version":
        key = next((k for k in ("format_version", "schema_version") if k in doc), None)
        if key is not None:
            doc[key] = int(rng.choice([0, 2, 99]))
            return f"{key}={doc[key]}", json.dumps(doc).encode()
        kind = "top_list"
    if kind in ("value", "drop"):
        nodes = _nodes(doc)
        path, _ = nodes[int(rng.integers(len(nodes)))]
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        if kind == "drop" and isinstance(parent, dict):
            del parent[path[-1]]
            return f"drop {path}", json.dumps(doc).encode()
        v = _BAD_VALUES[int(rng.integers(len(_BAD_VALUES)))]
        if kind == "drop":  # a list element: drop it
            del parent[path[-1]]
        else:
            parent[path[-1]] = v
        return f"{kind} {path}={v!r:.20}", json.dumps(doc).encode()
    if kind == "top_list":
        return kind, json.dumps([doc]).encode()
    if kind == "deep":
        n = int(rng.integers(100, 200_000))
        return f"deep {n}", ("[" * n + "]" * n).encode()
    if kind == "latin1":
        return kind, data[: len(data) // 2] + b"\xff\xfe" + data[len(data) // 2:]
    return kind, data + b" {"


def _npy_bytes(header: dict, payload: bytes = b"") -> bytes:
    f = io.BytesIO()
    np.lib.format.write_array_header_1_0(f, header)
    return f.getvalue() + payload


def _npz_mutation(rng, data: bytes) -> tuple[str, bytes]:
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    kind = rng.choice(["drop", "extra", "nan", "inf", "shape", "flat", "scalar", "dtype_str", "dtype_complex",
                       "dtype_bool", "object", "huge_header", "negative_header", "empty"])
    names = sorted(n for n in arrays if arrays[n].size and (arrays[n].dtype.kind == "f" or kind not in ("nan", "inf")))
    k = names[int(rng.integers(len(names)))]
    a = arrays[k]
    pickled = False
    if kind == "drop":
        del arrays[k]
    elif kind == "extra":
        arrays["surprise"] = np.zeros(3)
    elif kind in ("nan", "inf") and a.dtype.kind == "f" and a.size:
        a = a.copy()
        a.reshape(-1)[int(rng.integers(a.size))] = np.nan if kind == "nan" else -np.inf
        arrays[k] = a
    elif kind == "shape" and a.size:
        arrays[k] = np.concatenate([a.reshape(-1), a.reshape(-1)[:1]])
    elif kind == "flat":
        arrays[k] = a.reshape(-1)
    elif kind == "scalar":
        arrays[k] = np.array(a.reshape(-1)[0] if a.size else 0)
    elif kind == "dtype_str":
        arrays[k] = a.astype(str)
    elif kind == "dtype_complex" and a.dtype.kind in "fiu":
        arrays[k] = a.astype(complex)
    elif kind == "dtype_bool":
        arrays[k] = a.astype(bool)
    elif kind == "object":
        arrays[k] = np.array([a, "x"], dtype=object)
        pickled = True
    elif kind == "empty":
        arrays[k] = a.reshape(-1)[:0]
    elif kind in ("huge_header", "negative_header"):
        shape = (10**7, 10**7) if kind == "huge_header" else (-3, 4)
        f = io.BytesIO()
        with zipfile.ZipFile(f, "w", zipfile.ZIP_STORED) as zf:
            for n, v in arrays.items():
                if n == k:
                    zf.writestr(n + ".npy", _npy_bytes({"descr": "<f8", "fortran_order": False, "shape": shape},
                                                       bytes(64)))
                else:
                    g = io.BytesIO()
                    np.lib.format.write_array(g, v, allow_pickle=False)
                    zf.writestr(n + ".npy", g.getvalue())
        return f"{kind} {k}", f.getvalue()
    else:
        kind = "truncated_member"
        arrays[k] = a
    f = io.BytesIO()
    if kind == "truncated_member":
        with zipfile.ZipFile(f, "w", zipfile.ZIP_STORED) as zf:
            for n, v in arrays.items():
                g = io.BytesIO()
                np.lib.format.write_array(g, v, allow_pickle=False)
                b = g.getvalue()
                zf.writestr(n + ".npy", b[: len(b) - 4] if n == k else b)
        return f"{kind} {k}", f.getvalue()
    np.savez(f, **arrays) if pickled else np.savez_compressed(f, **arrays)
    return f"{kind} {k}", f.getvalue()


def _safetensors_mutation(rng, data: bytes) -> tuple[str, bytes]:
    from safetensors.numpy import load, save

    t = dict(load(data))
    kind = rng.choice(["nan", "inf", "drop", "extra", "shape", "float16", "int32", "huge_header_len",
                       "header_garbage", "offsets"])
    names = sorted(n for n in t if t[n].size and (t[n].dtype.kind == "f" or kind not in ("nan", "inf")))
    k = names[int(rng.integers(len(names)))]
    a = t[k]
    if kind in ("nan", "inf") and a.dtype.kind == "f" and a.size:
        a = a.copy()
        a.reshape(-1)[int(rng.integers(a.size))] = np.nan if kind == "nan" else np.inf
        t[k] = a
    elif kind == "drop":
        del t[k]
    elif kind == "extra":
        t["surprise.weight"] = np.zeros(3, dtype=np.float32)
    elif kind == "shape":
        t[k] = np.ascontiguousarray(np.concatenate([a.reshape(-1), a.reshape(-1)[:1]]))
    elif kind == "float16":
        t[k] = a.astype(np.float16)
    elif kind == "int32":
        t[k] = a.astype(np.int32)
    elif kind == "huge_header_len":
        return kind, struct.pack("<Q", 2**62) + data[8:]
    elif kind == "header_garbage":
        n = struct.unpack("<Q", data[:8])[0]
        return kind, data[:8] + rng.bytes(n) + data[8 + n:]
    elif kind == "offsets":
        n = struct.unpack("<Q", data[:8])[0]
        hdr = json.loads(data[8:8 + n])
        hdr[k]["data_offsets"] = [0, 10**12]
        h = json.dumps(hdr).encode()
        return f"{kind} {k}", struct.pack("<Q", len(h)) + h + data[8 + n:]
    return f"{kind} {k}", save(t)


def _ply_mutation(rng, data: bytes) -> tuple[str, bytes]:
    end = data.index(b"end_header")
    header, rest = data[:end].decode("ascii"), data[end:]
    lines = header.split("\n")
    el = [i for i, ln in enumerate(lines) if ln.startswith("element ")]
    i = el[int(rng.integers(len(el)))]
    name, count = lines[i].split()[1], int(lines[i].split()[2])
    kind = rng.choice(["fewer", "more", "negative", "huge", "format", "property"])
    if kind in ("fewer", "more", "negative", "huge"):
        new = {"fewer": count - 1, "more": count + 1, "negative": -count, "huge": 10**12}[kind]
        lines[i] = f"element {name} {new}"
    elif kind == "format":
        lines[1] = "format binary_middle_endian 1.0"
    else:
        j = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("property"))
        lines[j] = lines[j].replace("double", "quadruple").replace("uchar", "nibble")
    return f"{kind} {name}", "\n".join(lines).encode("ascii") + rest


def _link_mutation(rng, target: Path) -> str:
    kind = rng.choice(["link_text", "link_missing", "link_dir", "pickle"])
    target.unlink()
    if kind == "link_text":
        txt = target.parent / "notes.txt"
        txt.write_text("just some text\n")
        os.symlink(txt, target)
    elif kind == "link_missing":
        os.symlink(target.parent / "nowhere", target)
    elif kind == "link_dir":
        (target.parent / "a_dir").mkdir(exist_ok=True)
        os.symlink(target.parent / "a_dir", target)
    else:
        target.write_bytes(pickle.dumps({"X_WO": np.zeros((3, 4, 4)), "note": "pickled"}))
    return kind


def mutate(rng, target: Path) -> str:
    """Corrupt ``target`` in place in one of the ways its kind allows; returns what was done."""
    data = target.read_bytes()
    ext = target.suffix
    r = rng.random()
    if r < 0.15:
        return _link_mutation(rng, target)
    if r < 0.35:
        kind, new = _bytes_mutation(rng, data)
    elif ext == ".json":
        kind, new = _json_mutation(rng, data)
    elif ext == ".npz":
        kind, new = _npz_mutation(rng, data)
    elif ext == ".safetensors":
        kind, new = _safetensors_mutation(rng, data)
    elif ext == ".ply":
        kind, new = _ply_mutation(rng, data)
    else:
        kind, new = _bytes_mutation(rng, data)
    target.write_bytes(new)
    return kind


# -- running -----------------------------------------------------------------------------
def _snapshot(root: Path) -> dict:
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_symlink():
            out[str(p)] = "-> " + os.readlink(p)
        elif p.is_file():
            out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
        else:
            out[str(p)] = "dir"
    return out


def classify(name: str, case: Path, what: str) -> tuple[str, str | None]:
    """Load the corrupted ``case`` of format ``name``: (outcome, why it is a failure or None)."""
    _, load, error, _ = FORMATS[name]
    before = _snapshot(case)
    try:
        ok = load(case)
    except error as err:
        if str(case) in str(err):
            outcome, why = "clear errors", None
        else:
            outcome, why = "errors without the path", f"{what}: {type(err).__name__} without the path: {err}"
    except Exception as err:  # noqa: BLE001 - every other exception is what the test looks for
        outcome, why = "other exceptions", f"{what}: {type(err).__name__}: {err!s:.300}"
    else:
        outcome, why = ("harmless loads", None) if ok else ("silent loads", f"{what}: loaded but fails the format's checks")
    if _snapshot(case) != before:
        outcome, why = "disk changed", f"{what}: the loader changed files on disk"
    return outcome, why


def run_format(name: str, root: Path, n_cases: int | None = None, log: list | None = None) -> tuple[Counter, list[str]]:
    """Run the cases of format ``name`` under ``root``; (counts, descriptions of the failures).

    ``log``, when given, receives one line per case: the corruption and how it ended.
    """
    write, _, _, n_default = FORMATS[name]
    pristine = write(root / "pristine")
    files = sorted(p for p in pristine.iterdir() if p.is_file())
    counts, bad = Counter(), []
    rng = np.random.default_rng([SEED, list(FORMATS).index(name)])
    for i in range(n_cases or n_default):
        case = root / f"case_{i:03d}"
        shutil.copytree(pristine, case)
        target = case / files[i % len(files)].name
        what = f"{name} case {i} {target.name}: " + mutate(rng, target)
        outcome, why = classify(name, case, what)
        counts["cases"] += 1
        counts[outcome] += 1
        if why:
            bad.append(why)
        if log is not None:
            log.append(f"{what}: {outcome}")
    return counts, bad


@pytest.fixture(scope="module", autouse=True)
def _one_torch_thread():
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.mark.parametrize("name", list(FORMATS))
def test_every_corruption_is_a_clear_error_or_a_harmless_load(name, tmp_path):
    counts, bad = run_format(name, tmp_path)
    print(f"{name}: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    assert counts["cases"] == FORMATS[name][3]
    assert counts["clear errors"] >= 0.6 * counts["cases"], counts  # most corruptions are caught, not harmless
    assert not bad, "\n".join(bad)


_JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=6),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    root = tmp_path_factory.mktemp("pristine")
    return {name: FORMATS[name][0](root / name) for name in FORMATS}


@pytest.mark.parametrize("name", list(FORMATS))
@settings(derandomize=True, max_examples=25, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_any_json_value_in_any_field(name, pristine, tmp_path_factory, data):
    """Hypothesis puts arbitrary JSON (odd floats, huge ints, unicode, nesting) in one field."""
    src = pristine[name]
    jsons = sorted(p.name for p in src.iterdir() if p.suffix == ".json")
    fname = data.draw(st.sampled_from(jsons))
    doc = json.loads((src / fname).read_text())
    nodes = _nodes(doc)
    path, _ = nodes[data.draw(st.integers(0, len(nodes) - 1))]
    value = data.draw(_JSON_VALUES)
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    parent[path[-1]] = value
    case = Path(shutil.copytree(src, tmp_path_factory.mktemp(name) / "case"))
    (case / fname).write_text(json.dumps(doc))
    outcome, why = classify(name, case, f"{name} {fname} {path}={value!r:.60}")
    assert why is None, why
    assert outcome in ("clear errors", "harmless loads")


def test_the_suite_holds_at_least_150_cases():
    assert sum(f[3] for f in FORMATS.values()) >= 150


if __name__ == "__main__":
    import tempfile

    total = Counter()
    with tempfile.TemporaryDirectory() as tmp:
        for name in FORMATS:
            log = [] if "-v" in sys.argv else None
            counts, bad = run_format(name, Path(tmp) / name, log=log)
            for line in log or []:
                if "harmless" in line:
                    print("   ", line)
            total += counts
            print(f"{name:10s} " + ", ".join(f"{k} {v}" for k, v in counts.items()))
            for b in bad:
                print("   ", b)
    print("all        " + ", ".join(f"{k} {v}" for k, v in total.items()))
