"""The model cache: density and grasp models under their own keys, so changing a grasp
option retrains the grasp model only; the same options load instead of training."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from jfto_drake import task_models as M

TASK = Path(__file__).resolve().parents[1] / "data" / "tasks" / "drill"


class _StandInDensity:
    """Saves and loads one number, counts fits."""

    fits = 0

    def __init__(self, v: float):
        self.v = v

    @classmethod
    def fit(cls, demos, seed=0, progress=None, **kw):
        cls.fits += 1
        return cls(float(seed) + len(kw))

    def save(self, d):
        Path(d).mkdir(parents=True, exist_ok=True)
        (Path(d) / "v.json").write_text(json.dumps(self.v))

    @classmethod
    def load(cls, d):
        from jfto_drake.errors import CheckpointError

        f = Path(d) / "v.json"
        if not f.is_file():  # as FlowDensity.load says of a folder without a checkpoint
            raise CheckpointError(f"{d} holds no density checkpoint")
        return cls(json.loads(f.read_text()))


@pytest.fixture
def stand_ins(monkeypatch):
    """FlowDensity and GraspModel.fit replaced by cheap stand-ins (a real, tiny GraspModel
    with its real save/load), counting the fits."""
    import jfto_drake.density as D
    from jfto_drake.grasp import GraspModel, GraspModelCfg
    from jfto_drake.grasp.encoding import EncodingCfg

    _StandInDensity.fits = 0
    monkeypatch.setattr(D, "FlowDensity", _StandInDensity)
    grasp_fits = []

    def fit(P, seed=0, gripper=None, progress=None, config=None, normals_O=None):
        grasp_fits.append(config)
        enc = EncodingCfg(half_width=0.2, rotation="axes", n_bands_pos=1, n_bands_rot=1)
        rng = np.random.default_rng(len(grasp_fits))
        w = [(rng.normal(size=(4, enc.dim)), np.zeros(4)), (rng.normal(size=(1, 4)), np.zeros(1))]
        return GraspModel(enc, (4,), w, {"epochs": config.epochs})

    monkeypatch.setattr(GraspModel, "fit", staticmethod(fit))
    return grasp_fits


@pytest.mark.skipif(not TASK.is_dir(), reason="data/tasks/drill absent")
def test_grasp_option_retrains_only_the_grasp_model(stand_ins, tmp_path):
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.robot import Piper

    demos, piper = DemoSet.load(TASK), Piper()
    a = M.ModelCfg(density={"n_iters": 5}, grasp={"epochs": 3}, field="exact")
    b = M.ModelCfg(density={"n_iters": 5}, grasp={"epochs": 4}, field="exact")
    r1 = M.load_or_train(TASK, demos, piper, a, tmp_path, parallel=False)
    assert r1["trained_models"] == ["density", "grasp"] and r1["trained"] is True
    r2 = M.load_or_train(TASK, demos, piper, a, tmp_path, parallel=False)           # same options: everything loads
    assert r2["trained_models"] == [] and r2["trained"] is False
    assert r2["grasp_model"].report == {"epochs": 3}
    np.testing.assert_array_equal(r2["grasp_model"].weights[0][0], r1["grasp_model"].weights[0][0])
    r3 = M.load_or_train(TASK, demos, piper, b, tmp_path, parallel=False)           # a grasp option: the grasp model only
    assert r3["trained_models"] == ["grasp"] and r3["grasp_model"].report == {"epochs": 4}
    assert r3["cache_dir"] == r1["cache_dir"] and M.cache_key(TASK, a) == M.cache_key(TASK, b)
    assert M.grasp_cache_key(a) != M.grasp_cache_key(b)
    assert _StandInDensity.fits == 1 and [c.epochs for c in stand_ins] == [3, 4]
    # a density option: a new folder, the density (and that folder's grasp model) train
    c = M.ModelCfg(density={"n_iters": 6}, grasp={"epochs": 3}, field="exact")
    r4 = M.load_or_train(TASK, demos, piper, c, tmp_path, parallel=False)
    assert r4["trained_models"] == ["density", "grasp"] and r4["cache_dir"] != r1["cache_dir"]
    # retrain=True trains both again; the key files say what each key was made of
    r5 = M.load_or_train(TASK, demos, piper, a, tmp_path, retrain=True, parallel=False)
    assert r5["trained_models"] == ["density", "grasp"]
    d = r1["cache_dir"]
    assert json.loads((d / "key.json").read_text())["density"] == {"n_iters": 5}
    assert json.loads((d / M.grasp_cache_key(a) / "key.json").read_text())["grasp"] == {"epochs": 3}
    # a cache folder whose density was deleted: the density trains again, as models_to_train says
    import shutil

    shutil.rmtree(d / "density")
    assert M.models_to_train(TASK, a, tmp_path) == ["density"]
    r6 = M.load_or_train(TASK, demos, piper, a, tmp_path, parallel=False)
    assert r6["trained_models"] == ["density"]


def test_grasp_fit_in_a_second_process_equals_the_fit_here(tmp_path):
    """The grasp model trained in a spawned process beside the density (``_GraspFitProcess``,
    one torch and one BLAS thread as the jfto commands run) has the same weights, bit for bit,
    as the same fit in this process; its progress comes back; a failing fit raises its error."""
    import torch
    from threadpoolctl import threadpool_limits

    from jfto_drake.grasp import GraspModel, gripper_dims
    from jfto_drake.robot import Piper

    rng = np.random.default_rng(0)
    th, z = rng.uniform(0, 2 * np.pi, 1500), rng.uniform(-0.05, 0.05, 1500)
    P = np.stack([0.025 * np.cos(th), 0.025 * np.sin(th), z], 1)       # a cylinder's side, 5 cm across
    N = np.stack([np.cos(th), np.sin(th), 0 * th], 1)
    dims = gripper_dims(Piper().gripper)
    cfg = M.ModelCfg(grasp={"epochs": 2, "mining_rounds": 1, "mining_epochs": 1, "n_hard_per": 1,
                            "soft_ratio": 1.0, "hidden": [16, 16],
                            "gpg": {"target_grasps": 60, "max_samples": 200}})
    here = tmp_path / "here"
    here.mkdir()
    n_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(1):
            a = M._fit_grasp(here, P, N, dims, cfg, "cylinder")
    finally:
        torch.set_num_threads(n_threads)
    there = tmp_path / "there"
    there.mkdir()
    calls = []
    b = M._GraspFitProcess(there, P, N, dims, cfg, "cylinder").wait(lambda *c: calls.append(c))
    assert isinstance(b, GraspModel) and (there / "key.json").is_file()
    for (Wa, ba), (Wb, bb) in zip(a.weights, b.weights):
        np.testing.assert_array_equal(Wa, Wb)
        np.testing.assert_array_equal(ba, bb)
    # reports queued while nobody waited are passed on as the newest one only
    assert calls and calls[-1][:2] == (3, 3) and [c[0] for c in calls] == sorted({c[0] for c in calls})
    assert all("left_s" in c[2] for c in calls)
    bad = M.ModelCfg(grasp={"epochs": 2, "no_such_option": 1})
    with pytest.raises(M.JftoError, match="no_such_option"):
        M._GraspFitProcess(tmp_path / "bad", P, N, dims, bad, "cylinder").wait()


class _DeadProcess:
    exitcode = 0

    def is_alive(self):
        return False

    def join(self, timeout=None):
        pass


def test_grasp_fit_backlog_is_passed_on_as_its_newest_report(tmp_path):
    """``_GraspFitProcess.wait`` on a queue that already holds five progress reports and the end:
    one call, with the fifth; an error queued behind reports is raised; an ended process without a
    model says so."""
    import queue

    def waiting(items):
        w = M._GraspFitProcess.__new__(M._GraspFitProcess)
        w.g, w.queue, w.proc = tmp_path, queue.Queue(), _DeadProcess()
        for it in items:
            w.queue.put(it)
        return w

    calls = []
    progress = [("progress", (k, 5, {"left_s": 5.0 - k})) for k in range(1, 6)]
    from jfto_drake.errors import CheckpointError

    with pytest.raises(CheckpointError):          # no model in tmp_path: the queue was read to its end
        waiting(progress + [("done", None)]).wait(lambda *c: calls.append(c))
    assert calls == [(5, 5, {"left_s": 0.0})]
    with pytest.raises(M.JftoError, match="training the grasp model failed: boom"):
        waiting(progress + [("error", "boom")]).wait()
    with pytest.raises(M.JftoError, match="ended .exit code 0. without a model"):
        waiting([]).wait()


def test_task_hash_covers_the_set_files_only(tmp_path):
    """A plan written into the task folder keeps the cache key (a repeated plan loads its models);
    a changed demonstration changes it. The key of a folder holding only the set's files is the one
    the former hash over every file gave, so existing caches stay valid."""
    import hashlib
    import shutil

    task = tmp_path / "drill"
    shutil.copytree(TASK, task)
    key = M.task_content_hash(task)
    h = hashlib.sha256()
    for p in sorted(task.rglob("*")):
        h.update(str(p.relative_to(task)).encode())
        h.update(p.read_bytes())
    assert key == h.hexdigest()[:16]
    (task / "report.json").write_text("{}")
    (task / "plan1").mkdir()
    (task / "plan1" / "plan.npz").write_bytes(b"x")
    (task / "demo_000.npz.bak").write_bytes(b"x")
    assert M.task_content_hash(task) == key
    d = task / "demo_000.npz"
    d.write_bytes(d.read_bytes() + b"\0")
    assert M.task_content_hash(task) != key
