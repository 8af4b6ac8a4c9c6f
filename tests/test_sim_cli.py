"""``jfto simulate DIR`` end to end on a plan made without the planner.

The demonstration set is built in code: its demonstration 0 is exactly the planned
object path, so the plan's ``avg_dist_diff_m`` against it is 0 (closed form) and the
simulated one measures how far the carried box strays.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from test_sim_standin import get_piper


@pytest.mark.slow
def test_simulate_command_writes_simulation_json(tmp_path, capsys):
    from jfto_drake.cli.main import main
    from jfto_drake.data.demoset import DemoSet, Demonstration
    from jfto_drake.sim.plan_io import save_plan
    from jfto_drake.bench.selfplan import box_points_O, simple_box_plan

    piper = get_piper()
    plan = simple_box_plan(piper, lift_m=0.06, shift_y_m=0.04, turn_rad=0.2, n_waypoints=9)
    n = len(plan.q)
    other = plan.X_WO.copy()
    other[:, 0, 3] += 0.03
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(0.1, 0.6, 800), rng.uniform(-0.3, 0.3, 800), np.zeros(800)]
    demos = DemoSet([Demonstration(np.linspace(0, 2, n), plan.X_WO, name="same"),
                     Demonstration(np.linspace(0, 2, n), other, name="shifted")],
                    box_points_O(), table)
    task_dir = tmp_path / "box_task"
    demos.save(task_dir)
    np.testing.assert_allclose(np.asarray(DemoSet.load(task_dir).resample(n))[0], plan.X_WO, atol=1e-9)
    plan_dir = tmp_path / "run"
    plan.phase = None
    save_plan(plan_dir, plan)
    (plan_dir / "report.json").write_text(json.dumps({"task": str(task_dir)}))

    assert main(["simulate", str(plan_dir)]) == 0
    printed = capsys.readouterr().out
    assert "held True" in printed
    out = json.loads((plan_dir / "simulation.json").read_text())
    for key in ("dropped", "slip_m", "slip_rad", "unexpected_contacts", "peak_torque_ratio", "metrics"):
        assert key in out
    assert out["metrics_plan"]["avg_dist_diff_m"] == pytest.approx(0.0, abs=1e-9)
    assert out["metrics_plan"]["closest_demonstration"] == 0
    assert out["metrics"]["avg_dist_diff_m"] < 0.01
    assert out["metrics_difference"]["avg_rot_diff_rad"] < 0.05
    assert out["within_target"] is True
    assert out["unexpected_contacts"] == []          # the table is a support, not a collision
    # the task gives no mass: the default 0.2 kg, said so; the margin at the default 20 N per finger
    ph, hm = out["object_physics"], out["holding_margin"]
    assert ph["mass_kg"] == 0.2 and ph["mass_source"].startswith("the default, SimCfg.object_mass_kg") and out["config"]["object_mass_kg"] == 0.2
    assert hm["grip_force_N"] == 20.0 and "models/piper/README.md" in hm["grip_force_source"]
    assert hm["max_mass_shear_kg"] == pytest.approx(2 * 1.0 * 20.0 / 9.81)
    assert hm["max_mass_kg"] == min(v for v in (hm["max_mass_shear_kg"], hm["max_mass_torsion_kg"]) if v is not None)
    assert "object mass 0.200 kg: the default, SimCfg.object_mass_kg (task.json gives no object_mass_kg)" in printed
    assert f"holds up to {hm['max_mass_kg']:.3f} kg" in printed and "at F = 20.0 N per finger: the default" in printed
    assert len(out["object_trajectory"]["X_WO"]) == n
    assert (plan_dir / "simulation.html").stat().st_size > 100_000
    assert (plan_dir / "simulation_errors.png").is_file()

    # jfto view serves the same directory (plan + simulation) on localhost.
    assert main(["view", str(plan_dir), "--seconds", "0", "--density-samples", "0", "--grasps", "0"]) == 0
    shown = capsys.readouterr().out
    assert "http://localhost:" in shown and "with the simulated execution" in shown

    # A missing plan is a clean user error (exit code 2, no traceback).
    assert main(["simulate", str(tmp_path / "nowhere")]) == 2
    assert "no plan" in capsys.readouterr().err
