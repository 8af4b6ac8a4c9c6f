"""User constraints (jfto_drake.constraints) on the toy arm of test_planning_pipeline.

Each built-in kind is checked in closed form against the unconstrained plan: the unconstrained
plan breaks it (the verification says so, by name and phase), the constrained one keeps it
within the check's tolerance, with SNOPT as program constraints and with Adam as penalties.
"""
from __future__ import annotations

import numpy as np
import pytest

import jfto_drake as jfto
from jfto_drake import constraints as C

from test_planning_pipeline import _starts, floor_checker, make_toy_context

TOL = C.CHECK_TOL


@pytest.fixture(scope="module")
def toy():
    return make_toy_context()


def _planner(toy, solver="snopt", *constraints):
    ctx, q_star, X_OG = toy
    p = jfto.Planner.from_context(ctx, name="toy", solver=solver, n_starts=1, path_checker=floor_checker(ctx.piper),
                                  starts=_starts(q_star, X_OG, 1))
    return p.constrain(*constraints)


@pytest.fixture(scope="module")
def free_plan(toy):
    """The unconstrained SNOPT plan (it follows the demonstration)."""
    return _planner(toy).plan()


def _check(c, plan_, ctx):
    c.bind(ctx)
    return c.check(plan_.q, plan_.X_WO, ctx.phase, plan_.X_WO @ plan_.X_OG)


def _only(plan_):
    (u,) = plan_.user_constraints
    return u


def _mid_box(toy):
    ctx = toy[0]
    return C.ObjectOutsideBox(center=ctx.X_WO_demos[0, 4, :3, 3], size=(0.03, 0.03, 0.03), margin_m=0.005,
                              name="box_on_path")


def test_the_verification_reports_a_broken_constraint_by_name_and_phase(toy, free_plan):
    """The unconstrained plan carries the object's origin through a box centred on the demonstrated
    phase-0.5 position: 2 cm deep (1.5 cm half size + 0.5 cm margin) at phase 0.5, and the check says so."""
    ctx = toy[0]
    r = _check(_mid_box(toy), free_plan, ctx)
    assert not r["satisfied"] and r["worst_violation"] == pytest.approx(0.02, abs=2e-3)
    assert 0.5 in r["where_phase"] and 0.0 not in r["where_phase"] and 1.0 not in r["where_phase"]
    # through the planner: the same numbers in the report, and no success
    v = free_plan.result.best.verification
    C.verify_constraints(v, ctx, [_mid_box(toy)], free_plan.q, free_plan.X_OG, free_plan.X_WO)
    assert not v.success and v.user_constraints[0]["name"] == "box_on_path"
    assert any("'box_on_path' violated by up to 0.0" in f and "0.5" in f for f in v.failures), v.failures


@pytest.mark.parametrize("solver", ["snopt", "adam"])
def test_a_box_the_straight_path_crosses_is_avoided(toy, solver):
    p = _planner(toy, solver, _mid_box(toy)).plan()
    u = _only(p)
    assert p.success, p.failures
    assert u["name"] == "box_on_path" and u["satisfied"] and u["worst_violation"] <= TOL and u["where_phase"] == []
    X = p.X_WO[:, :3, 3] - toy[0].X_WO_demos[0, 4, :3, 3]
    assert np.all(np.abs(X).max(-1) >= 0.015 + 0.005 - TOL)  # outside the box + margin, every waypoint
    assert p.report["user_constraints"] == p.user_constraints
    word = "penalties in Adam's score" if solver == "adam" else "constraints of the SNOPT program"
    assert word in p.report["user_constraints_mode"]


def test_the_gripper_stays_inside_a_box_over_a_window(toy, free_plan):
    """G's origin within a 2 cm box around its demonstrated phase-0.25 position, shifted 2 cm in x,
    over phases 0.25-0.375: the free plan is 1-2 cm outside, the constrained one inside."""
    ctx, q_star, X_OG = toy
    G = (ctx.X_WO_demos[0] @ X_OG)[:, :3, 3]
    c = C.GripperInBox(center=G[2] + [0.02, 0, 0], size=(0.02, 0.02, 0.02), window=(0.25, 0.375))
    assert not _check(c, free_plan, ctx)["satisfied"]
    p = _planner(toy, "snopt", c).plan()
    assert _only(p)["satisfied"] and p.success, p.failures
    G_plan = (p.X_WO @ p.X_OG)[2:4, :3, 3]
    assert np.all(np.abs(G_plan - c.center) <= 0.01 + TOL)


def test_an_orientation_the_free_plan_breaks_is_kept_over_its_window(toy, free_plan):
    """The demonstration tilts the object 0.51 rad by its end; upright within 0.05 rad until phase
    0.5 is kept there, and the rest of the motion may tilt."""
    ctx = toy[0]
    c = C.ObjectUpright(until_phase=0.5, tol_rad=0.05)
    free = _check(c, free_plan, ctx)
    assert not free["satisfied"] and free["worst_violation"] == pytest.approx(0.253 - 0.05, abs=0.01)
    p = _planner(toy, "snopt", C.ObjectUpright(until_phase=0.5, tol_rad=0.05)).plan()
    assert p.success, p.failures
    tilt = p.tilt_rad()
    assert np.all(tilt[ctx.phase <= 0.5] <= 0.05 + TOL)
    assert tilt[-1] > 0.2  # free after the window


def test_adam_keeps_the_orientation_as_a_penalty(toy):
    ctx = toy[0]
    p = _planner(toy, "adam", C.ObjectUpright(until_phase=1.0, tol_rad=0.05)).plan()
    assert p.success, p.failures
    assert np.all(p.tilt_rad() <= 0.05 + TOL)
    assert "penalties" in p.report["user_constraints_mode"]


def test_the_object_reaches_a_pose_at_a_phase(toy, free_plan):
    """A target 2 cm off the demonstrated phase-0.5 position, 5 mm tolerance."""
    ctx = toy[0]
    X = ctx.X_WO_demos[0, 4].copy()
    X[:3, 3] += [0.02, 0.0, 0.0]
    c = C.PoseAtPhase(X, phase=0.5, pos_tol_m=0.005, rot_tol_rad=None)
    assert _check(c, free_plan, ctx)["worst_violation"] == pytest.approx(0.015, abs=2e-3)
    p = _planner(toy, "snopt", c).plan()
    u = _only(p)
    assert p.success and u["satisfied"] and u["position_error_m"] <= 0.005 + TOL


def test_final_and_initial_configuration_and_joint_bounds(toy, free_plan):
    ctx, q_star = toy[0], toy[1]
    q_end = q_star[-1] + [0.1, 0, 0, 0, 0, 0]
    cs = [C.FinalConfiguration(q_end, tol_rad=0.01),
          C.JointBounds(upper=[0.15, None, None, None, None, None], window=(0.25, 0.75)),
          C.InitialConfiguration(lower=[None, None, None, None, 0.45, None], upper=[None] * 6)]
    assert not _check(cs[0], free_plan, ctx)["satisfied"] and not _check(cs[1], free_plan, ctx)["satisfied"]
    p = _planner(toy, "snopt", *cs).plan()
    assert p.success, p.failures
    assert [u["satisfied"] for u in p.user_constraints] == [True, True, True]
    assert np.all(np.abs(p.q[-1] - q_end) <= 0.01 + 1e-6)
    mid = (ctx.phase >= 0.25) & (ctx.phase <= 0.75)
    assert np.all(p.q[mid, 0] <= 0.15 + 1e-6) and p.q[0, 4] >= 0.45 - 1e-6


@pytest.mark.parametrize("solver", ["ipopt", "nlopt"])
def test_ipopt_and_nlopt_honour_a_final_configuration(toy, solver):
    q_end = toy[1][-1] + [0.1, 0, 0, 0, 0, 0]
    p = _planner(toy, solver, C.FinalConfiguration(q_end, tol_rad=0.01)).plan()
    assert _only(p)["satisfied"] and np.all(np.abs(p.q[-1] - q_end) <= 0.01 + 1e-5)
    assert solver.upper() in p.report["user_constraints_mode"]


@pytest.mark.slow
def test_an_extra_obstacle_on_the_path_is_cleared_between_the_waypoints(toy, free_plan):
    """A 1 cm ball at the demonstrated phase-0.5 position of the object: the carried object's cloud
    runs 1.3 cm into it (its 5 mm margin included). With the obstacle's rows (at the waypoints and
    three points between each two) the plan clears it on the densely checked path (about 1.5 min)."""
    ctx = toy[0]

    def ball():
        return C.Obstacles(spheres=[(ctx.X_WO_demos[0, 4, :3, 3], 0.01)], margin_m=0.005, softmin_m=0.01, name="ball")

    free = _check(ball(), free_plan, ctx)
    assert not free["satisfied"] and free["worst_violation"] > 0.01
    p = _planner(toy, "snopt", ball()).plan()
    u = _only(p)
    assert u["satisfied"] and u["min_clearance_m"] >= 0.005 - TOL and p.success, p.failures
    assert u["min_clearance_m"] == pytest.approx(0.005 - u["worst_violation"])


def test_a_raw_drake_hook_binds_a_pydrake_constraint_to_one_waypoint(toy, free_plan):
    """q_4's first joint >= 0.3 rad (the demonstration has 0.15): a pydrake linear constraint."""
    ctx = toy[0]

    def hook(pc):
        return [pc.prog.AddLinearConstraint(pc.q_vars[4, 0] >= 0.3)]

    c = C.DrakeHook(hook, name="joint1_at_half")
    r = _check(c, free_plan, ctx)
    assert not r["satisfied"] and r["worst_violation"] == pytest.approx(0.3 - free_plan.q[4, 0], abs=1e-9)
    assert r["where_phase"] == [0.5]
    p = _planner(toy, "snopt", C.DrakeHook(hook, name="joint1_at_half")).plan()
    assert _only(p)["satisfied"] and p.q[4, 0] >= 0.3 - 1e-6 and p.success, p.failures
    with pytest.raises(C.ConstraintError, match="returned no bindings"):
        _check(C.DrakeHook(lambda pc: [], name="empty"), free_plan, ctx)


def test_contradictory_constraints_are_named_before_any_solve(toy):
    ctx = toy[0]
    hi = np.asarray(ctx.piper.q_upper, float)
    q_bad = toy[1][-1].copy()
    q_bad[2] = hi[2] + 0.5
    with pytest.raises(C.ConstraintError, match=r"joint 3: 'final_configuration' .* phases \[1.0\]"):
        _planner(toy, "snopt", C.FinalConfiguration(q_bad, tol_rad=0.01)).plan()
    a = C.ObjectInBox(center=(0, 0, 0.6), size=(0.05, 0.05, 0.05), window=(0.0, 0.5), name="A")
    b = C.ObjectInBox(center=(0.2, 0, 0.6), size=(0.05, 0.05, 0.05), window=(0.25, 1.0), name="B")
    with pytest.raises(C.ConstraintError, match=r"'A' and 'B' .* phases \[0.25, 0.375, 0.5\]"):
        _planner(toy, "snopt", a, b).plan()


def test_an_impossible_orientation_ends_in_a_report_not_an_exception(toy):
    """Upright within 0.01 rad and, at the same phases, tilted 0.5 rad from it: no plan can; the
    plan comes back with success False and the report names the broken constraint."""
    a = C.ObjectUpright(until_phase=1.0, tol_rad=0.01, name="upright")
    b = C.ObjectOrientationCone(direction_W=(np.sin(0.5), 0, np.cos(0.5)), tol_rad=0.01, axis_O=(0, 0, 1),
                                window=(0.5, 1.0), name="tilted")
    p = _planner(toy, "snopt", a, b).plan(snopt=jfto_snopt(20))
    assert not p.success
    broken = {u["name"] for u in p.user_constraints if not u["satisfied"]}
    assert broken and broken <= {"upright", "tilted"}
    assert any("user constraint" in f for f in p.failures)


def jfto_snopt(majors):
    from jfto_drake.planning.solvers import SnoptCfg

    return SnoptCfg(major_iterations_limit=majors)


def test_row_jacobians_match_finite_differences(toy):
    """The program rows' Jacobian (q_0's part through the grasp included) against central differences."""
    from jfto_drake.planning.program import build_trajectory_program

    ctx, q_star, X_OG = toy
    obj = ctx.objective("joint", ref_demo=0)
    cols = list(range(6)) + list(range(24, 30))  # q_0 (through the grasp too) and q_4
    for c in [C.ObjectUpright(until_phase=0.5, tol_rad=0.05), _mid_box(toy),
              C.Obstacles(spheres=[(ctx.X_WO_demos[0, 4, :3, 3], 0.01)], name="ball")]:
        tp = build_trajectory_program(len(q_star), ctx.piper.q_lower, ctx.piper.q_upper, None, ctx.dt, q_init=q_star)
        C.add_to_program(tp, ctx, obj, [c])
        f = tp.constraints[-1]
        x = (q_star + np.random.default_rng(1).normal(scale=0.02, size=q_star.shape)).reshape(-1)
        g, J = (np.array(a) for a in f.evaluate(x))
        Jn = J.copy()
        for i in cols:
            e = np.zeros_like(x)
            e[i] = 1e-6
            Jn[:, i] = (np.array(f.evaluate(x + e)[0]) - np.array(f.evaluate(x - e)[0])) / 2e-6
        np.testing.assert_allclose(J, Jn, atol=1e-5 * max(1.0, np.abs(Jn).max()), err_msg=c.name)


def test_bad_settings_name_the_field():
    with pytest.raises(C.ConstraintError, match="phase window"):
        C.ObjectUpright(until_phase=1.5)
    with pytest.raises(C.ConstraintError, match="size must be positive"):
        C.ObjectInBox(center=(0, 0, 0), size=(0.1, -0.1, 0.1))
    with pytest.raises(C.ConstraintError, match="6 finite joint angles"):
        C.FinalConfiguration([0.0, 1.0])
    with pytest.raises(C.ConstraintError, match="lower <= upper"):
        C.JointBounds(lower=[1.0] * 6, upper=[0.0] * 6)
    with pytest.raises(C.ConstraintError, match="at least one box"):
        C.Obstacles()
    with pytest.raises(C.ConstraintError, match="DrakeHook needs a function"):
        C.DrakeHook(42)


def test_adam_honours_a_raw_drake_hook_as_a_penalty(toy):
    """The hook's bindings give Adam a penalty (their values and Drake's AutoDiff gradients)."""
    p = _planner(toy, "adam", C.DrakeHook(lambda pc: [pc.prog.AddLinearConstraint(pc.q_vars[4, 0] >= 0.3)],
                                          name="joint1_at_half")).plan()
    assert _only(p)["satisfied"] and p.q[4, 0] >= 0.3 - TOL and p.success, p.failures


def test_a_drake_position_constraint_on_the_piper_is_checked_at_its_waypoint():
    """An inverse_kinematics.PositionConstraint on the real Piper plant, bound to waypoint 2's
    plant positions (the arm's variables and the fingers held at the carry opening): it holds at
    the configuration whose G it was made from, and elsewhere fails by the position error beyond
    its 1 cm box, at that waypoint's phase."""
    from types import SimpleNamespace

    from pydrake.multibody.inverse_kinematics import PositionConstraint

    from jfto_drake.robot.piper import Piper

    piper = Piper()
    ctx = SimpleNamespace(piper=piper, opening=0.04, phase=np.linspace(0.0, 1.0, 5))
    q = np.tile(piper.q_home, (5, 1))
    q[2] += [0.3, 0.2, -0.2, 0.1, 0.2, 0.0]
    target = piper.X_WG(q[2])[:3, 3]

    def reach(pc):
        p = pc.plant
        c = PositionConstraint(p, p.world_frame(), target - 0.01, target + 0.01, p.GetFrameByName("G"),
                               np.zeros(3), pc.plant_context())
        return [pc.prog.AddConstraint(c, pc.full_position_vars(2))]

    h = C.DrakeHook(reach, name="reach")
    h.bind(ctx)
    r = h.check(q, None, ctx.phase)
    assert r["satisfied"] and r["worst_violation"] == pytest.approx(-0.01, abs=1e-9)
    far = np.tile(piper.q_home, (5, 1))
    err = np.abs(piper.X_WG(far[2])[:3, 3] - target).max()
    assert err > 0.02
    r = h.check(far, None, ctx.phase)
    assert not r["satisfied"] and r["worst_violation"] == pytest.approx(err - 0.01, abs=1e-9)
    assert r["where_phase"] == [0.5]
