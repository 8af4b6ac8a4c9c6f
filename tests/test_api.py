"""The package-root API (jfto_drake.api) on the toy arm of test_planning_pipeline."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import jfto_drake as jfto
from jfto_drake import constraints as C

from test_planning_pipeline import _starts, floor_checker, make_toy_context


def test_import_is_light_and_names_resolve_lazily():
    code = ("import sys, jfto_drake as j; heavy = [m for m in ('torch', 'pydrake', 'open3d') if m in sys.modules]; "
            "print(heavy); j.Planner; j.ObjectUpright; print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]" and out[1] == "True"
    for name in ("load_task", "Planner", "Plan", "ObjectUpright", "AvoidBox", "FinalConfiguration", "DrakeHook"):
        assert getattr(jfto, name).__doc__, name


@pytest.fixture(scope="module")
def toy():
    return make_toy_context()


def test_plan_carries_the_report_and_saves_the_plan_folder(toy, tmp_path):
    ctx, q_star, X_OG = toy
    planner = jfto.Planner.from_context(ctx, name="toy", solver="snopt", n_starts=1,
                                        path_checker=floor_checker(ctx.piper), starts=_starts(q_star, X_OG, 1))
    q_end = q_star[-1] + [0.05, 0, 0, 0, 0, 0]
    assert planner.constrain(jfto.FinalConfiguration(q_end, tol_rad=0.01)) is planner
    plan = planner.plan()
    assert plan.success, plan.failures
    assert plan.q.shape == (9, 6) and np.all(np.abs(plan.q[-1] - q_end) <= 0.01 + 1e-6)
    assert plan.metrics["avg_dist_diff_m"] < 0.02 and plan.report["task"] == "toy"
    (u,) = plan.user_constraints
    assert u["name"] == "final_configuration" and u["satisfied"] and u["where_phase"] == []
    d = plan.save(tmp_path / "p")
    back = json.loads((d / "report.json").read_text())
    assert back["user_constraints"][0]["name"] == "final_configuration"
    assert back["success"] is True and "SNOPT program" in back["user_constraints_mode"]
    np.testing.assert_allclose(np.load(d / "plan.npz")["q"], plan.q)
    # the same planner without the constraint: no constraint report, the demonstration followed
    free = planner.clear_constraints().plan()
    assert free.user_constraints == [] and "user_constraints_mode" not in free.report
    assert free.success and free.metrics["avg_dist_diff_m"] < 0.01


def test_constrain_rejects_what_is_not_a_constraint_and_repeated_names(toy):
    ctx, q_star, X_OG = toy
    planner = jfto.Planner.from_context(ctx, name="toy")
    with pytest.raises(C.ConstraintError, match="not a constraint"):
        planner.constrain(lambda pc: None)
    planner.constrain(jfto.ObjectUpright(until_phase=0.4))
    with pytest.raises(C.ConstraintError, match="already added"):
        planner.constrain(jfto.ObjectUpright(until_phase=0.4))


def test_load_task_names_an_unknown_task():
    from jfto_drake.errors import JftoError

    with pytest.raises(JftoError):
        jfto.load_task("no_such_task_here")


def test_plan_runs_on_one_thread_and_gives_the_callers_threads_back(toy):
    import torch
    from threadpoolctl import threadpool_info

    ctx, q_star, X_OG = toy
    seen = []

    def progress(done, total, info):  # called from inside the plan
        seen.append((torch.get_num_threads(), max(p["num_threads"] for p in threadpool_info())))

    planner = jfto.Planner.from_context(ctx, name="toy", solver="snopt", n_starts=1, progress=progress,
                                        path_checker=floor_checker(ctx.piper), starts=_starts(q_star, X_OG, 1))
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        assert planner.plan().success
        assert seen and all(s == (1, 1) for s in seen), seen
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
