"""The solver's own return code mapped to a SolveStatus, checked on real Drake solves whose outcome
is known by construction (an optimum, an iteration limit, an infeasible program) and on the codes
the solvers' manuals define."""
from __future__ import annotations

import numpy as np
import pytest
from pydrake.solvers import IpoptSolver, MathematicalProgram, NloptSolver, SnoptSolver, SolverOptions

from jfto_drake.planning.solvers import SolveStatus, classify_status


def _rosenbrock(infeasible: bool = False) -> MathematicalProgram:
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2, "x")
    prog.AddCost(lambda v: (1 - v[0]) ** 2 + 100 * (v[1] - v[0] ** 2) ** 2, vars=x)
    if infeasible:  # x0 + x1 >= 1 and x0 + x1 <= -1
        prog.AddLinearConstraint(x[0] + x[1] >= 1.0)
        prog.AddLinearConstraint(x[0] + x[1] <= -1.0)
    prog.SetInitialGuess(x, [-1.2, 1.0])
    return prog


def _solve(solver, prog, options=None):
    if not solver.available() or not solver.enabled():
        pytest.skip(f"{solver.solver_id().name()} is not in this Drake build")
    res = solver.Solve(prog, None, options)
    return res, res.get_solver_details()


def test_snopt_codes_of_real_solves():
    res, d = _solve(SnoptSolver(), _rosenbrock())
    assert classify_status("snopt", int(d.info)) is SolveStatus.CONVERGED
    np.testing.assert_allclose(res.GetSolution(), [1.0, 1.0], atol=1e-4)
    opts = SolverOptions()
    opts.SetOption(SnoptSolver.id(), "Major iterations limit", 2)
    _, d = _solve(SnoptSolver(), _rosenbrock(), opts)
    assert classify_status("snopt", int(d.info)) is SolveStatus.LIMIT, d.info
    _, d = _solve(SnoptSolver(), _rosenbrock(infeasible=True))
    assert classify_status("snopt", int(d.info)) is SolveStatus.INFEASIBLE, d.info


def test_ipopt_codes_of_real_solves():
    _, d = _solve(IpoptSolver(), _rosenbrock())
    assert classify_status("ipopt", int(d.status), d.ConvertStatusToString()) is SolveStatus.CONVERGED
    opts = SolverOptions()
    opts.SetOption(IpoptSolver.id(), "max_iter", 2)
    _, d = _solve(IpoptSolver(), _rosenbrock(), opts)
    assert classify_status("ipopt", int(d.status), d.ConvertStatusToString()) is SolveStatus.LIMIT
    _, d = _solve(IpoptSolver(), _rosenbrock(infeasible=True))
    assert classify_status("ipopt", int(d.status), d.ConvertStatusToString()) is SolveStatus.INFEASIBLE


@pytest.mark.parametrize("text, status", [
    ("Max iteration exceeded", SolveStatus.LIMIT), ("MAXITER_EXCEEDED", SolveStatus.LIMIT),
    ("CPU time exceeded", SolveStatus.LIMIT), ("Stop at tiny step", SolveStatus.STALLED),
    ("STOP_AT_TINY_STEP", SolveStatus.STALLED), ("Restoration failure", SolveStatus.STALLED),
    ("Local infeasibility", SolveStatus.INFEASIBLE), ("Stop at acceptable point", SolveStatus.CONVERGED),
    ("Invalid number detected", SolveStatus.ERROR),
])
def test_ipopt_words(text, status):
    assert classify_status("ipopt", 0, text) is status


def test_nlopt_converges_on_rosenbrock():
    _, d = _solve(NloptSolver(), _rosenbrock())
    assert classify_status("nlopt", int(d.status)) is SolveStatus.CONVERGED, d.status


@pytest.mark.parametrize("code, status", [
    (1, SolveStatus.CONVERGED), (3, SolveStatus.CONVERGED),      # optimal; requested accuracy not reached
    (13, SolveStatus.INFEASIBLE), (43, SolveStatus.INFEASIBLE),  # infeasibilities minimized; general constraints
    (31, SolveStatus.LIMIT), (32, SolveStatus.LIMIT),            # minor / major iteration limit
    (41, SolveStatus.STALLED), (42, SolveStatus.STALLED),        # current point cannot be improved; singular basis
    (91, SolveStatus.ERROR),                                     # invalid input
])
def test_snopt_manual_codes(code, status):
    assert classify_status("snopt", code) is status
