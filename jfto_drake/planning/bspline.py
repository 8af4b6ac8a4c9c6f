"""The B-spline variant of the trajectory program (``PlannerCfg(parameterization="bspline")``).

Decision variables are the ``N`` control points ``P`` (N, 6) rad of a clamped uniform
B-spline of order ``k`` (cubic: k = 4) over the path parameter ``s`` in [0, 1], built
with Drake's :class:`~pydrake.planning.KinematicTrajectoryOptimization` (its duration
is pinned to the plan's duration ``d = T dt``, so every constraint stays linear). The
waypoints the rest of the planner sees are the spline at the waypoint times,
``s_t = t / T`` (t = 0..T, the demonstration's phase grid):

    q = B @ P,   B[t, i] = b_i(s_t)   (T+1, N)

so the one JFTO objective (``objective.JftoObjective.flat_cost``, the same definition
as for waypoints) is evaluated at ``q`` and its gradient comes back by one matrix
product, ``dJ/dP = B^T dJ/dq``. The spline is clamped, so ``q_0 = P_0`` and the grasp
terms (which read ``q_0``) see the first control point directly.

Constraints (sufficient by the convex hull property: each spline value is a convex
combination of control points, each velocity value one of derivative control points):

- ``joint_limits``: ``q_lower <= P_i <= q_upper`` (Drake's ``AddPositionBounds``) ->
  the whole spline, so every waypoint, is within the limits;
- ``velocity_limits``: Drake's ``AddVelocityBounds``, i.e. on the derivative control
  points ``(k-1) (P_{i+1} - P_i) / ((t_{i+k} - t_{i+1}) d)`` -> ``|dq/dt| <= v_max`` for all
  t, so also ``|q_{t+1} - q_t| <= v_max dt`` between waypoints (mean value theorem);
- ``acceleration_limits`` (optional, ``a_max``): Drake's ``AddAccelerationBounds``;
- the planner's own constraint builders (``planner._add_*_constraint``): the grasp ones on
  ``q_0 = P_0``, the per-waypoint scene clearance on ``q = B P`` (composed with ``B``: value
  ``g(B P)``, Jacobian ``J (B kron I)``); Drake's self-collision constraint is not supported.

Fewer variables (6N instead of 6(T+1)) make SNOPT's own work per iteration smaller
(``docs/decisions.md``); the price is a smaller space of trajectories.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .program import TrajectoryProgram

from jfto_drake.errors import JftoError


class BsplineSpecError(JftoError, ValueError):
    """An impossible B-spline setting (too few control points, unsupported constraint)."""


@dataclass
class BsplineCfg:
    """The B-spline parameterisation.

    n_control_points: N, number of control points per joint (>= order; 10 by default:
        60 variables instead of 198 at T = 32).
    order: spline order k (degree k - 1; 4 = cubic, C2).
    """

    n_control_points: int = 10
    order: int = 4

    def __post_init__(self) -> None:
        if int(self.order) < 2:
            raise BsplineSpecError(f"BsplineCfg.order must be >= 2 (2 = piecewise linear), got {self.order}")
        if int(self.n_control_points) < int(self.order):
            raise BsplineSpecError(f"BsplineCfg.n_control_points ({self.n_control_points}) must be >= order "
                                   f"({self.order}); raise --control-points")


def sample_parameters(n_waypoints: int) -> np.ndarray:
    """(T+1,) path parameters ``s_t = t / T`` of the waypoints (uniform in time)."""
    if n_waypoints < 2:
        raise BsplineSpecError(f"a B-spline trajectory needs >= 2 waypoints, got {n_waypoints}")
    return np.linspace(0.0, 1.0, int(n_waypoints))


def basis_matrix(basis, s: np.ndarray) -> np.ndarray:
    """``B`` (len(s), N) with ``B[t, i] = b_i(s_t)`` for a Drake ``BsplineBasis``.

    Rows sum to one and are non-negative (partition of unity), so ``B @ P`` is a convex
    combination of control points.
    """
    s = np.asarray(s, float).reshape(-1)
    n = basis.num_basis_functions()
    B = np.zeros((len(s), n))
    for t, st in enumerate(s):
        for i in basis.ComputeActiveBasisFunctionIndices(float(st)):
            B[t, i] = basis.EvaluateBasisFunctionI(i, float(st))
    return B


@dataclass
class BsplineProgram(TrajectoryProgram):
    """A :class:`TrajectoryProgram` whose ``q_vars`` (N, 6) are control points.

    ``trajopt`` (the Drake ``KinematicTrajectoryOptimization`` that owns ``prog``; kept
    alive here), ``B`` (T+1, N) basis at the waypoint parameters, ``duration_s``.
    ``waypoints(P)`` maps control points to the (T+1, 6) waypoints.
    """

    trajopt: Any = None
    B: np.ndarray | None = None
    duration_s: float = 0.0
    extra: dict = field(default_factory=dict)

    def waypoints(self, P: np.ndarray) -> np.ndarray:
        return self.B @ np.asarray(P, float)


def fit_control_points(B: np.ndarray, q: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray) -> np.ndarray:
    """Least-squares control points (N, 6) for waypoints ``q`` (T+1, 6), ``P_0 = q_0``
    exactly (clamped spline), clipped into the joint limits."""
    q = np.asarray(q, float)
    P = np.zeros((B.shape[1], q.shape[1]))
    P[0] = q[0]
    rest, *_ = np.linalg.lstsq(B[:, 1:], q - B[:, :1] * q[0], rcond=None)
    P[1:] = rest
    return np.clip(P, q_lower, q_upper)


def build_bspline_program(n_waypoints: int, q_lower: np.ndarray, q_upper: np.ndarray, v_max: np.ndarray | None,
                          dt: float, cfg: BsplineCfg = BsplineCfg(), a_max: np.ndarray | None = None,
                          q_init: np.ndarray | None = None, fix_q0: np.ndarray | None = None) -> BsplineProgram:
    """The B-spline program over control points (see the module docstring).

    Args:
        n_waypoints: T + 1 (>= 2), the number of samples the objective sees.
        q_lower, q_upper: (6,) rad; v_max: (6,) rad/s or None; a_max: (6,) rad/s^2 or None.
        dt: s between waypoints (duration = T dt).
        q_init: (T+1, 6) waypoint guess, fitted by least squares (``fit_control_points``).
        fix_q0: (6,) to pin ``q_0 = P_0`` (the sequential baseline's second stage).
    """
    from pydrake.planning import KinematicTrajectoryOptimization

    q_lower = np.asarray(q_lower, float).reshape(-1)
    q_upper = np.asarray(q_upper, float).reshape(-1)
    n_j = len(q_lower)
    if q_upper.shape != (n_j,) or np.any(q_upper < q_lower):
        raise BsplineSpecError("q_upper must have the shape of q_lower and be >= it elementwise")
    if not (dt > 0 and np.isfinite(dt)):
        raise BsplineSpecError(f"dt must be a positive number of seconds, got {dt}")
    s = sample_parameters(n_waypoints)
    duration = float(dt) * (n_waypoints - 1)
    N, k = int(cfg.n_control_points), int(cfg.order)
    trajopt = KinematicTrajectoryOptimization(n_j, N, spline_order=k, duration=duration)
    prog = trajopt.get_mutable_prog()
    P_vars = trajopt.control_points().T                    # (N, n_j): row i is P_i
    tp = BsplineProgram(prog=prog, q_vars=P_vars, dt=float(dt), trajopt=trajopt,
                        B=basis_matrix(trajopt.basis(), s), duration_s=duration)
    b = trajopt.AddDurationConstraint(duration, duration)
    b.evaluator().set_description("fixed_duration")
    tp.bindings["fixed_duration"] = b
    for name, add, lim in (("joint_limits", trajopt.AddPositionBounds, (q_lower, q_upper)),
                           ("velocity_limits", trajopt.AddVelocityBounds, None if v_max is None else v_max),
                           ("acceleration_limits", trajopt.AddAccelerationBounds, a_max)):
        if lim is None:
            continue
        if not isinstance(lim, tuple):
            lim = np.asarray(lim, float).reshape(-1)
            if lim.shape != (n_j,) or np.any(lim <= 0):
                raise BsplineSpecError(f"{name}: expected ({n_j},) positive limits, got {lim}")
            lim = (-lim, lim)
        for j, bj in enumerate(add(*lim)):
            bj.evaluator().set_description(f"{name}_{j}")
            tp.bindings[f"{name}_{j}"] = bj
    if fix_q0 is not None:
        fix_q0 = np.asarray(fix_q0, float).reshape(-1)
        c = prog.AddBoundingBoxConstraint(fix_q0, fix_q0, P_vars[0])
        c.evaluator().set_description("fixed_q0")
        tp.bindings["fixed_q0"] = c
    if q_init is not None:
        q_init = np.asarray(q_init, float)
        if q_init.shape != (n_waypoints, n_j):
            raise BsplineSpecError(f"q_init must be ({n_waypoints}, {n_j}), got {q_init.shape}")
        if fix_q0 is not None:
            q_init = q_init.copy()
            q_init[0] = fix_q0
        P0 = fit_control_points(tp.B, q_init, q_lower, q_upper)
        tp.extra["P_init"] = P0
        prog.SetInitialGuess(P_vars, P0)
        prog.SetInitialGuess(trajopt.duration(), duration)
    # solve_program passes tp.q_init as x0 only when set; the guess lives in prog instead
    # (x0 would need the duration variable too)
    tp.q_init = None
    return tp


def add_waypoint_cost(tp: BsplineProgram, value_and_grad_q, name: str):
    """Add a cost given over the (T+1, 6) waypoints (``x (6(T+1),) -> (v, g)``, row-major) as
    a cost over the control points: ``v(B P)``, gradient ``B^T g`` (one matrix product)."""
    from .adapter import TorchCostAdapter

    B = tp.B
    n_j = tp.q_vars.shape[1]

    def value_and_grad(x: np.ndarray):
        P = np.asarray(x, float).reshape(-1, n_j)
        v, g = value_and_grad_q((B @ P).reshape(-1))
        return v, (B.T @ np.asarray(g, float).reshape(-1, n_j)).reshape(-1)

    adapter = TorchCostAdapter(value_and_grad, n=tp.flat_vars.shape[0], name=name)
    tp.bindings[name] = adapter.add_to(tp.prog, tp.flat_vars)
    tp.costs.append(adapter)
    return adapter


class _ComposingProg:
    """Stands in for ``prog`` where the planner's constraint builders call ``AddConstraint``
    with waypoint variables: the constraint ``g(q)`` is bound to the control points as
    ``g(B P)`` with Jacobian ``J (B kron I)`` (the same adapter object, so its errors and
    evaluation counts are reported as usual)."""

    def __init__(self, tp: "BsplineProgram") -> None:
        self._tp = tp
        self._Bk = np.kron(tp.B, np.eye(tp.q_vars.shape[1]))        # (6(T+1), 6N)

    def AddConstraint(self, adapter, lb, ub, variables, description):
        fn, Bk = adapter.value_and_jac, self._Bk

        def composed(x: np.ndarray):
            g, J = fn(Bk @ np.asarray(x, float))
            return g, np.asarray(J, float) @ Bk

        adapter.value_and_jac, adapter.n = composed, Bk.shape[1]
        return self._tp.prog.AddConstraint(adapter, lb, ub, self._tp.flat_vars, description)


class _WaypointView:
    """A :class:`BsplineProgram` seen as a waypoint program by ``program.add_vector_constraint``
    and the planner's ``_add_*_constraint`` builders: ``q_vars`` has the (T+1, 6) shape (its
    entries are placeholders, never Drake variables), ``prog`` composes with ``B``."""

    def __init__(self, tp: "BsplineProgram") -> None:
        self.q_vars = np.empty((tp.B.shape[0], tp.q_vars.shape[1]), dtype=object)
        self.prog = _ComposingProg(tp)
        self.bindings, self.constraints, self.costs, self.dt = tp.bindings, tp.constraints, tp.costs, tp.dt

    @property
    def flat_vars(self) -> np.ndarray:
        return self.q_vars.reshape(-1)


def _check_supported(ctx) -> None:
    if ctx.cfg.self_collision_constraint:
        raise BsplineSpecError("the B-spline parameterisation does not support Drake's self-collision "
                               "constraint (it binds waypoint variables); turn off "
                               "ProblemCfg.self_collision_constraint or use parameterization='waypoints'")


def _add_constraints(tp: "BsplineProgram", ctx, obj, q0_start: np.ndarray | None, trajectory: bool,
                     cfg=None) -> None:
    """The planner's constraints (the same builders as the waypoint program): on q_0 = P_0 the
    grasp ones (when ``q0_start`` is given), over the waypoints B P the scene clearance."""
    from . import planner as PL

    view = _WaypointView(tp)
    if q0_start is not None:
        PL.add_q0_constraints(view, ctx, obj, PL.q0_constraints(ctx, obj, cfg, q0_start))
    if trajectory:
        PL._add_clearance_constraint(view, ctx, obj)


def solve_start_bspline(ctx, cfg, start, index: int):
    """``planner.solve_start`` for ``cfg.parameterization == "bspline"`` -> a ``Candidate``
    whose ``q`` (T+1, 6) are the spline's waypoints (what verification and the report see)."""
    from . import planner as PL
    from .planner import Candidate, _limits
    from .solvers import solve_program

    _check_supported(ctx)
    lo, hi, vmax, amax = _limits(ctx, cfg)
    scfg = cfg.solver_cfg()
    bcfg = cfg.bspline
    T1 = len(start.q)
    tag = f"bspline N={bcfg.n_control_points}"
    if cfg.method in ("joint", "distance"):
        obj = ctx.objective(cfg.method, ref_demo=start.demo)
        tp = build_bspline_program(T1, lo, hi, vmax, ctx.dt, bcfg, a_max=amax, q_init=start.q)
        add_waypoint_cost(tp, obj.flat_cost(), f"jfto_{cfg.method}")
        _add_constraints(tp, ctx, obj, start.q[0], trajectory=True, cfg=cfg)
        r = solve_program(tp, scfg)
        return Candidate(tp.waypoints(r.q), r.objective, r.status, f"{tag}: {r.note}", r.success, r.solve_s,
                         r.evaluations, index, start.demo, r.history, r.cost_errors)
    # sequential: stage 1 (the grasp at q_0 alone, one configuration) as in planner.solve_start;
    # stage 2 the spline with P_0 = q_0 pinned
    from .program import add_cost, build_trajectory_program

    obj1 = ctx.objective("sequential", ref_demo=start.demo, stage=1)
    tp1 = build_trajectory_program(1, lo, hi, None, ctx.dt, q_init=start.q[:1])
    add_cost(tp1, obj1.flat_cost(), "sequential_grasp")
    PL.add_q0_constraints(tp1, ctx, obj1, PL.q0_constraints(ctx, obj1, cfg, start.q[0]))
    r1 = solve_program(tp1, scfg)
    q0 = r1.q[0]
    obj2 = ctx.objective("sequential", ref_demo=start.demo, stage=2, stage2_demos=cfg.sequential_target)
    tp2 = build_bspline_program(T1, lo, hi, vmax, ctx.dt, bcfg, a_max=amax, q_init=start.q + (q0 - start.q[0]),
                                fix_q0=q0)
    add_waypoint_cost(tp2, obj2.flat_cost(), "sequential_trajectory")
    _add_constraints(tp2, ctx, obj2, None, trajectory=True)
    r2 = solve_program(tp2, scfg)
    return Candidate(tp2.waypoints(r2.q), r2.objective, PL.worse_status(r1.status, r2.status),
                     f"{tag}: stage1 {r1.solver_status}; stage2 {r2.solver_status}", r1.success and r2.success,
                     r1.solve_s + r2.solve_s, r1.evaluations + r2.evaluations, index, start.demo, r2.history,
                     r1.cost_errors + r2.cost_errors)
