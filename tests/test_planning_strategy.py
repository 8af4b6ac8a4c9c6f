"""The solve path's program strategy: what each program imposes, checked on built programs and
solves of the toy task of ``test_planning_pipeline`` (closed-form optimum, no trained models)."""
from __future__ import annotations

import numpy as np
import torch

from jfto_drake.planning.planner import PlannerCfg, PlannerConfigError, ProgramStrategy, q0_constraints, solve_start, waypoint_strategy
from jfto_drake.planning.program import _difference_matrix, _difference_matrix_sparse, build_trajectory_program
from jfto_drake.planning.solvers import SnoptCfg, SolveStatus, solve_program
from jfto_drake.planning.starts import Start
from jfto_drake.planning.terms import Q0Constraint

import pytest

from test_planning_pipeline import make_toy_context


@pytest.fixture(scope="module")
def toy():
    ctx, q_star, X_OG_true = make_toy_context()
    start = Start(q=q_star + 0.02, X_OG=X_OG_true, demo=0, grasp_index=0, reached=np.ones(len(q_star), bool))
    return ctx, q_star, start


class JointFloor(Q0Constraint):
    """q_0[j] >= bound: a planted constraint on the grasp configuration with a closed-form effect."""

    name = "planted_floor"

    def __init__(self, j: int, bound: float):
        self.j, self.lo, self.hi = j, np.array([bound]), np.array([np.inf])

    def torch(self, X_OG, q0):
        return q0[:, self.j:self.j + 1]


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


def test_waypoint_strategy_imposes_every_constraint_from_the_first_step(toy):
    ctx, _, start = toy
    cfg = PlannerCfg(n_starts=1)
    obj = ctx.objective("joint", ref_demo=0)
    s = waypoint_strategy(ctx, cfg, start, obj)
    assert s.limits and s.collision and s.fix_q0 is None and s.n_waypoints == len(start.q)
    assert [c.name for c in s.q0_constraints] == [c.name for c in q0_constraints(ctx, obj, cfg, start.q[0])]
    assert isinstance(s.solver, SnoptCfg)
    tp = s.build(ctx, cfg, start.q)
    assert "velocity_limits" in tp.bindings
    names = {a.name for a in tp.constraints}
    assert {c.name for c in s.q0_constraints} <= names


def test_q0_is_scaled_for_snopt_only(toy):
    """SNOPT works on q_0 / q0_scale (Drake's variable scaling, set on q_0's six variables only);
    IPOPT's program and a configuration with ``q0_scale=None`` are unscaled; a bad scale is refused."""
    ctx, _, start = toy
    obj = ctx.objective("joint", ref_demo=0)
    s = waypoint_strategy(ctx, PlannerCfg(n_starts=1), start, obj)
    assert s.q0_scale == PlannerCfg().q0_scale == 0.1
    tp = s.build(ctx, PlannerCfg(n_starts=1), start.q)
    scaling = tp.prog.GetVariableScaling()
    q0_idx = {int(tp.prog.FindDecisionVariableIndex(v)) for v in tp.q_vars[0]}
    assert set(scaling) == q0_idx and all(v == 0.1 for v in scaling.values())
    assert waypoint_strategy(ctx, PlannerCfg(n_starts=1, solver="ipopt"), start, obj).q0_scale is None
    assert waypoint_strategy(ctx, PlannerCfg(n_starts=1, q0_scale=None), start, obj).build(
        ctx, PlannerCfg(n_starts=1), start.q).prog.GetVariableScaling() == {}
    with pytest.raises(PlannerConfigError, match="q0_scale"):
        PlannerCfg(q0_scale=0.0)


def test_a_binding_q0_constraint_holds_and_moves_the_optimum(toy):
    """Joint 2 of q_0 at least 0.05 rad above the optimum's: the free solve ends below the floor (at
    the toy's optimum), the constrained one on it, and both verify their own programs."""
    ctx, q_star, start = toy
    cfg = PlannerCfg(n_starts=1)
    obj = ctx.objective("joint", ref_demo=0)
    bound = float(q_star[0, 1]) + 0.05
    free = ProgramStrategy("jfto_joint", obj, len(start.q), None, True, (), False, SnoptCfg())
    held = ProgramStrategy("jfto_joint", obj, len(start.q), None, True, (JointFloor(1, bound),), False, SnoptCfg())
    rf = solve_program(free.build(ctx, cfg, start.q), free.solver)
    rh = solve_program(held.build(ctx, cfg, start.q), held.solver)
    assert rf.q[0, 1] < bound - 0.02
    assert rh.q[0, 1] >= bound - 1e-6
    assert rh.objective >= rf.objective - 1e-9          # a constraint cannot lower the minimum
    assert rh.status in (SolveStatus.CONVERGED, SolveStatus.LIMIT, SolveStatus.STALLED)


def test_solve_start_reports_a_structured_status(toy):
    ctx, q_star, start = toy
    c = solve_start(ctx, PlannerCfg(n_starts=1), start, 0)
    assert isinstance(c.status, SolveStatus) and c.note.startswith("snopt info")
    assert c.solver_status.startswith(c.status.value)
    assert c.evaluations > 0 and len(c.history) == c.evaluations
    np.testing.assert_allclose(c.q, q_star, atol=0.05)
