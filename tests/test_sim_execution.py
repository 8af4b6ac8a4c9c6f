"""The contact simulation holds a grasped box, and reports planted faults.

A plan made without the planner (``bench.selfplan``: IK of a lift-carry-turn path with a
45-degree top grasp of a 4 x 4 x 10 cm box) is executed: approach from the pre-grasp
pose, close with the grip force, track the timed plan.
"""
from __future__ import annotations

import numpy as np
import pytest

from test_sim_standin import get_piper

from jfto_drake.sim.config import SimCfg
from jfto_drake.sim.run import simulate_plan
from jfto_drake.bench.selfplan import box_points_O, simple_box_plan


@pytest.fixture(scope="module")
def setup():
    piper = get_piper()
    plan = simple_box_plan(piper, lift_m=0.08, shift_y_m=0.06, turn_rad=0.3, n_waypoints=12)
    return piper, plan, box_points_O()


def _fast() -> SimCfg:
    return SimCfg(settle_s=0.2, approach_s=0.6, close_s=0.5, hold_s=0.3, record_hz=25.0)


@pytest.mark.slow
def test_box_is_held_and_follows_the_plan(setup):
    piper, plan, pts = setup
    res = simulate_plan(piper, plan, pts, None, _fast())
    assert not res.dropped
    assert res.slip_m < 0.01 and res.slip_rad < np.deg2rad(5.0), (res.slip_m, res.slip_rad)
    # the object really went up with the gripper: 8 cm lift, tracked within 1 cm
    lift = res.X_WO[res.waypoint_rows][-1, 2, 3] - res.X_WO[0, 2, 3]
    assert lift > 0.07
    assert res.tracking["max_position_diff_m"] < 0.01
    assert res.tracking["max_rotation_diff_rad"] < 0.05
    assert res.unexpected_contacts == [], res.unexpected_contacts
    assert 0.0 < res.peak_torque_ratio < 1.0
    assert res.failure_reasons == []
    # the grip measured on the pad patches: each pad pushes with the grip force (20 N), both
    # patches have area, the box's weight (0.2 kg) is far within their torsional friction
    g = res.tracking["grip"]
    assert g["pads_in_contact"] == 2
    np.testing.assert_allclose(g["normal_force_N"], [20.0, 20.0], rtol=0.1)
    assert min(g["patch_area_m2"]) > 1e-5
    assert 0.0 < g["torsion_demand_Nm"] < g["torsion_capacity_Nm"]
    assert 0.5 * 0.2 * 9.81 < g["shear_demand_N"] <= 0.2 * 9.81 * (1 + 1e-9)  # weight in the pads' plane
    j = res.to_json()
    assert j["held"] and j["object_trajectory"]["X_WO"] and len(j["object_trajectory"]["X_WO"]) == len(plan.q)


@pytest.mark.slow
def test_weak_grip_drops_the_box(setup):
    """Planted fault: 0.2 N per finger cannot hold 0.2 kg (needs > 1 N at mu = 1)."""
    piper, plan, pts = setup
    cfg = _fast()
    cfg.grip_force_N = 0.2
    res = simulate_plan(piper, plan, pts, None, cfg)
    assert res.slip_m > 0.01
    assert not res.held
    assert any(r.startswith(("dropped", "slip")) for r in res.failure_reasons), res.failure_reasons


@pytest.mark.slow
def test_obstacle_in_the_path_is_an_unexpected_contact(setup):
    """Planted fault: a block of scene points where the carried box passes."""
    piper, plan, pts = setup
    X_mid = plan.X_WO[len(plan.q) // 2 + 2]
    rng = np.random.default_rng(0)
    block = X_mid[:3, 3] + rng.uniform(-0.03, 0.03, size=(400, 3)) + np.array([0.0, 0.0, 0.02])
    res = simulate_plan(piper, plan, pts, block, _fast())
    assert res.unexpected_contacts, "the obstacle was not reported"
    assert any("scene_fixture" in e["bodies"] for e in res.unexpected_contacts)
    assert any(r.startswith("collision") for r in res.failure_reasons)


@pytest.mark.slow
def test_grasp_off_the_object_is_reported(setup):
    """Planted fault: X_OG moved 0.2 m off the object (the gripper closes on air)."""
    from jfto_drake.geometry import lie as G
    from jfto_drake.sim.plan_io import PlanData

    piper, plan, pts = setup
    X_OG = plan.X_OG.copy()
    X_OG[:3, 3] += np.array([0.2, 0.0, 0.0])
    X_WO = np.stack([piper.X_WG(q) for q in plan.q]) @ G.se3_inverse(X_OG)
    bad = PlanData(q=plan.q, X_OG=X_OG, X_WO=X_WO, phase=plan.phase, opening=plan.opening)
    res = simulate_plan(piper, bad, pts, None, _fast())
    assert res.tracking["grasp_to_object_m"] > 0.15
    assert any(r.startswith("grasp: the planned G") for r in res.failure_reasons), res.failure_reasons
    assert not res.held
