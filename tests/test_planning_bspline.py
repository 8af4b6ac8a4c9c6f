"""The B-spline variant (planning/bspline.py): basis, limits by the convex hull, chain rule, solves."""
from __future__ import annotations

import numpy as np
import pytest

from jfto_drake.planning.bspline import (BsplineCfg, BsplineSpecError, add_waypoint_cost, basis_matrix,
                                         build_bspline_program, fit_control_points, sample_parameters)
from jfto_drake.planning.planner import PlannerConfigError, PlannerCfg, plan
from jfto_drake.planning.solvers import SnoptCfg, SolveStatus

from test_planning_pipeline import _starts, floor_checker, make_toy_context

Q_LO, Q_HI = -np.array([2.6, 0.1, 2.9, 1.7, 1.2, 3.1]), np.array([2.6, 3.1, 0.1, 1.7, 1.2, 3.1])
V_MAX = np.array([1.0, 0.8, 1.2, 1.5, 1.5, 2.0])


def _time_trajectory(tp, P):
    """Drake's BsplineTrajectory of control points ``P`` (N, 6) over time [0, duration]."""
    from pydrake.math import BsplineBasis
    from pydrake.trajectories import BsplineTrajectory

    b = tp.trajopt.basis()
    knots_t = [k * tp.duration_s for k in b.knots()]
    return BsplineTrajectory(BsplineBasis(b.order(), knots_t), [p.reshape(-1, 1) for p in P])


@pytest.mark.parametrize("n_cp,order", [(6, 4), (10, 4), (8, 3), (12, 5)])
def test_basis_reproduces_drakes_bspline_trajectory(n_cp, order):
    from pydrake.math import BsplineBasis, KnotVectorType
    from pydrake.trajectories import BsplineTrajectory

    rng = np.random.default_rng(n_cp)
    tp = build_bspline_program(17, Q_LO, Q_HI, V_MAX, 0.2, BsplineCfg(n_cp, order))
    P = rng.normal(size=(n_cp, 6))
    s = sample_parameters(17)
    # an independently built clamped-uniform basis on [0, 1] and Drake's own evaluation
    ref = BsplineTrajectory(BsplineBasis(order, n_cp, KnotVectorType.kClampedUniform, 0.0, 1.0),
                            [p.reshape(6, 1) for p in P])
    q_ref = np.stack([ref.value(x).ravel() for x in s])
    np.testing.assert_allclose(tp.waypoints(P), q_ref, atol=1e-12)
    # the same in time (what the robot executes): waypoint t at t * dt
    traj = _time_trajectory(tp, P)
    np.testing.assert_allclose(tp.waypoints(P), np.stack([traj.value(k * 0.2).ravel() for k in range(17)]),
                               atol=1e-12)
    # clamped: q_0 = P_0 and q_T = P_{N-1}; partition of unity
    np.testing.assert_allclose(tp.B[0] @ P, P[0], atol=1e-14)
    np.testing.assert_allclose(tp.B[-1] @ P, P[-1], atol=1e-14)
    np.testing.assert_allclose(tp.B.sum(1), 1.0, atol=1e-14)
    assert np.all(tp.B >= -1e-15)
    np.testing.assert_allclose(basis_matrix(tp.trajopt.basis(), s), tp.B)


def _satisfied(tp, P, names):
    x = np.zeros(tp.prog.num_vars())
    x[tp.prog.FindDecisionVariableIndices(tp.flat_vars)] = np.asarray(P).reshape(-1)
    x[tp.prog.FindDecisionVariableIndex(tp.trajopt.duration())] = tp.duration_s
    return all(tp.prog.CheckSatisfied(b, x, tol=1e-9) for k, b in tp.bindings.items() if k.startswith(names))


def test_control_point_limits_imply_waypoint_and_path_limits():
    rng = np.random.default_rng(0)
    T1, dt = 33, 0.15
    tp = build_bspline_program(T1, Q_LO, Q_HI, V_MAX, dt, BsplineCfg(10))
    n_ok_v = n_bad_v = 0
    t_dense = np.linspace(0.0, tp.duration_s, 400)
    for trial in range(60):
        # joint limits: any P inside the box -> every waypoint and the whole path inside
        P = rng.uniform(Q_LO, Q_HI, size=(10, 6))
        assert _satisfied(tp, P, "joint_limits")
        traj = _time_trajectory(tp, P)
        dense = np.stack([traj.value(t).ravel() for t in t_dense])
        assert np.all(dense >= Q_LO - 1e-12) and np.all(dense <= Q_HI + 1e-12)
        # velocity limits: random walks of varying step; wherever the program's velocity
        # constraints hold, the waypoint steps and the dense path velocity hold too
        step = rng.uniform(0.05, 0.6) * V_MAX * tp.duration_s / 7
        Pv = np.cumsum(rng.uniform(-1, 1, size=(10, 6)) * step, axis=0)
        if _satisfied(tp, Pv, "velocity_limits"):
            n_ok_v += 1
            q = tp.waypoints(Pv)
            assert np.all(np.abs(np.diff(q, axis=0)) <= V_MAX * dt + 1e-12)
            d = _time_trajectory(tp, Pv).MakeDerivative()
            vel = np.stack([d.value(t).ravel() for t in t_dense])
            assert np.all(np.abs(vel) <= V_MAX + 1e-9)
        else:
            n_bad_v += 1
    assert n_ok_v >= 5 and n_bad_v >= 5  # both sides of the implication were exercised
    # a planted violation: one control point outside the box is rejected
    P = np.zeros((10, 6))
    P[4, 1] = Q_HI[1] + 0.01
    assert not _satisfied(tp, P, "joint_limits")


def test_waypoint_cost_gradient_is_the_chain_rule():
    """add_waypoint_cost: value at B @ P, gradient B^T dJ/dq (central differences)."""
    rng = np.random.default_rng(1)
    tp = build_bspline_program(9, Q_LO, Q_HI, V_MAX, 0.5, BsplineCfg(5))
    W = rng.normal(size=(9, 6))

    def vg(x):  # a non-quadratic cost over waypoints
        q = x.reshape(9, 6)
        return float(np.sum(np.sin(q) * W) + np.sum(q**4)), (np.cos(q) * W + 4 * q**3).reshape(-1)

    a = add_waypoint_cost(tp, vg, "toy")
    P = rng.normal(scale=0.5, size=(5, 6))
    v, g = a.evaluate(P.reshape(-1))
    assert v == pytest.approx(vg(tp.waypoints(P).reshape(-1))[0], rel=1e-14)
    h, fd = 1e-6, np.zeros(30)
    for i in range(30):
        e = np.zeros(30)
        e[i] = h
        fd[i] = (vg(tp.waypoints((P.reshape(-1) + e).reshape(5, 6)).reshape(-1))[0]
                 - vg(tp.waypoints((P.reshape(-1) - e).reshape(5, 6)).reshape(-1))[0]) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-7)
    assert "toy" in tp.bindings


def test_fit_control_points_keeps_q0_and_reproduces_a_line():
    tp = build_bspline_program(17, Q_LO, Q_HI, V_MAX, 0.2, BsplineCfg(8))
    s = sample_parameters(17)[:, None]
    q = 0.1 + s * np.array([0.3, 0.5, -0.4, 0.2, -0.1, 0.6])  # a line is in every spline space
    P = fit_control_points(tp.B, q, Q_LO, Q_HI)
    np.testing.assert_array_equal(P[0], q[0])
    np.testing.assert_allclose(tp.waypoints(P), q, atol=1e-12)


def test_bad_settings_are_rejected():
    with pytest.raises(BsplineSpecError, match="must be >= order"):
        BsplineCfg(n_control_points=3, order=4)
    with pytest.raises(BsplineSpecError, match="q_init must be"):
        build_bspline_program(9, Q_LO, Q_HI, V_MAX, 0.2, q_init=np.zeros((8, 6)))
    with pytest.raises(PlannerConfigError, match="B-spline parameterization runs with a Drake solver"):
        PlannerCfg(solver="adam", parameterization="bspline")
    with pytest.raises(PlannerConfigError, match="parameterization must be one of"):
        PlannerCfg(parameterization="chebyshev")


@pytest.fixture(scope="module")
def toy_ctx():
    return make_toy_context()


@pytest.mark.parametrize("method", ["joint", "sequential"])
def test_small_problem_solves_and_verifies(toy_ctx, method):
    """The toy task (its optimum q* is a line in joint space, inside the spline space):
    the B-spline plan verifies, matches the waypoint plan's objective and tracks the demo."""
    ctx, q_star, X_OG_true = toy_ctx
    starts = _starts(q_star, X_OG_true)
    # both solves run to convergence: at the default 50 majors the spline's objective was still
    # 0.0071 against the waypoints' 0.0019 (SnoptCfg: the default is tuned on the benchmark tasks)
    snopt = SnoptCfg(major_iterations_limit=100)
    cfg = PlannerCfg(method=method, n_starts=2, parameterization="bspline", bspline=BsplineCfg(6), snopt=snopt)
    res = plan(ctx, cfg, path_checker=floor_checker(ctx.piper), starts=starts)
    assert res.success, res.best.verification.failures
    assert res.best.status in (SolveStatus.CONVERGED, SolveStatus.LIMIT)
    assert res.best.note.startswith("bspline N=6")
    assert res.q.shape == q_star.shape
    assert res.metrics["avg_dist_diff_m"] < (0.06 if method == "sequential" else 0.01)
    # the waypoints are a spline of 6 control points: refitting reproduces them exactly
    B = build_bspline_program(len(q_star), ctx.piper.q_lower, ctx.piper.q_upper, None, ctx.dt, BsplineCfg(6)).B
    np.testing.assert_allclose(B @ np.linalg.lstsq(B, res.q, rcond=None)[0], res.q, atol=1e-9)
    if method == "joint":
        ref = plan(ctx, PlannerCfg(method=method, n_starts=2, snopt=snopt), path_checker=floor_checker(ctx.piper), starts=starts)
        assert res.best.objective == pytest.approx(ref.best.objective, abs=2e-3 * max(1.0, abs(ref.best.objective)))
        obj = ctx.objective("joint", ref_demo=res.best.demo)
        assert res.best.objective == pytest.approx(-obj.evaluate_numpy(res.q)["score"], rel=1e-9)


def test_jfto_plan_rejects_too_few_control_points(tmp_path, capsys):
    from jfto_drake.cli.main import main

    rc = main(["plan", "--task", "drill", "--parameterization", "bspline", "--control-points", "2",
               "--out", str(tmp_path / "o")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--control-points must be an integer >= 4, got 2" in err


def test_waypoint_constraints_compose_with_the_basis():
    """A constraint written over waypoints (program.add_vector_constraint, as the planner's
    builders do) is bound to the control points as g(B P), Jacobian J (B kron I)."""
    from jfto_drake.planning.bspline import _WaypointView
    from jfto_drake.planning.program import add_vector_constraint

    rng = np.random.default_rng(2)
    tp = build_bspline_program(9, Q_LO, Q_HI, V_MAX, 0.5, BsplineCfg(5))
    W = rng.normal(size=(3, 54))

    def g_q(x):  # 3 rows over the 54 waypoint variables
        return np.tanh(W @ x) + x[:3] ** 2, (1 - np.tanh(W @ x) ** 2)[:, None] * W + np.c_[np.diag(2 * x[:3]),
                                                                                             np.zeros((3, 51))]

    view = _WaypointView(tp)
    assert view.flat_vars.shape == (54,)
    a = add_vector_constraint(view, g_q, 3, -np.ones(3), np.ones(3), "toy_rows")
    assert a.n == 30 and "toy_rows" in tp.bindings and a in tp.constraints
    P = rng.normal(scale=0.3, size=(5, 6))
    g, J = a.evaluate(P.reshape(-1))
    np.testing.assert_allclose(g, g_q(tp.waypoints(P).reshape(-1))[0], rtol=1e-14)
    h, fd = 1e-6, np.zeros((3, 30))
    for i in range(30):
        e = np.zeros(30)
        e[i] = h
        fd[:, i] = (g_q(tp.waypoints((P.reshape(-1) + e).reshape(5, 6)).reshape(-1))[0]
                    - g_q(tp.waypoints((P.reshape(-1) - e).reshape(5, 6)).reshape(-1))[0]) / (2 * h)
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-8)
    # the binding evaluates through Drake over the control-point variables
    b = tp.bindings["toy_rows"]
    np.testing.assert_allclose(b.evaluator().Eval(P.reshape(-1)), g, rtol=1e-14)
