"""A seed is an independent run: ``jfto plan --seed``, ``jfto.Planner(seed=...)`` and the
bench's jobs train the density, the grasp model and the field with that seed, each seed
in its own cache folder; the same seed reproduces the same weights."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from jfto_drake import task_models as M

TASK = Path(__file__).resolve().parents[1] / "data" / "tasks" / "drill"
#: a density small enough to train in seconds (the weights differ by seed all the same)
SMALL = {"n_iters": 20, "fast": False, "hidden": 16, "n_layers": 1, "batch_size": 64}


def _weights(cache_dir: Path) -> dict:
    from safetensors.numpy import load_file

    return load_file(str(cache_dir / "density" / "density.safetensors"))


@pytest.mark.skipif(not TASK.is_dir(), reason="data/tasks/drill absent")
def test_two_seeds_train_different_density_weights_and_a_seed_reproduces(tmp_path, monkeypatch):
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.grasp import GraspModel
    from jfto_drake.robot import Piper

    seeds_seen = []

    class _Stop(Exception):
        pass

    def grasp_fit(P, seed=0, **kw):   # the grasp model's seed is recorded; its training is not the point here
        seeds_seen.append(seed)
        raise _Stop

    monkeypatch.setattr(GraspModel, "fit", staticmethod(grasp_fit))
    demos, piper = DemoSet.load(TASK), Piper()
    dirs = {}
    for name, seed, root in (("a0", 0, tmp_path / "a"), ("a1", 1, tmp_path / "a"), ("b0", 0, tmp_path / "b")):
        with pytest.raises(_Stop):
            M.load_or_train(TASK, demos, piper, M.ModelCfg(density=dict(SMALL), field="exact", seed=seed), root,
                            parallel=False)   # the stand-in fit stays in this process
        dirs[name] = root / M.cache_key(TASK, M.ModelCfg(density=dict(SMALL), field="exact", seed=seed))
    assert seeds_seen == [0, 1, 0]
    assert dirs["a0"].name != dirs["a1"].name and dirs["a0"].name == dirs["b0"].name
    w0, w1, w0b = _weights(dirs["a0"]), _weights(dirs["a1"]), _weights(dirs["b0"])
    assert sorted(w0) == sorted(w1) == sorted(w0b)
    diff = max(float(np.abs(w0[k] - w1[k]).max()) for k in w0)
    assert diff > 1e-3, f"seeds 0 and 1 trained the same density (max weight difference {diff})"
    for k in w0:   # the same seed in a fresh cache: bit-identical weights
        np.testing.assert_array_equal(w0[k], w0b[k])


def test_plan_job_planner_and_bench_pass_the_seed_to_the_models(monkeypatch, tmp_path):
    """Where a plan's seed enters: ``run_plan_job`` (``jfto plan``), ``Planner`` and the bench's ``_job``."""
    import jfto_drake.api as api
    import jfto_drake.planning.run as run
    from jfto_drake.bench.harness import BenchCfg, _job

    seen = []

    class _Stop(Exception):
        pass

    def load_context(task_dir, model_cfg, *a, **kw):
        seen.append(model_cfg.seed)
        raise _Stop

    monkeypatch.setattr(run, "load_context", load_context)
    monkeypatch.setattr(M, "load_context", load_context)
    monkeypatch.setattr(api, "load_task", lambda t: api.Task(name="t", dir=tmp_path, demos=None))
    job = run.PlanJob(task=str(TASK), out_dir=str(tmp_path / "out"), seed=3, models=M.ModelCfg.quick())
    with pytest.raises(_Stop):
        run.run_plan_job(job)
    with pytest.raises(_Stop):
        api.Planner("t", seed=5, quick=True)
    assert seen == [3, 5]
    assert _job("drill", tmp_path, "joint", "snopt", 2, BenchCfg.quick_cfg()).models.seed == 2
    assert _job("drill", tmp_path, "joint", "snopt", 2, BenchCfg.quick_cfg()).models.density == M.ModelCfg.quick().density
