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


def index_within(history: list, target: float, rel: float = 0.01) -> int | None:
    """Index of the first entry of ``history`` ((t, cost) pairs) with cost <= target + rel |target|, else None."""
    tol = rel * max(abs(target), 1e-12)
    return next((i for i, (_, v) in enumerate(history) if v <= target + tol), None)


def time_to_within(history: list, target: float, rel: float = 0.01) -> float | None:
    """First time ``t`` in ``history`` ((t, cost) pairs) with cost <= target + rel |target|, else None."""
    i = index_within(history, target, rel)
    return None if i is None else float(history[i][0])


@dataclass
class SnoptCfg:
    """SNOPT settings. ``major_optimality_tolerance`` 1e-4 reached the same optimum as the
    default 1e-6 with 40% fewer evaluations in the prototype (``docs/decisions.md``).
    ``major_step_limit`` (SNOPT's "Major step limit": a line search changes x by at most
    that times (1 + ||x||)); None keeps SNOPT's default (2). Measured on drill (quick models,
    T = 32, one IK start, load ~8): None -11.6721 in 388 evaluations (info 32), 0.1 -11.6724
    / 433 (info 32), 0.02 -11.6726 / 230 (info 41), 0.005 -11.6719 / 227 (info 41): no clear
    gain, and a small limit stalls problems that must move far (the acceleration toy test),
    so the default stays. (The wild first steps seen before came from a scrambled initial
    guess, fixed in :func:`solve_program`.) Also measured (cup, full models, T = 32, the
    planner's first start, q_0 constraints bound to q_0, flush rows off, load ~8): Major
    optimality tolerance 1e-4 / 3e-4 / 1e-3 all 179 evaluations, objective -10.490775 (no gain
    from looser); "Hessian full memory" 343 evaluations (objective -10.545, 2.4x the CPU time);
    "Hessian updates" 30 instead of SNOPT's limited-memory 10: 232 evaluations (-10.494).

    ``major_iterations_limit`` 50 (was 100): on the benchmark problems SNOPT's optimality measure stays near
    0.2 (it never meets any tolerance below 0.1) while the objective creeps on for hundreds of
    major iterations. Measured (full models, T = 32, the planner's first start, the culled grasp
    geometry on top of 5535ecb, this 2-core machine, load ~1-2), objective at 60 / 100 /
    300 major iterations (evaluations at 100 | 300): hammer -10.9035 / -10.9203 / -10.9579 (311 |
    917), cup -10.4886 / -10.4890 / -10.4890 (133 | 351, info 41 at 172), drill -11.3484 / -11.3492 /
    -11.3496 (118 | 340), saw -9.9167 at all (24, info 41), solder -10.8881 / -10.9000 / -10.9181 (324
    | 944), metertape -10.4035 / -10.4480 / -10.4541 (173 | 416), metertape_multimodal -10.6276 /
    -10.6344 / -10.6366 (143 | 553), figure8 23527 / 5376 / 1072 (this start stays infeasible, the
    planner's other starts decide): 100 keeps every converging task within 0.35% of the 300-major
    objective at a third of the evaluations. Stop 16 (the grasp models of stop 15, the plan's first pass
    without the smooth grasp tests, the planner's first start, load ~1): the best objective came within
    0.1% of the 100-major value at evaluation 48 of 225 (cup) and 66 of 125 (hammer); at 50 majors cup
    -10.48838 vs -10.48886 (69 evaluations, 1.57 s vs 5.46 s), hammer -11.35896 vs -11.36979 (67, 1.68 s vs
    3.0 s); every one of the eight tasks' ``jfto plan`` verified at 50 (the figures in the README).
    ``jfto plan --iterations 100`` (or 300) restores a longer climb.

    ``continue_if_improving`` (fraction) and ``max_blocks``: a solve that stops at the major limit
    (info 32) while its best evaluated cost still fell by more than that fraction of ``max(1, |cost|)``
    over the second half of the block's evaluations is solved again from where it stopped (the
    learned costs keep counting evaluations and history across blocks), up to ``max_blocks`` blocks.
    Measured (stop 16): on the eight tasks' plans the second half of the 50-major block gained 0 to
    1.1% (cup 0.9%); from the multimodality study's blended starts (quick models, T = 16) 0.4-35%,
    and 50 majors alone left 17 of 20 flow plans in a demonstrated mode (85%) where 100 left 19
    (95%). 2% separates the two; None switches the continuation off.

    ``verify_level`` (SNOPT's "Verify level"): SNOPT's default 0 spends one extra evaluation per solve
    (and per continuation block) on a "cheap" check of the gradients at a perturbed copy of the start,
    whose result only SNOPT's print file would show; -1 skips it. The iterates are the same bit for bit
    (measured, stop 24: cup, drill, hammer and the constrained saw and solder solves give the same
    joints, objective and history, one evaluation shorter); the gradients themselves are checked
    against finite differences and the torch form in the tests (``tests/test_planning_machinery.py``,
    ``tests/test_planning_terms.py``). Set 0 (or 1-3 for SNOPT's fuller checks) to have SNOPT check a
    cost of your own.

    ``qp_solver``: how SNOPT solves its QP subproblems. "cholesky" (SNOPT's default: a dense Cholesky
    factor of the reduced Hessian), "cg" (conjugate gradients on it), "cg_if_nonlinear" (CG where the
    program has a constraint other than linear rows and bounds, Cholesky otherwise), or "auto"
    (:func:`uses_cg`: CG in a program of at least ``CG_MIN_VARIABLES`` variables and bounds only, no
    general constraint). None: Cholesky, unless the planner's scaled waypoint programs pick
    (``PlannerCfg.scaled_qp_solver``, "auto"; the measurements that chose it are there).
    Measured for "cg_if_nonlinear" (stop 24, this 2-core machine): a 198-variable quadratic toy with
    the 192 velocity rows, Cholesky 1.14 ms per evaluation and CG 1.49 without a nonlinear constraint,
    3.0 and 1.37 with one on 6 variables (the same 17 evaluations and optimum); on the solver
    comparison's starts that are solved with their q_0 constraints (saw seeds 0-2, solder seed 2),
    5.1-6.4 -> 3.4-4.3 ms per evaluation with the same evaluations to Adam's final objective. Why
    Cholesky stays wherever a constraint is imposed: every solve with q_0 constraints moves with CG, the
    baselines' too, and Table I's rotation wins fell from 6 to 5 of 7 ("cg_if_nonlinear", 3 seeds:
    solder's sequential plans 0.0483 -> 0.0220 rad against joint's 0.0311 -> 0.0228; figure8's joint
    0.0201 -> 0.0326 against 0.0339); the multimodality study stayed at 38 of 40 (two other mid-way
    starts missing) at half the time per plan (2.4 -> 1.2 s). Stop 23 had measured CG on hammer's
    constrained solve 25% later to Adam's objective (hammer's starts solve free since)."""

    major_optimality_tolerance: float = 1e-4
    major_feasibility_tolerance: float = 1e-6
    major_iterations_limit: int = 50
    iterations_limit: int = 100000
    time_limit_s: float | None = None
    major_step_limit: float | None = None
    continue_if_improving: float | None = 0.02
    max_blocks: int = 3
    verify_level: int = -1
    qp_solver: str | None = None

    name = "snopt"

    def __post_init__(self) -> None:
        if self.max_blocks < 1:
            raise ValueError(f"SnoptCfg.max_blocks must be >= 1, got {self.max_blocks}")
        if self.qp_solver not in (None,) + QP_SOLVERS:
            raise ValueError(f"SnoptCfg.qp_solver must be None or one of {', '.join(map(repr, QP_SOLVERS))}, "
                             f"got {self.qp_solver!r}")
        if self.verify_level not in (-1, 0, 1, 2, 3):
            raise ValueError(f"SnoptCfg.verify_level must be one of -1 (no check), 0, 1, 2, 3 (SNOPT's Verify "
                             f"level), got {self.verify_level!r}")
        if self.continue_if_improving is not None and not self.continue_if_improving >= 0:
            raise ValueError(f"SnoptCfg.continue_if_improving must be >= 0 or None, got {self.continue_if_improving}")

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
    """IPOPT settings (limited-memory Hessian: our costs give gradients only)."""

    tol: float = 1e-6
    acceptable_tol: float = 1e-4
    max_iter: int = 300
    print_level: int = 0

    name = "ipopt"

    def options(self) -> SolverOptions:
        o = SolverOptions()
        sid = IpoptSolver.id()
        o.SetOption(sid, "tol", self.tol)
        o.SetOption(sid, "acceptable_tol", self.acceptable_tol)
        o.SetOption(sid, "max_iter", int(self.max_iter))
        o.SetOption(sid, "print_level", int(self.print_level))
        o.SetOption(sid, "hessian_approximation", "limited-memory")
        return o


@dataclass
class NloptCfg:
    """NLopt settings; SLSQP handles the linear velocity constraints."""

    algorithm: str = "LD_SLSQP"
    xtol_rel: float = 1e-6
    max_eval: int = 2000
    constraint_tol: float = 1e-6

    name = "nlopt"

    def options(self) -> SolverOptions:
        o = SolverOptions()
        sid = NloptSolver.id()
        o.SetOption(sid, NloptSolver.AlgorithmName(), self.algorithm)
        o.SetOption(sid, NloptSolver.XRelativeToleranceName(), self.xtol_rel)
        o.SetOption(sid, NloptSolver.MaxEvalName(), int(self.max_eval))
        o.SetOption(sid, NloptSolver.ConstraintToleranceName(), self.constraint_tol)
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
        t = text.lower()
        if "success" in t or "acceptable" in t:
            return SolveStatus.CONVERGED
        if "maxiter" in t or "cputime" in t or "max_iter" in t:
            return SolveStatus.LIMIT
        if "infeasib" in t:
            return SolveStatus.INFEASIBLE
        if "tiny_step" in t or "step_computation" in t or "restoration" in t:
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

    def time_to_within(self, target: float, rel: float = 0.01) -> float | None:
        """Seconds until an evaluated cost first came within ``rel`` of ``target`` (None if never)."""
        return time_to_within(self.history, target, rel)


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


def _still_improving(history: list, start: int, rel: float) -> bool:
    """The best cost evaluated since ``history[start]`` fell by more than ``rel max(1, |best|)`` over
    the second half of those evaluations (``history``: (time, cost) pairs)."""
    vals = np.array([v for _, v in history[start:]], float)
    if len(vals) < 4:
        return False
    best = np.minimum.accumulate(vals)
    mid, fin = best[(len(best) - 1) // 2], best[-1]
    return bool(mid - fin > rel * max(1.0, abs(fin)))


def variable_scales(tp: TrajectoryProgram, q0_scale: float | None, joint_scales) -> np.ndarray | None:
    """(T+1, n_joints) scales of ``tp``'s waypoint variables (``PlannerCfg.q0_scale``): ``q_0``'s row
    ``q0_scale`` times ``joint_scales``, the others ``joint_scales``; or None where
    they do not apply: a program of other variables (the B-spline view's control points), a single
    waypoint (the sequential grasp stage), ``q_0`` pinned (its trajectory stage), or both switched off.
    ``joint_scales`` applies to programs of as many joints as it has entries (the Piper's six)."""
    if type(tp) is not TrajectoryProgram or tp.n_waypoints < 2 or "fixed_q0" in tp.bindings:
        return None
    if q0_scale is None and joint_scales is None:
        return None
    n_j = tp.q_vars.shape[1]
    S = np.ones(tp.q_vars.shape)
    if joint_scales is not None:
        js = np.asarray(joint_scales, float).reshape(-1)
        if js.shape == (n_j,):  # the Piper's six joints; another program (a test's toy) keeps 1
            S[:] = js
    if q0_scale is not None:
        S[0] *= float(q0_scale)
    return S


def apply_variable_scaling(tp: TrajectoryProgram, q0_scale: float | None, joint_scales) -> np.ndarray | None:
    """Set :func:`variable_scales` on ``tp.prog`` (``SetVariableScaling``); returns them (None: unchanged)."""
    S = variable_scales(tp, q0_scale, joint_scales)
    if S is not None:
        for v, s in zip(tp.q_vars.reshape(-1), S.reshape(-1)):
            tp.prog.SetVariableScaling(v, float(s))
    return S


#: the values of ``SnoptCfg.qp_solver`` (None: "cholesky")
QP_SOLVERS = ("cholesky", "cg", "cg_if_nonlinear", "auto")

#: "auto" keeps Cholesky below this many decision variables: its reduced Hessian is small there (the
#: sequential baseline's grasp stage has 6), and CG's gain, measured at 198, is its refactorisations
CG_MIN_VARIABLES = 64


def uses_cg(prog, qp_solver: str | None) -> bool:
    """Whether SNOPT solves ``prog``'s QP subproblems by CG under ``SnoptCfg.qp_solver``. "auto": at
    least ``CG_MIN_VARIABLES`` variables and no constraint but bounds (``PlannerCfg.scaled_qp_solver``
    has the measurements: faster and the same evaluations there; with the velocity rows alone slower,
    with q_0 constraints not reliably faster nor as good)."""
    if qp_solver in (None, "cholesky"):
        return False
    if qp_solver == "cg":
        return True
    nonlinear = has_nonlinear_constraints(prog)
    if qp_solver == "cg_if_nonlinear":
        return nonlinear
    if qp_solver == "auto":
        rows = len(prog.linear_constraints()) + len(prog.linear_equality_constraints()) > 0
        return prog.num_vars() >= CG_MIN_VARIABLES and not nonlinear and not rows
    raise ValueError(f"SnoptCfg.qp_solver must be None or one of {', '.join(map(repr, QP_SOLVERS))}, got {qp_solver!r}")


def has_nonlinear_constraints(prog) -> bool:
    """Whether ``prog`` has a constraint other than linear rows and bounds (a Python or other generic one)."""
    n_linear = len(prog.linear_constraints()) + len(prog.linear_equality_constraints()) + \
        len(prog.bounding_box_constraints())
    return len(prog.GetAllConstraints()) > n_linear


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
    options = cfg.options()
    if cfg.name == "snopt" and uses_cg(tp.prog, cfg.qp_solver):
        options.SetOption(SnoptSolver.id(), "QPSolver CG", 1)
    blocks = 0
    while True:
        start = len(tp.costs[0].history) if tp.costs else 0
        result = solver.Solve(tp.prog, x0, options)
        blocks += 1
        if not (cfg.name == "snopt" and cfg.continue_if_improving is not None and blocks < cfg.max_blocks
                and result.get_solver_details().info == 32 and tp.costs
                and _still_improving(tp.costs[0].history, start, cfg.continue_if_improving)):
            break
        x_next = np.asarray(result.GetSolution(tp.prog.decision_variables()), float)
        if not np.all(np.isfinite(x_next)):
            break
        x0 = x_next
    solve_s = time.perf_counter() - t0
    q = result.GetSolution(tp.q_vars).astype(float).reshape(tp.q_vars.shape)
    (status, note), success, objective = _status(cfg.name, result), bool(result.is_success()), \
        float(result.get_optimal_cost())
    if blocks > 1:
        note = f"{note}, {blocks} blocks of {cfg.major_iterations_limit} majors"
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
