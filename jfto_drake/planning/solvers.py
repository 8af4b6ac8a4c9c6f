"""Solving a built :class:`~jfto_drake.planning.program.TrajectoryProgram` with SNOPT, IPOPT or NLopt.

One ``*Cfg`` dataclass per solver and one :class:`SolveResult`. Statuses are reported
as the solver gave them: the bundled IPOPT often ends with status 11 ("error in step
computation") at the optimal cost, so compare objectives, not only statuses.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from pydrake.solvers import IpoptSolver, NloptSolver, SnoptSolver, SolverOptions

from .program import TrajectoryProgram


@dataclass
class SnoptCfg:
    """SNOPT settings. Tolerance 1e-4 and 50 major iterations: on the benchmark tasks SNOPT's
    optimality measure stays near 0.2 while the objective creeps on; at 50 majors cup's and
    hammer's objectives came within 0.1% of 100 majors' at a third of the time and every task's
    plan verified (``docs/decisions.md``); ``jfto plan --iterations`` climbs longer. ``major_step_limit``:
    SNOPT's "Major step limit" (None: SNOPT's own default, 2): a line search first tries a step that
    changes the variables by at most ``major_step_limit * (1 + |x|)``. At 0.1 a first step stays near
    the start's demonstration; at 2 it left the data on tasks whose starts break the velocity rows or
    the clearance at the grasp, and the solve ended far from every demonstration
    (``docs/decisions.md``). ``verify_level`` -1 skips SNOPT's own
    gradient check (an extra evaluation per solve whose result only its print file shows); the
    gradients are checked against finite differences and the torch forms in the tests."""

    major_optimality_tolerance: float = 1e-4
    major_feasibility_tolerance: float = 1e-6
    major_iterations_limit: int = 50
    iterations_limit: int = 100000
    time_limit_s: float | None = None
    major_step_limit: float | None = 0.1
    verify_level: int = -1

    name = "snopt"

    def __post_init__(self) -> None:
        if self.verify_level not in (-1, 0, 1, 2, 3):
            raise ValueError(f"SnoptCfg.verify_level must be one of -1 (no check), 0, 1, 2, 3 (SNOPT's Verify "
                             f"level), got {self.verify_level!r}")

    def options(self) -> SolverOptions:
        o = SolverOptions()
        sid = SnoptSolver.id()
        o.SetOption(sid, "Major optimality tolerance", self.major_optimality_tolerance)
        o.SetOption(sid, "Major feasibility tolerance", self.major_feasibility_tolerance)
        o.SetOption(sid, "Major iterations limit", int(self.major_iterations_limit))
        o.SetOption(sid, "Iterations limit", int(self.iterations_limit))
        if self.time_limit_s is not None:
            o.SetOption(sid, "Time limit", float(self.time_limit_s))
        if self.major_step_limit is not None:
            o.SetOption(sid, "Major step limit", float(self.major_step_limit))
        o.SetOption(sid, "Verify level", int(self.verify_level))
        return o


@dataclass
class IpoptCfg:
    """IPOPT settings (limited-memory Hessian: our costs give gradients only). ``max_cpu_time_s``:
    IPOPT's ``max_cpu_time`` (None: its default, no limit; the solver comparison's time cap)."""

    tol: float = 1e-6
    acceptable_tol: float = 1e-4
    max_iter: int = 300
    print_level: int = 0
    max_cpu_time_s: float | None = None

    name = "ipopt"

    def options(self) -> SolverOptions:
        o = SolverOptions()
        sid = IpoptSolver.id()
        o.SetOption(sid, "tol", self.tol)
        o.SetOption(sid, "acceptable_tol", self.acceptable_tol)
        o.SetOption(sid, "max_iter", int(self.max_iter))
        o.SetOption(sid, "print_level", int(self.print_level))
        o.SetOption(sid, "hessian_approximation", "limited-memory")
        if self.max_cpu_time_s is not None:
            o.SetOption(sid, "max_cpu_time", float(self.max_cpu_time_s))
        return o


@dataclass
class NloptCfg:
    """NLopt settings; SLSQP handles the linear velocity constraints. ``max_time_s``: NLopt's
    ``maxtime`` (None: no limit; the solver comparison's time cap)."""

    algorithm: str = "LD_SLSQP"
    xtol_rel: float = 1e-6
    max_eval: int = 2000
    constraint_tol: float = 1e-6
    max_time_s: float | None = None

    name = "nlopt"

    def options(self) -> SolverOptions:
        o = SolverOptions()
        sid = NloptSolver.id()
        o.SetOption(sid, NloptSolver.AlgorithmName(), self.algorithm)
        o.SetOption(sid, NloptSolver.XRelativeToleranceName(), self.xtol_rel)
        o.SetOption(sid, NloptSolver.MaxEvalName(), int(self.max_eval))
        o.SetOption(sid, NloptSolver.ConstraintToleranceName(), self.constraint_tol)
        if self.max_time_s is not None:
            o.SetOption(sid, NloptSolver.MaxTimeName(), float(self.max_time_s))
        return o


SOLVER_CFGS = {"snopt": SnoptCfg, "ipopt": IpoptCfg, "nlopt": NloptCfg}


class SolveStatus(str, Enum):
    """How a solve ended, the same words for every solver (the solver's own code is in the note).

    ``converged``: the solver met its optimality test; ``limit``: it stopped at its iteration or time
    limit (SNOPT's usual end on these learned costs: the objective keeps creeping); ``stalled``: it
    could not improve the point further (SNOPT 41, IPOPT's tiny steps or step-computation errors,
    NLopt's round-off limit); ``infeasible``: it could not satisfy the constraints; ``nonfinite``: it
    returned non-finite joints (its initial guess is returned instead); ``error``: anything else.
    Verification decides whether a plan is used, whatever the status."""

    CONVERGED = "converged"
    LIMIT = "limit"
    STALLED = "stalled"
    INFEASIBLE = "infeasible"
    NONFINITE = "nonfinite"
    ERROR = "error"


def classify_status(solver_name: str, code: int, text: str = "") -> SolveStatus:
    """The :class:`SolveStatus` of a solver's own return code (SNOPT's info, IPOPT's status, NLopt's)."""
    if solver_name == "snopt":
        if code in (1, 2, 3):
            return SolveStatus.CONVERGED
        if 31 <= code <= 34:
            return SolveStatus.LIMIT
        if 11 <= code <= 16 or code == 43:
            return SolveStatus.INFEASIBLE
        if 40 <= code <= 49:
            return SolveStatus.STALLED
        return SolveStatus.ERROR
    if solver_name == "ipopt":
        # Drake's words for Ipopt::SolverReturn ("Max iteration exceeded", "Stop at tiny step") or
        # the enum's names ("MAXITER_EXCEEDED", "STOP_AT_TINY_STEP"), one spelling for both
        t = text.lower().replace("_", " ").replace("maxiter", "max iter").replace("cputime", "cpu time")
        if "success" in t or "acceptable" in t:
            return SolveStatus.CONVERGED
        if "max iter" in t or "cpu time" in t or "wallclock" in t:
            return SolveStatus.LIMIT
        if "infeasib" in t:
            return SolveStatus.INFEASIBLE
        if "tiny step" in t or "step computation" in t or "restoration" in t:
            return SolveStatus.STALLED
        return SolveStatus.ERROR
    if solver_name == "nlopt":
        if code in (1, 2, 3, 4):
            return SolveStatus.CONVERGED
        if code in (5, 6):
            return SolveStatus.LIMIT
        if code == -4:
            return SolveStatus.STALLED
        return SolveStatus.ERROR
    return SolveStatus.ERROR


@dataclass
class SolveResult:
    """The outcome of one solve.

    ``q`` (T+1, n_joints) rad; ``objective`` the program's cost at ``q`` (minimised);
    ``status`` how it ended and ``note`` the solver's own words (``solver_status`` joins them);
    ``success`` whether the solver reported success (verification is separate); ``evaluations`` distinct cost evaluations;
    ``history`` (time s, cost value) per evaluation of the first learned cost;
    ``cost_errors`` caught exceptions of the Python costs.
    """

    q: np.ndarray
    objective: float
    success: bool
    solver: str
    status: SolveStatus
    note: str
    solve_s: float
    evaluations: int
    history: list = field(default_factory=list)
    cost_errors: list = field(default_factory=list)

    @property
    def solver_status(self) -> str:
        return f"{self.status.value} ({self.note})" if self.note else self.status.value


def _status(solver_name: str, result) -> tuple[SolveStatus, str]:
    """The solve's :class:`SolveStatus` and the solver's own words."""
    details = result.get_solver_details()
    if solver_name == "snopt":
        return classify_status("snopt", int(details.info)), f"snopt info {details.info}"
    if solver_name == "ipopt":
        text = details.ConvertStatusToString()
        return classify_status("ipopt", int(details.status), text), f"ipopt status {details.status} ({text})"
    if solver_name == "nlopt":
        return classify_status("nlopt", int(details.status)), f"nlopt status {details.status}"
    return SolveStatus.ERROR, str(result.get_solution_result())


def solve_program(tp: TrajectoryProgram, cfg=None) -> SolveResult:
    """Solve ``tp`` with the solver that ``cfg`` names (``SnoptCfg`` by default)."""
    cfg = cfg or SnoptCfg()
    solver = {"snopt": SnoptSolver, "ipopt": IpoptSolver, "nlopt": NloptSolver}[cfg.name]()
    if not solver.available() or not solver.enabled():
        raise RuntimeError(f"{cfg.name} is not available in this Drake build; run `jfto doctor`")
    for c in tp.costs:
        c.reset_counters()
    # The initial guess in the program's own variable order. (Passing ``q_init.reshape(-1)``
    # here was a bug: Drake orders a matrix of variables column-major, ``q_vars.reshape(-1)``
    # is row-major, so every solve started from a scrambled guess.)
    x0 = None
    if tp.q_init is not None:
        x0 = np.asarray(tp.prog.GetInitialGuess(tp.prog.decision_variables()), float)
        idx = tp.prog.FindDecisionVariableIndices(tp.flat_vars)
        x0[idx] = np.asarray(tp.q_init, float).reshape(-1)
    t0 = time.perf_counter()
    result = solver.Solve(tp.prog, x0, cfg.options())
    solve_s = time.perf_counter() - t0
    q = result.GetSolution(tp.q_vars).astype(float).reshape(tp.q_vars.shape)
    (status, note), success, objective = _status(cfg.name, result), bool(result.is_success()), \
        float(result.get_optimal_cost())
    if not np.all(np.isfinite(q)):
        # NLopt's SLSQP can hand back NaN joints: keep the program's initial guess so everything
        # downstream gets finite joints, and say so
        q = np.asarray(tp.prog.GetInitialGuess(tp.q_vars), float).reshape(tp.q_vars.shape)
        status, success, objective = SolveStatus.NONFINITE, False, float("inf")
        note = f"{note}; non-finite solution, the initial guess is returned"
    history = list(tp.costs[0].history) if tp.costs else []
    return SolveResult(
        q=q, objective=objective, success=success,
        solver=cfg.name, status=status, note=note, solve_s=solve_s,
        evaluations=tp.evaluations(), history=history, cost_errors=tp.errors(),
    )
