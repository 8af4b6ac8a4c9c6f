"""Reference plans without the optimizer (``bench.reference_plans``): IK along a demonstration with its reference grasp."""
from __future__ import annotations

import numpy as np
import pytest

from test_sim_standin import get_piper


@pytest.fixture(scope="module")
def piper():
    return get_piper()


def test_metertape_reference_plan_follows_its_demonstration(piper, tmp_path):
    """The object X_WG(q) inv(X_OG) lies on demonstration 0 (IK within 1 mm / 0.01 rad) at every waypoint,
    the joints stay in their limits, and the written directory loads back as the same plan."""
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.geometry import lie as G
    from jfto_drake.bench.reference_plans import write_reference_plan_dir
    from jfto_drake.sim.plan_io import load_plan

    rep, plan = write_reference_plan_dir(piper, "metertape", tmp_path)
    info = rep["reference_plan"]
    assert info["grasp_source"] == "reference" and info["demo_index"] == 0
    demos = DemoSet.load(resolve_task("metertape"))
    X_demo = demos[0].pose_at(np.linspace(0.0, 1.0, 33))
    X_obj = np.stack([piper.X_WG(q) for q in plan.q]) @ G.se3_inverse(plan.X_OG)
    assert plan.q.shape == (33, 6)
    assert np.max(np.linalg.norm(X_obj[:, :3, 3] - X_demo[:, :3, 3], axis=1)) < 1e-3
    assert np.max(G.rotation_angle(X_obj[:, :3, :3], X_demo[:, :3, :3])) < 0.01
    assert np.all(plan.q >= piper.q_lower - 1e-9) and np.all(plan.q <= piper.q_upper + 1e-9)
    np.testing.assert_allclose(plan.X_OG, demos.metadata.extra["reference_grasps_O"][0])
    back = load_plan(tmp_path)
    np.testing.assert_allclose(back.q, plan.q)
    np.testing.assert_allclose(back.t[-1], demos[0].t[-1] - demos[0].t[0])
    assert rep["method"] == "reference_ik"


def test_gripper_penetration_sees_a_point_in_the_palm(piper):
    """Planted fault: a point at the centre of a palm box lies half its smallest edge inside it
    (closed form of a box's signed distance); points 0.5 m away are clear."""
    from jfto_drake.bench.reference_plans import gripper_penetration, gripper_primitives_G

    prims = gripper_primitives_G(piper, 0.076)
    X_WG = np.eye(4)
    X_WG[:3, 3] = [0.3, 0.0, 0.2]
    prim, X_GL = next((p, X) for p, X in prims if p.link == "link6" and p.kind == "box")
    c_G = (X_GL @ prim.X_LP)[:3, 3]
    pen = gripper_penetration(prims, X_WG, (c_G + X_WG[:3, 3])[None, :], backoffs_m=(0.0,))
    assert pen >= 0.5 * min(prim.dims) - 1e-9
    assert pen <= 0.5 * max(max(p.dims) for p, _ in prims)
    far = np.array([[0.8, 0.0, 0.2], [0.3, 0.5, 0.2]])
    assert gripper_penetration(prims, X_WG, far) == 0.0
    # backing off along -z_G moves the gripper away from a point just past the fingertips
    tip = X_WG[:3, 3] + np.array([0.0, 0.0, piper.gripper.tip_z + 0.001])
    assert gripper_penetration(prims, X_WG, tip[None, :], backoffs_m=(0.02, 0.04)) == 0.0


def test_no_reference_grasps_is_a_clear_error(piper):
    from jfto_drake.bench.reference_plans import ReferencePlanError, reference_plan

    class _Meta:
        extra: dict = {}
        name = "mine"

    class _Demos:
        metadata = _Meta()

        def __len__(self):
            return 1

    with pytest.raises(ReferencePlanError, match="reference_grasps_O"):
        reference_plan(piper, _Demos())


@pytest.mark.slow
def test_metertape_reference_plan_is_held_in_simulation(piper, tmp_path):
    """The tape case, carried along demonstration 0 with its reference grasp, on the task's own
    fixtures (``simulate_dir``): held (slip < 1 cm and 5 deg), the simulated case within 3 mm and
    0.1 rad of demonstration 0 at every waypoint, no contact besides fingers-object and
    object-support. The reference pinch is not antipodal (the surfaces under the pads are tilted
    10 and 28 deg): closing turns the case about 3 deg, and the verdict names that and only that
    (``docs/decisions.md``, 2026-12-24: the metertape reference plan in simulation)."""
    import json

    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.geometry import lie as G
    from jfto_drake.sim.config import SimCfg
    from jfto_drake.bench.reference_plans import write_reference_plan_dir
    from jfto_drake.sim.job import simulate_dir

    write_reference_plan_dir(piper, "metertape", tmp_path, n_waypoints=17)
    out, res, _ = simulate_dir(tmp_path, cfg=SimCfg(settle_s=0.2, approach_s=0.6, hold_s=0.3, record_hz=25.0),
                               piper=piper)
    assert out["held"] and not out["dropped"], out["failure_reasons"]
    assert out["slip_m"] < 0.01 and out["slip_rad"] < np.deg2rad(5.0)
    assert out["unexpected_contacts"] == []
    # the simulated case against demonstration 0 itself (the metrics' nearest demonstration
    # switches to another one 2 cm away, so their difference does not measure the tracking)
    X_sim = res.X_WO[res.waypoint_rows]
    X_demo = DemoSet.load(resolve_task("metertape"))[0].pose_at(np.asarray(out["phase"]))
    assert np.max(np.linalg.norm(X_sim[:, :3, 3] - X_demo[:, :3, 3], axis=1)) < 3e-3
    assert np.max(G.rotation_angle(X_sim[:, :3, :3], X_demo[:, :3, :3])) < 0.1
    # the case really travelled: start and end 0.4 m apart along y in the demonstration
    assert np.linalg.norm(X_sim[-1, :3, 3] - X_sim[0, :3, 3]) > 0.3
    # the pinch is not flush, and the verdict says so: one reason, the grasp's
    tr = out["tracking"]
    assert 0.03 < tr["grasp_offset_after_closing_rad"] < 0.1 and tr["grasp_offset_after_closing_m"] < 0.005
    assert min(tr["pad_footprint"][k]["tilt_deg"] for k in ("+y", "-y")) > 5.0
    assert len(out["failure_reasons"]) == 1 and "not flush" in out["failure_reasons"][0]
    assert out["within_target"] is False
    assert json.loads((tmp_path / "simulation.json").read_text())["held"] is True
