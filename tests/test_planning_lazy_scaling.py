"""SNOPT's variable scaling of the waypoint program and the lazily imposed constraints on q_0.

Closed forms for the scales, a badly scaled quadratic where the scaling must save SNOPT
evaluations, the violation check against hand-computed constraint values, and the lazy solve
on the toy task of ``test_planning_pipeline``: same optimum as the eager solve where the q_0
constraints do not bind, and a planted binding constraint that the lazy solve must still hold.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from jfto_drake.planning import planner as PL
from jfto_drake.planning.planner import (PlannerCfg, PlannerConfigError, build_start_program,
                                         bind_lazy_constraints, lazy_constraint_violations, solve_start,
                                         unbind_lazy_constraints)
from jfto_drake.planning.program import (_difference_matrix, _difference_matrix_sparse, add_cost,
                                         add_vector_constraint, build_trajectory_program)
from jfto_drake.planning.solvers import SnoptCfg, apply_variable_scaling, solve_program, variable_scales
from jfto_drake.planning.starts import Start

from test_planning_pipeline import make_toy_context

JS = (0.93, 1.01, 0.78, 1.29, 0.99, 1.96)


def _program(n_wp=5, n_j=6, fix_q0=None):
    return build_trajectory_program(n_wp, -np.ones(n_j), np.ones(n_j), v_max=None, dt=0.1,
                                    q_init=np.zeros((n_wp, n_j)), fix_q0=fix_q0)


def test_variable_scales_closed_form():
    S = variable_scales(_program(), 0.1, JS)
    np.testing.assert_allclose(S[0], 0.1 * np.array(JS))
    np.testing.assert_allclose(S[1:], np.tile(JS, (4, 1)))
    np.testing.assert_allclose(variable_scales(_program(), 0.1, None), np.r_[[np.full(6, 0.1)], np.ones((4, 6))])
    np.testing.assert_allclose(variable_scales(_program(), None, JS), np.tile(JS, (5, 1)))
    # where it does not apply: one waypoint, q_0 pinned, both off
    assert variable_scales(_program(n_wp=1), 0.1, JS) is None
    assert variable_scales(_program(fix_q0=np.zeros(6)), 0.1, JS) is None
    assert variable_scales(_program(), None, None) is None
    # another number of joints keeps 1 per joint, q_0's factor stays
    np.testing.assert_allclose(variable_scales(_program(n_j=3), 0.1, JS), np.r_[[np.full(3, 0.1)], np.ones((4, 3))])


def test_apply_variable_scaling_sets_drakes_scaling():
    tp = _program()
    S = apply_variable_scaling(tp, 0.1, JS)
    got = tp.prog.GetVariableScaling()
    idx = tp.prog.FindDecisionVariableIndices(tp.flat_vars)
    assert sorted(got) == sorted(idx)
    np.testing.assert_allclose([got[i] for i in idx], S.reshape(-1))


def _stiff_q0_quadratic(n_wp=8, n_j=6, k0=1e4, seed=0):
    """sum_t k_t |q_t - c_t|^2 with k_0 = k0 and k_t = 1 otherwise, plus a coupling of q_0 to
    every waypoint (as the grasp couples them): optimum c (the coupling vanishes there)."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-0.5, 0.5, size=(n_wp, n_j))
    k = np.ones((n_wp, 1))
    k[0] = k0

    def f(x):
        d = x.reshape(n_wp, n_j) - c
        e = d[1:] - d[:1]                        # every waypoint relative to q_0
        v = float((k * d * d).sum() + 0.5 * (e * e).sum())
        g = 2 * k * d
        g[1:] += e
        g[0] -= e.sum(0)
        return v, g.reshape(-1)

    tp = build_trajectory_program(n_wp, -np.ones(n_j), np.ones(n_j), v_max=None, dt=0.1, q_init=np.zeros((n_wp, n_j)))
    add_cost(tp, f, "stiff_q0")
    return tp, c


def test_q0_scaling_saves_snopt_evaluations_on_a_stiff_q0():
    cfg = SnoptCfg(major_optimality_tolerance=1e-8, major_iterations_limit=500, continue_if_improving=None)
    tp, c = _stiff_q0_quadratic()
    plain = solve_program(tp, cfg)
    tp, c = _stiff_q0_quadratic()
    apply_variable_scaling(tp, 0.01, None)  # 1 / sqrt(k0)
    scaled = solve_program(tp, cfg)
    for r in (plain, scaled):
        np.testing.assert_allclose(r.q, c, atol=1e-4)

    def evals_to(r, tol=1e-6):  # first evaluation within tol of the optimum (0)
        return next(i for i, (_, v) in enumerate(r.history) if v <= tol) + 1

    assert evals_to(scaled) < evals_to(plain), (evals_to(scaled), evals_to(plain))


def test_planner_cfg_rejects_bad_scales():
    with pytest.raises(PlannerConfigError, match="q0_scale"):
        PlannerCfg(q0_scale=0.0)
    with pytest.raises(PlannerConfigError, match="joint_scales"):
        PlannerCfg(joint_scales=(1.0, -1.0))


def test_lazy_constraint_violations_closed_form():
    tp = _program()
    # grasp_feasibility: q_0[0] >= 0.5 (over q_0 only); grasp_on_object: q_0[1] <= 0.2;
    # an unrelated constraint over all variables that is violated but not a q_0 constraint
    add_vector_constraint(tp, lambda x: (x[:1].copy(), np.eye(6)[:1]), 1, [0.5], [np.inf], "grasp_feasibility", n_vars=6)
    add_vector_constraint(tp, lambda x: (x[1:2].copy(), np.eye(6)[1:2]), 1, [-np.inf], [0.2], "grasp_on_object", n_vars=6)
    add_vector_constraint(tp, lambda x: (x[-1:].copy(), np.eye(30)[-1:]), 1, [5.0], [np.inf], "scene_clearance")
    q = np.zeros((5, 6))
    q[0, 0] = 0.5
    assert lazy_constraint_violations(tp, q, 1e-6) == []
    q[0, 0] = 0.5 - 2e-6
    assert lazy_constraint_violations(tp, q, 1e-6) == ["grasp_feasibility"]
    q[0, 0], q[0, 1] = 0.6, 0.2 + 1e-3
    assert lazy_constraint_violations(tp, q, 1e-6) == ["grasp_on_object"]
    assert lazy_constraint_violations(tp, q, 2e-3) == []
    q[0, 0] = 0.4  # both broken; skip and only choose which are evaluated
    assert lazy_constraint_violations(tp, q, 1e-6) == ["grasp_feasibility", "grasp_on_object"]
    assert lazy_constraint_violations(tp, q, 1e-6, skip=("grasp_feasibility",)) == ["grasp_on_object"]
    assert lazy_constraint_violations(tp, q, 1e-6, only=("grasp_feasibility",)) == ["grasp_feasibility"]
    assert lazy_constraint_violations(tp, q, 1e-6, skip=("grasp_feasibility",), only=("grasp_feasibility",)) == []


def test_lazy_constraint_violations_counts_a_failing_constraint():
    tp = _program()

    def boom(x):
        raise RuntimeError("planted")

    add_vector_constraint(tp, boom, 1, [0.0], [np.inf], "grasp_clearance", n_vars=6)
    assert lazy_constraint_violations(tp, np.zeros((5, 6)), 1e-6) == ["grasp_clearance"]


@pytest.fixture(scope="module")
def toy():
    ctx, q_star, X_OG_true = make_toy_context()
    start = Start(q=q_star + 0.02, X_OG=X_OG_true, demo=0, grasp_index=0, reached=np.ones(len(q_star), bool))
    return ctx, start


def test_lazy_solve_matches_the_eager_solve_where_the_q0_constraints_hold(toy):
    ctx, start = toy
    cfg = PlannerCfg(n_starts=1)
    lazy = solve_start(ctx, cfg, start, 0)
    eager = solve_start(ctx, replace(cfg, lazy_constraints=False), start, 0)
    assert "held unimposed" in lazy.solver_status, lazy.solver_status
    # the lazy candidate satisfies the eager program's constraints on q_0 (there are some)
    tp = build_start_program(ctx, cfg, start, ctx.objective("joint", ref_demo=0), start.q, lazy=False)
    assert any(a.name in PL.LAZY_CONSTRAINTS for a in tp.constraints)
    assert lazy_constraint_violations(tp, lazy.q, 1e-6) == []
    assert lazy.objective == pytest.approx(eager.objective, abs=1e-3 * max(1.0, abs(eager.objective)))
    np.testing.assert_allclose(lazy.q, eager.q, atol=5e-3)


def test_lazy_solve_imposes_a_binding_q0_constraint(toy, monkeypatch):
    ctx, start = toy
    # planted: joint 2 of q_0 at least its start's value less 0.01 rad; the start holds it, the free
    # optimum (near the demonstration's q_0, 0.02 rad below the start) does not
    bound = float(start.q[0, 1]) - 0.01

    def planted(tp, ctx_, obj, constraints=()):
        add_vector_constraint(tp, lambda x: (x[1:2].copy(), np.eye(6)[1:2]), 1, [bound], [np.inf],
                              "grasp_feasibility", n_vars=6)

    monkeypatch.setattr(PL, "add_q0_constraints", planted)
    cfg = PlannerCfg(n_starts=1)
    free = solve_start(ctx, replace(cfg, lazy_constraints=True), start, 0)
    assert "grasp_feasibility violated" in free.solver_status, free.solver_status
    assert free.q[0, 1] >= bound - 1e-6
    eager = solve_start(ctx, replace(cfg, lazy_constraints=False), start, 0)
    assert eager.q[0, 1] >= bound - 1e-6
    assert free.objective == pytest.approx(eager.objective, abs=1e-3 * max(1.0, abs(eager.objective)))
    # both solves count: the history runs on past the first solve's last entry
    assert free.evaluations > 0 and len(free.history) == free.evaluations
    t = [h[0] for h in free.history]
    assert all(b >= a for a, b in zip(t, t[1:]))


def test_lazy_is_snopt_only(toy):
    ctx, start = toy
    c = solve_start(ctx, PlannerCfg(n_starts=1, solver="ipopt"), start, 0)
    assert "unimposed" not in c.solver_status and "violated" not in c.solver_status


class _StubGraspGeometry:
    """Smooth grasp tests that always hold (one row, value 0 in [-1, 1])."""

    def bounds(self):
        return np.array([-1.0]), np.array([1.0])

    def values(self, X_OG):
        return X_OG[:, :1, 3] * 0.0, None


def test_lazy_is_off_in_a_solve_that_holds_the_smooth_grasp_tests(toy, monkeypatch):
    ctx, start = toy
    monkeypatch.setattr(PL, "_grasp_geometry", lambda ctx_, cfg_: None if cfg_.grasp_geometry == "never"
                        else _StubGraspGeometry())
    c = solve_start(ctx, PlannerCfg(n_starts=1, grasp_geometry="always"), start, 0)
    assert "unimposed" not in c.solver_status and "violated" not in c.solver_status, c.solver_status
    c = solve_start(ctx, PlannerCfg(n_starts=1, grasp_geometry="never"), start, 0)
    assert "unimposed" in c.solver_status or "violated" in c.solver_status, c.solver_status


def test_scaling_is_off_where_the_smooth_grasp_tests_are_held(toy, monkeypatch):
    ctx, start = toy
    obj = ctx.objective("joint", ref_demo=0)
    tp = build_start_program(ctx, PlannerCfg(grasp_geometry="never"), start, obj, start.q)
    assert len(tp.prog.GetVariableScaling()) == tp.flat_vars.size
    assert len(build_start_program(ctx, PlannerCfg(grasp_geometry="never", solver="ipopt"), start, obj,
                                   start.q).prog.GetVariableScaling()) == 0
    monkeypatch.setattr(PL, "_grasp_geometry", lambda ctx_, cfg_: None if cfg_.grasp_geometry == "never"
                        else _StubGraspGeometry())
    tp = build_start_program(ctx, PlannerCfg(grasp_geometry="always"), start, obj, start.q)
    assert len(tp.prog.GetVariableScaling()) == 0


def test_lazy_violations_read_the_velocity_rows_closed_form():
    # v_max dt = 0.1 rad per step on every joint
    tp = build_trajectory_program(3, -np.ones(6), np.ones(6), v_max=np.full(6, 1.0), dt=0.1, q_init=np.zeros((3, 6)))
    q = np.zeros((3, 6))
    q[1, 2] = 0.1
    assert lazy_constraint_violations(tp, q, 1e-6) == []
    q[2, 2] = 0.1 - 0.1 - 2e-6  # step 1 -> 2 of joint 3: -0.100002
    assert lazy_constraint_violations(tp, q, 1e-6) == ["velocity_limits"]
    assert lazy_constraint_violations(tp, q, 1e-5) == []


def test_lazy_solve_imposes_binding_velocity_limits(toy, monkeypatch):
    ctx, start = toy
    orig = PL._limits

    def slow(ctx_, cfg_):  # 0.09 rad/s: 0.045 rad per step, below the demonstration's 0.05 on joint 5
        lo, hi, v, a = orig(ctx_, cfg_)
        return lo, hi, np.full_like(v, 0.09), a

    monkeypatch.setattr(PL, "_limits", slow)
    still = replace(start, q=np.repeat(start.q[:1], len(start.q), axis=0))  # at rest: holds every limit
    c = solve_start(ctx, PlannerCfg(n_starts=1), still, 0)
    assert "velocity_limits" in c.solver_status and "violated" in c.solver_status, c.solver_status
    assert np.abs(np.diff(c.q, axis=0)).max() <= 0.09 * ctx.dt + 1e-6


def test_a_start_that_breaks_only_the_velocity_rows_keeps_them_and_the_rest_lazy(toy, monkeypatch):
    """The velocity rows the start breaks are imposed from the first step (the solution holds them
    without a second solve); the nonlinear q_0 constraints stay unbound in that solve (planted: one
    that counts its evaluations is called only by the checks of the start and of the solution)."""
    ctx, start = toy
    orig = PL._limits

    def slow(ctx_, cfg_):  # 0.05 rad/s: 0.025 rad per step, the start (the demonstration's pace) breaks it
        lo, hi, v, a = orig(ctx_, cfg_)
        return lo, hi, np.full_like(v, 0.05), a

    monkeypatch.setattr(PL, "_limits", slow)
    calls = []

    def counted(tp, ctx_, obj, constraints=()):
        def f(x):
            calls.append(np.array(x, float))
            return np.array([1.0]), np.zeros((1, 6))

        add_vector_constraint(tp, f, 1, [0.0], [np.inf], "grasp_feasibility", n_vars=6)

    monkeypatch.setattr(PL, "add_q0_constraints", counted)
    c = solve_start(ctx, PlannerCfg(n_starts=1), start, 0)
    assert ("held unimposed (the start broke velocity_limits; velocity_limits imposed from "
            "the first step)") in c.note, c.note
    assert np.abs(np.diff(c.q, axis=0)).max() <= 0.05 * ctx.dt + 1e-6
    # never inside the solve: the solution's check, then (LAZY_DESPITE_START, for the status only,
    # after the timing) the start's
    assert len(calls) == 2
    np.testing.assert_array_equal(calls[0], c.q[0])
    np.testing.assert_array_equal(calls[1], start.q[0])
    # the check of the start counts: the first history entry comes after it
    assert c.history[0][0] > 0 and c.solve_s >= c.history[-1][0]


def test_difference_matrices_closed_form():
    # 4 waypoints, 2 joints: rows (t, joint), columns (waypoint, joint) row-major
    D1 = _difference_matrix(4, 2, 1)
    want = np.zeros((6, 8))
    for t in range(3):
        for j in range(2):
            want[2 * t + j, 2 * t + j], want[2 * t + j, 2 * (t + 1) + j] = -1.0, 1.0
    np.testing.assert_array_equal(D1, want)
    q = np.arange(8.0) ** 2
    np.testing.assert_array_equal(_difference_matrix(4, 2, 2) @ q,
                                  np.diff(q.reshape(4, 2), n=2, axis=0).reshape(-1))
    S = _difference_matrix_sparse(4, 2, 1)
    assert S is _difference_matrix_sparse(4, 2, 1) and S.nnz == 12  # built once per shape
    # the program's velocity rows are these, with bounds v_max dt
    tp = build_trajectory_program(4, -np.ones(2), np.ones(2), v_max=np.array([1.0, 2.0]), dt=0.1)
    e = tp.bindings["velocity_limits"].evaluator()
    np.testing.assert_array_equal(e.GetDenseA(), want)
    np.testing.assert_allclose(e.upper_bound(), np.tile([0.1, 0.2], 3))


def _lazy_program(ctx, start, cfg=None):
    cfg = cfg or PlannerCfg(n_starts=1)
    return build_start_program(ctx, cfg, start, ctx.objective("joint", ref_demo=0), start.q, lazy=False)


def test_unbinding_the_lazy_constraints_leaves_the_free_program(toy):
    ctx, start = toy
    cfg = PlannerCfg(n_starts=1)
    tp = _lazy_program(ctx, start, cfg)
    lazy_names = [n for n in tp.bindings if n in PL.LAZY_CONSTRAINTS]
    assert "velocity_limits" in lazy_names and len(lazy_names) >= 2
    n_all = len(tp.prog.GetAllConstraints())
    unbound = unbind_lazy_constraints(tp)
    assert [b.evaluator().get_description() for b in unbound] == lazy_names
    assert len(tp.prog.GetAllConstraints()) == n_all - len(lazy_names)
    assert not any(b.evaluator().get_description() in PL.LAZY_CONSTRAINTS for b in tp.prog.GetAllConstraints())
    # what is left solves as the program built without them: same evaluations, same optimum
    free = build_start_program(ctx, cfg, start, ctx.objective("joint", ref_demo=0), start.q, lazy=True)
    assert len(free.prog.GetAllConstraints()) == len(tp.prog.GetAllConstraints())
    r_free, r_unbound = solve_program(free, cfg.solver_cfg()), solve_program(tp, cfg.solver_cfg())
    assert r_unbound.evaluations == r_free.evaluations
    np.testing.assert_allclose(r_unbound.q, r_free.q, atol=1e-9)
    # the check still reads them, and binding them again restores the program, in its order
    assert lazy_constraint_violations(tp, r_unbound.q, 1e-6) == []
    bind_lazy_constraints(tp, unbound)
    assert _constraint_names(tp) == _constraint_names(_lazy_program(ctx, start, cfg))
    assert unbind_lazy_constraints(tp) and len(tp.prog.GetAllConstraints()) == n_all - len(lazy_names)


def _constraint_names(tp):
    return [b.evaluator().get_description() for b in tp.prog.GetAllConstraints()]


def test_binding_again_restores_the_order_and_the_solve(toy, monkeypatch):
    """A constraint added after the lazy ones (the scene clearance) stays behind them when they are
    bound again, and the restored program solves exactly as the one built with every constraint."""
    ctx, start = toy

    def clearance(tp, ctx_, obj):
        n = tp.flat_vars.shape[0]
        add_vector_constraint(tp, lambda x: (np.array([x[-1] + 10.0]), np.eye(n)[-1:]), 1, [0.0], [np.inf],
                              "scene_clearance")

    monkeypatch.setattr(PL, "_add_clearance_constraint", clearance)
    cfg = PlannerCfg(n_starts=1)
    tp, built = _lazy_program(ctx, start, cfg), _lazy_program(ctx, start, cfg)
    names = _constraint_names(built)
    assert "scene_clearance" in names and names.index("scene_clearance") > names.index("grasp_on_object")
    bind_lazy_constraints(tp, unbind_lazy_constraints(tp))
    assert _constraint_names(tp) == names
    r, r_built = solve_program(tp, cfg.solver_cfg()), solve_program(built, cfg.solver_cfg())
    assert r.evaluations == r_built.evaluations
    np.testing.assert_array_equal(r.q, r_built.q)


def test_a_fallback_solve_counts_each_error_once(toy, monkeypatch):
    ctx, start = toy
    bound = float(start.q[0, 1]) - 0.01  # binding at the free optimum (test above): forces the second solve
    calls = {"n": 0}

    def planted(tp, ctx_, obj, constraints=()):
        add_vector_constraint(tp, lambda x: (x[1:2].copy(), np.eye(6)[1:2]), 1, [bound], [np.inf],
                              "grasp_feasibility", n_vars=6)

    def flaky_clearance(tp, ctx_, obj):  # a constraint of both solves that fails once, in the first
        n = tp.flat_vars.shape[0]

        def f(x):
            calls["n"] += 1
            if calls["n"] == 3:
                raise RuntimeError("planted")
            return np.array([1.0]), np.zeros((1, n))

        add_vector_constraint(tp, f, 1, [0.0], [np.inf], "scene_clearance")

    monkeypatch.setattr(PL, "add_q0_constraints", planted)
    monkeypatch.setattr(PL, "_add_clearance_constraint", flaky_clearance)
    c = solve_start(ctx, PlannerCfg(n_starts=1), start, 0)
    assert "grasp_feasibility violated" in c.solver_status, c.solver_status
    assert calls["n"] > 3
    assert [e.message for e in c.cost_errors] == ["RuntimeError: planted"]


@pytest.mark.parametrize("name, free_first", [("grasp_feasibility", True), ("grasp_clearance", False)])
def test_a_start_may_break_grasp_feasibility_and_still_be_solved_free_first(toy, monkeypatch, name, free_first):
    """A q_0 row that the start breaks (0.01 rad above a ceiling) and the free optimum holds (0.02 rad
    below the start): named grasp_feasibility (``LAZY_DESPITE_START``) the start is solved without it
    first and the solution checked; under any other lazy name, with every constraint from the start."""
    ctx, start = toy
    ceiling = float(start.q[0, 1]) - 0.01

    def planted(tp, ctx_, obj, constraints=()):
        add_vector_constraint(tp, lambda x: (x[1:2].copy(), np.eye(6)[1:2]), 1, [-np.inf], [ceiling], name, n_vars=6)

    monkeypatch.setattr(PL, "add_q0_constraints", planted)
    assert name in PL.LAZY_CONSTRAINTS and (name in PL.LAZY_DESPITE_START) == free_first
    c = solve_start(ctx, PlannerCfg(n_starts=1), start, 0)
    if free_first:
        assert f"held unimposed (the start broke {name})" in c.note, c.note
    else:
        assert f"the start breaks {name}: solved with every constraint" in c.solver_status, c.solver_status
    assert c.q[0, 1] <= ceiling + 1e-6
    eager = solve_start(ctx, PlannerCfg(n_starts=1, lazy_constraints=False), start, 0)
    assert c.objective == pytest.approx(eager.objective, abs=1e-3 * max(1.0, abs(eager.objective)))


def test_the_scaled_programs_step_limit_and_qp_solver(toy, monkeypatch):
    """``PlannerCfg.scaled_major_step_limit`` (and ``scaled_qp_solver``) reach SNOPT where the variable scaling applies, unless
    SNOPT's settings name a limit (the multimodality study's 0.05), and nowhere else: no scaling, another
    solver, the smooth grasp tests held, or None."""
    ctx, start = toy
    f = PL._start_solver_cfg
    assert f(ctx, PlannerCfg()).major_step_limit == PlannerCfg().scaled_major_step_limit == 0.003
    assert f(ctx, PlannerCfg(scaled_major_step_limit=0.01)).major_step_limit == 0.01
    assert f(ctx, PlannerCfg(snopt=SnoptCfg(major_step_limit=0.05))).major_step_limit == 0.05
    assert f(ctx, PlannerCfg(scaled_major_step_limit=None)).major_step_limit is None
    assert f(ctx, PlannerCfg(q0_scale=None, joint_scales=None)).major_step_limit is None
    assert f(ctx, PlannerCfg()).qp_solver == PlannerCfg().scaled_qp_solver == "auto"
    assert f(ctx, PlannerCfg(snopt=SnoptCfg(qp_solver="cholesky"))).qp_solver == "cholesky"
    assert f(ctx, PlannerCfg(scaled_qp_solver=None)).qp_solver is None
    assert f(ctx, PlannerCfg(q0_scale=None, joint_scales=None)).qp_solver is None
    with pytest.raises(PlannerConfigError, match="scaled_qp_solver"):
        PlannerCfg(scaled_qp_solver="qn")
    with pytest.raises(PlannerConfigError, match="scaled_major_step_limit"):
        PlannerCfg(scaled_major_step_limit=0.0)
    assert f(ctx, PlannerCfg(solver="ipopt")) == PlannerCfg().ipopt  # IPOPT's settings, untouched
    from pydrake.solvers import SnoptSolver  # and it reaches SNOPT's options

    assert f(ctx, PlannerCfg()).options().options[SnoptSolver.id().name()]["Major step limit"] == 0.003
    monkeypatch.setattr(PL, "_grasp_geometry", lambda ctx_, cfg_: None if cfg_.grasp_geometry == "never"
                        else _StubGraspGeometry())
    assert f(ctx, PlannerCfg(grasp_geometry="always")).major_step_limit is None
    assert f(ctx, PlannerCfg(grasp_geometry="always")).qp_solver is None
