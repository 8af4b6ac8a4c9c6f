"""Benchmark tasks planned end to end: models trained (small, ``ModelCfg.quick()``), the joint
SNOPT plan verified, its metrics in range, and the plan held in the Drake simulation.

Two tasks, a pour and a strike: each trains its quick models on a fresh cache (most of the time,
the grasp classifier), 28-37 min per task on this 2-core machine while other work ran beside it."""
from __future__ import annotations

import json
import time

import pytest

TASKS = ("cup", "hammer")


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_benchmark_task_plans_verifies_and_is_held(task, tmp_path):
    from jfto_drake.task_models import ModelCfg
    from jfto_drake.planning.run import PlanJob, run_plan_job
    from jfto_drake.sim.job import simulate_dir

    t0 = time.perf_counter()
    out = tmp_path / task
    job = PlanJob(task=task, out_dir=str(out), solver="snopt", seed=0, models=ModelCfg.quick(),
                  cache_dir=str(tmp_path / "cache"))
    rep = run_plan_job(job)
    t_plan = time.perf_counter() - t0
    assert rep["success"], rep["verification"]["failures"]
    assert rep["verification"]["failures"] == []
    m = rep["metrics"]
    # measured on cup: 0.0065 m, 0.081 rad, clearance 4e-6 m
    assert 0.0 <= m["avg_dist_diff_m"] < 0.02, m
    assert 0.0 <= m["avg_rot_diff_rad"] < 0.15, m
    assert m["min_clearance_m"] >= -1e-3, m
    assert rep["verification"]["joint_limit_violation_rad"] == 0.0
    sim, _, _ = simulate_dir(out)
    print(task, "plan", round(t_plan, 1), "s, total", round(time.perf_counter() - t0, 1), "s",
          json.dumps({k: sim[k] for k in ("held", "slip_m", "slip_rad", "within_target")}), m)
    assert sim["held"] and sim["within_target"], sim["failure_reasons"]
    assert sim["slip_m"] < 0.01 and sim["unexpected_contacts"] == []
    assert json.loads((out / "simulation.json").read_text())["held"] is True
