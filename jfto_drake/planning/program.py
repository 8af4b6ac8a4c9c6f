"""Building the trajectory program, kept apart from solving it.

Decision variables are the arm joints at the waypoints, ``q`` (T+1, 6) rad (row t is
``q_t``). The builder adds, each with a description so infeasibility reports are
readable:

- ``joint_limits``: bounds ``q_lower <= q_t <= q_upper``;
- ``velocity_limits``: one linear constraint ``|q_{t+1} - q_t| <= v_max dt``;
- ``acceleration_limits`` (optional): ``|q_{t+1} - 2 q_t + q_{t-1}| <= a_max dt^2``;
- learned costs through :class:`~jfto_drake.planning.adapter.TorchCostAdapter`;
- optional vector constraints (a vectorised Python constraint with a numpy Jacobian),
  used by the planner for the scene-clearance and grasp-feasibility constraints; Drake's
  self-collision (``MinimumDistanceLowerBoundConstraint``) comes from the collision
  module's ``SelfCollision.add_to`` (see ``planner._add_self_collision``).
"""
from __future__ import annotations

import functools
import traceback
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.solvers import MathematicalProgram

from .adapter import FAILED_COST_VALUE, CostError, TorchCostAdapter


class ProgramSpecError(ValueError):
    """The trajectory program was asked for with inconsistent shapes or limits."""


@dataclass
class TrajectoryProgram:
    """A built (not yet solved) program: ``prog``, the (T+1, 6) variable matrix, named bindings."""

    prog: MathematicalProgram
    q_vars: np.ndarray                       # (T+1, n_joints) of symbolic Variables
    dt: float                                # s between waypoints
    bindings: dict = field(default_factory=dict)   # description -> binding
    costs: list = field(default_factory=list)      # TorchCostAdapter objects
    constraints: list = field(default_factory=list)  # VectorConstraintAdapter objects
    q_init: np.ndarray | None = None          # (T+1, n_joints) initial guess

    @property
    def n_waypoints(self) -> int:
        return int(self.q_vars.shape[0])

    @property
    def flat_vars(self) -> np.ndarray:
        return self.q_vars.reshape(-1)

    def evaluations(self) -> int:
        return int(sum(c.evaluations for c in self.costs))

    def errors(self) -> list:
        out = []
        for c in list(self.costs) + list(self.constraints):
            out.extend(c.errors)
        return out


def _difference_matrix(n_wp: int, n_j: int, order: int) -> np.ndarray:
    """Matrix D with ``D @ q.ravel()`` the order-th finite differences, rows (t, joint)."""
    return _difference_matrix_sparse(n_wp, n_j, order).toarray()


@functools.lru_cache(maxsize=32)
def _difference_matrix_sparse(n_wp: int, n_j: int, order: int):
    """:func:`_difference_matrix` as a scipy CSC matrix, built once per shape (a planner builds one
    program per start: the dense 192 x 198 matrix and its ``AddLinearConstraint`` took 0.37 ms of
    each build, the cached sparse one 0.05 ms). Shared between programs: do not modify it."""
    import scipy.sparse as sp

    rows = n_wp - order
    coeffs = {1: [-1.0, 1.0], 2: [1.0, -2.0, 1.0]}[order]
    r, c, v = [], [], []
    for t in range(rows):
        for k, cf in enumerate(coeffs):
            for j in range(n_j):
                r.append(t * n_j + j)
                c.append((t + k) * n_j + j)
                v.append(cf)
    return sp.csc_matrix((v, (r, c)), shape=(rows * n_j, n_wp * n_j))


def build_trajectory_program(
    n_waypoints: int,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    v_max: np.ndarray | None,
    dt: float,
    a_max: np.ndarray | None = None,
    q_init: np.ndarray | None = None,
    fix_q0: np.ndarray | None = None,
) -> TrajectoryProgram:
    """Program over ``q`` (n_waypoints, n_joints) with joint, velocity and acceleration limits.

    Args:
        n_waypoints: T + 1 (>= 1; 1 for a single configuration, e.g. the sequential grasp stage).
        q_lower, q_upper: (n_joints,) rad.
        v_max: (n_joints,) rad/s or None (no velocity limits).
        dt: seconds between waypoints (> 0).
        a_max: (n_joints,) rad/s^2 or None.
        q_init: (n_waypoints, n_joints) initial guess, clipped into the joint limits.
        fix_q0: (n_joints,) to pin ``q_0`` (used by the sequential baseline's second stage).
    """
    q_lower = np.asarray(q_lower, float).reshape(-1)
    q_upper = np.asarray(q_upper, float).reshape(-1)
    n_j = q_lower.shape[0]
    if n_waypoints < 1:
        raise ProgramSpecError(f"need at least 1 waypoint, got {n_waypoints}")
    if q_upper.shape != (n_j,) or np.any(q_upper < q_lower):
        raise ProgramSpecError("q_upper must have the shape of q_lower and be >= it elementwise")
    if not (dt > 0 and np.isfinite(dt)):
        raise ProgramSpecError(f"dt must be a positive number of seconds, got {dt}")
    prog = MathematicalProgram()
    q = prog.NewContinuousVariables(n_waypoints, n_j, "q")
    tp = TrajectoryProgram(prog=prog, q_vars=q, dt=float(dt))
    flat = q.reshape(-1)
    lb = np.tile(q_lower, n_waypoints)
    ub = np.tile(q_upper, n_waypoints)
    b = prog.AddBoundingBoxConstraint(lb, ub, flat)
    b.evaluator().set_description("joint_limits")
    tp.bindings["joint_limits"] = b
    for name, lim, order in (("velocity_limits", v_max, 1), ("acceleration_limits", a_max, 2)):
        if lim is None or n_waypoints <= order:
            continue
        lim = np.asarray(lim, float).reshape(-1)
        if lim.shape != (n_j,) or np.any(lim <= 0):
            raise ProgramSpecError(f"{name}: expected ({n_j},) positive limits, got {lim}")
        D = _difference_matrix_sparse(n_waypoints, n_j, order)
        bound = np.tile(lim * dt**order, n_waypoints - order)
        c = prog.AddLinearConstraint(D, -bound, bound, flat)
        c.evaluator().set_description(name)
        tp.bindings[name] = c
    if fix_q0 is not None:
        fix_q0 = np.asarray(fix_q0, float).reshape(-1)
        c = prog.AddBoundingBoxConstraint(fix_q0, fix_q0, q[0])
        c.evaluator().set_description("fixed_q0")
        tp.bindings["fixed_q0"] = c
    if q_init is not None:
        q_init = np.asarray(q_init, float)
        if q_init.shape != (n_waypoints, n_j):
            raise ProgramSpecError(f"q_init must be ({n_waypoints}, {n_j}), got {q_init.shape}")
        q_init = np.clip(q_init, q_lower, q_upper)
        if fix_q0 is not None:
            q_init = q_init.copy()
            q_init[0] = fix_q0
        tp.q_init = q_init
        prog.SetInitialGuess(q, q_init)
    return tp


def add_cost(tp: TrajectoryProgram, value_and_grad: Callable, name: str) -> TorchCostAdapter:
    """Add one vectorised cost over all waypoint variables (flattened row-major ``q``)."""
    adapter = TorchCostAdapter(value_and_grad, n=tp.flat_vars.shape[0], name=name)
    tp.bindings[name] = adapter.add_to(tp.prog, tp.flat_vars)
    tp.costs.append(adapter)
    return adapter


@dataclass
class VectorConstraintAdapter:
    """A vector Python constraint ``lb <= g(x) <= ub`` with a numpy Jacobian; never raises.

    ``value_and_jac(x (n,)) -> (g (m,), J (m, n))``. On failure it records the error
    and returns ``fail_value`` (by default a large violation) with a zero Jacobian.
    """

    value_and_jac: Callable
    n: int
    m: int
    name: str = "constraint"
    fail_value: float = -FAILED_COST_VALUE
    evaluations: int = 0
    errors: list = field(default_factory=list)
    _last_x: np.ndarray | None = None
    _last: tuple | None = None

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, float).reshape(-1)
        if self._last_x is not None and np.array_equal(x, self._last_x):
            return self._last
        self.evaluations += 1
        try:
            g, J = self.value_and_jac(x)
            g = np.asarray(g, float).reshape(self.m)
            J = np.asarray(J, float).reshape(self.m, self.n)
            if not (np.all(np.isfinite(g)) and np.all(np.isfinite(J))):
                raise FloatingPointError(f"constraint {self.name!r} gave non-finite values")
        except Exception as exc:
            self.errors.append(CostError(self.evaluations, f"{type(exc).__name__}: {exc}", traceback.format_exc()))
            g, J = np.full(self.m, self.fail_value), np.zeros((self.m, self.n))
        self._last_x, self._last = x.copy(), (g, J)
        return g, J

    def __call__(self, x: np.ndarray):
        x = np.asarray(x)
        if x.dtype != object:
            return self.evaluate(x)[0]
        from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

        g, J = self.evaluate(ExtractValue(x).reshape(-1))
        dx = ExtractGradient(x)
        return InitializeAutoDiff(g.reshape(-1, 1), J @ dx).reshape(-1)


def add_vector_constraint(tp: TrajectoryProgram, value_and_jac: Callable, m: int,
                          lb: np.ndarray, ub: np.ndarray, name: str, n_vars: int | None = None) -> VectorConstraintAdapter:
    """Add ``lb <= g(q) <= ub`` (g: (m,)) over all waypoint variables, or over the first ``n_vars``
    flattened ones (row-major ``q``: ``n_vars = n_joints`` is ``q_0``).

    With ``n_vars``, ``value_and_jac`` takes ``x`` (n_vars,) and returns ``J`` (m, n_vars): Drake
    then builds ``AutoDiffXd`` inputs with n_vars derivatives instead of 6(T+1), and SNOPT sees the
    Jacobian's sparsity (the interface grows as (6T)^2: ``docs/decisions.md``). A program that is not
    a :class:`TrajectoryProgram` (the B-spline view, which composes every constraint with its
    basis over all waypoints) gets the same constraint over all variables, zero-padded."""
    n_all = tp.flat_vars.shape[0]
    if n_vars is not None and not (1 <= n_vars <= n_all):
        raise ProgramSpecError(f"constraint {name!r}: n_vars must be in [1, {n_all}], got {n_vars}")
    variables = tp.flat_vars
    if n_vars is not None and n_vars < n_all:
        if isinstance(tp, TrajectoryProgram):
            variables = tp.flat_vars[:n_vars]
        else:
            value_and_jac = _zero_padded(value_and_jac, n_vars, n_all)
    adapter = VectorConstraintAdapter(value_and_jac, n=len(variables), m=m, name=name)
    b = tp.prog.AddConstraint(adapter, np.asarray(lb, float).reshape(m), np.asarray(ub, float).reshape(m),
                              variables, name)
    tp.bindings[name] = b
    tp.constraints.append(adapter)
    return adapter


def _zero_padded(value_and_jac: Callable, n_vars: int, n_all: int) -> Callable:
    """``x (n_all,) -> (g, J (m, n_all))`` from a constraint on the first ``n_vars`` entries."""

    def full(x: np.ndarray):
        g, J = value_and_jac(np.asarray(x, float)[:n_vars])
        J = np.asarray(J, float).reshape(-1, n_vars)
        out = np.zeros((J.shape[0], n_all))
        out[:, :n_vars] = J
        return g, out

    return full
