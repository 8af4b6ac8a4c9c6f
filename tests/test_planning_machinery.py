"""The generic planning machinery on toy problems: cost adapter, program builder, solvers."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff

from jfto_drake.planning.adapter import FAILED_COST_VALUE, TorchCostAdapter, torch_value_and_grad
from jfto_drake.planning.program import (ProgramSpecError, add_cost, add_vector_constraint,
                                         build_trajectory_program)
from jfto_drake.planning.solvers import IpoptCfg, NloptCfg, SnoptCfg, SolveStatus, solve_program


def _rosen_like(x: torch.Tensor) -> torch.Tensor:
    return torch.sum(torch.sin(x) * x**2) + torch.sum((x[1:] - x[:-1] ** 2) ** 2)


def test_adapter_matches_finite_differences():
    rng = np.random.default_rng(0)
    n = 7
    ad = TorchCostAdapter(torch_value_and_grad(_rosen_like), n=n, name="toy")
    x = rng.normal(size=n)
    v, g = ad.evaluate(x)
    eps = 1e-6
    fd = np.array([(ad.evaluate(x + eps * e)[0] - ad.evaluate(x - eps * e)[0]) / (2 * eps) for e in np.eye(n)])
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-7)
    # closed form at one point
    x0 = np.zeros(n)
    assert ad.evaluate(x0)[0] == pytest.approx(0.0)


def test_adapter_float_and_autodiff_agree_and_chain_rule():
    rng = np.random.default_rng(1)
    n = 5
    ad = TorchCostAdapter(torch_value_and_grad(_rosen_like), n=n)
    x = rng.normal(size=n)
    v_float = ad(x)
    # identity derivatives: gradient comes back unchanged
    out = ad(InitializeAutoDiff(x).reshape(-1))
    assert isinstance(out, AutoDiffXd)
    assert out.value() == pytest.approx(v_float, abs=0, rel=0)
    _, g = ad.evaluate(x)
    np.testing.assert_allclose(out.derivatives(), g)
    # non-identity derivatives (x = A z): d/dz = g @ A
    A = rng.normal(size=(n, 3))
    xa = InitializeAutoDiff(x.reshape(-1, 1), A).reshape(-1)
    out2 = ad(xa)
    np.testing.assert_allclose(out2.derivatives(), g @ A, rtol=1e-12)
    assert float(ExtractValue(np.array([out2]))[0, 0]) == pytest.approx(v_float)


def test_adapter_caches_last_point():
    calls = []

    def vg(x):
        calls.append(1)
        return float(x @ x), 2 * x

    ad = TorchCostAdapter(vg, n=3)
    x = np.array([1.0, 2.0, 3.0])
    assert ad(x) == 14.0
    ad(InitializeAutoDiff(x).reshape(-1))
    assert len(calls) == 1 and ad.evaluations == 1 and ad.cache_hits == 1 and ad.calls == 2
    ad(x + 1)
    assert len(calls) == 2 and ad.evaluations == 2


def test_adapter_planted_exception_is_caught_and_reported():
    def bad(x):
        if x[0] > 0.5:
            raise RuntimeError("planted failure")
        return float(x @ x), 2 * x

    ad = TorchCostAdapter(bad, n=2, name="bad")
    assert ad(np.array([0.0, 1.0])) == 1.0
    out = ad(InitializeAutoDiff(np.array([1.0, 1.0])).reshape(-1))
    assert out.value() == FAILED_COST_VALUE
    np.testing.assert_array_equal(out.derivatives(), np.zeros(2))
    assert len(ad.errors) == 1 and "planted failure" in ad.errors[0].message
    assert ad.error_summary() == ["RuntimeError: planted failure (x1)"]
    # a non-finite value is an error too
    ad2 = TorchCostAdapter(lambda x: (float("nan"), x), n=2)
    assert ad2(np.zeros(2)) == FAILED_COST_VALUE and "non-finite" in ad2.errors[0].message


def _target_problem(n_wp=6, n_j=3, seed=0):
    rng = np.random.default_rng(seed)
    q_lo, q_hi = -np.ones(n_j), np.ones(n_j)
    c = np.cumsum(rng.uniform(-0.05, 0.05, size=(n_wp, n_j)), axis=0)  # reachable under v_max
    c_t = torch.tensor(c)
    tp = build_trajectory_program(n_wp, q_lo, q_hi, v_max=np.full(n_j, 1.0), dt=0.1,
                                  q_init=np.zeros((n_wp, n_j)))

    def f(x):
        return torch.sum((x.reshape(n_wp, n_j) - c_t) ** 2)

    add_cost(tp, torch_value_and_grad(f), "target")
    return tp, c


@pytest.mark.parametrize("cfg", [SnoptCfg(), IpoptCfg(), NloptCfg()], ids=["snopt", "ipopt", "nlopt"])
def test_each_solver_finds_known_optimum(cfg):
    tp, c = _target_problem()
    res = solve_program(tp, cfg)
    np.testing.assert_allclose(res.q, c, atol=2e-4)
    assert res.objective == pytest.approx(0.0, abs=1e-6)
    assert res.evaluations > 0 and res.solver == cfg.name and res.cost_errors == []


def test_velocity_limit_is_active_at_known_optimum():
    # target jumps by 1 rad at every step but |dq| <= v_max dt = 0.1: optimum moves 0.1 per step
    n_wp, n_j = 5, 1
    tp = build_trajectory_program(n_wp, [-10.0], [10.0], v_max=[1.0], dt=0.1, q_init=np.zeros((n_wp, 1)),
                                  fix_q0=[0.0])
    target = torch.tensor([[0.0], [10.0], [10.0], [10.0], [10.0]])
    add_cost(tp, torch_value_and_grad(lambda x: torch.sum((x.reshape(n_wp, 1) - target) ** 2)), "far_target")
    res = solve_program(tp, SnoptCfg())
    np.testing.assert_allclose(res.q[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4], atol=1e-6)
    assert "velocity_limits" in tp.bindings and "joint_limits" in tp.bindings
    assert tp.bindings["velocity_limits"].evaluator().get_description() == "velocity_limits"


def test_acceleration_limits_and_vector_constraint():
    # minimise -sum(q_T) with |ddq| <= a dt^2 and q_0 = dq_0... optimum is a parabola-like ramp
    n_wp = 4
    tp = build_trajectory_program(n_wp, [-5.0], [5.0], v_max=None, a_max=[1.0], dt=1.0,
                                  q_init=np.zeros((n_wp, 1)), fix_q0=[0.0])
    # hard constraint q_1 <= 0 as a Python vector constraint (g = -q_1 >= 0)
    add_vector_constraint(tp, lambda x: (np.array([-x[1]]), -np.eye(n_wp)[[1]]), 1, [0.0], [np.inf], "q1_nonpos")
    add_cost(tp, torch_value_and_grad(lambda x: -x[-1]), "reach_far")
    res = solve_program(tp, SnoptCfg())
    # q0=0, q1=0, then ddq<=1: q2=1, q3=3
    np.testing.assert_allclose(res.q[:, 0], [0.0, 0.0, 1.0, 3.0], atol=1e-6)


def test_solver_survives_planted_exception():
    n_wp, n_j = 4, 2
    count = {"n": 0}

    def vg(x):
        count["n"] += 1
        if count["n"] in (3, 4):  # planted: two evaluations inside the solve raise
            raise RuntimeError("planted inside solver")
        return float(np.sum((x - 0.2) ** 2)), 2 * (x - 0.2)

    tp = build_trajectory_program(n_wp, -np.ones(n_j), np.ones(n_j), v_max=None, dt=0.1,
                                  q_init=np.zeros((n_wp, n_j)))
    add_cost(tp, vg, "fragile")
    res = solve_program(tp, SnoptCfg(major_iterations_limit=50))
    # it returns (no hang, no raise) and reports what happened
    assert isinstance(res.status, SolveStatus) and res.solver_status.startswith(res.status.value)
    assert len(res.cost_errors) == 2
    assert all("planted inside solver" in e.message for e in res.cost_errors)
    assert np.all(np.isfinite(res.q))


def test_builder_rejects_bad_input():
    with pytest.raises(ProgramSpecError, match="at least 1 waypoint"):
        build_trajectory_program(0, [0.0], [1.0], None, 0.1)
    with pytest.raises(ProgramSpecError, match="q_upper"):
        build_trajectory_program(3, [0.0], [-1.0], None, 0.1)
    with pytest.raises(ProgramSpecError, match="q_init"):
        build_trajectory_program(3, [0.0], [1.0], None, 0.1, q_init=np.zeros((2, 1)))


# -- Jacobians of torch rows and constraints on a prefix of the variables ----------------------
def _rows_fn(x: torch.Tensor) -> torch.Tensor:
    """(m = 4,) rows of a (1, 1, 3) input, stacked (as the planner's q_0 constraints are)."""
    z = x.reshape(-1)
    return torch.stack([torch.sin(z[0]) * z[1], (z * z).sum(), torch.exp(z[2] - z[0]), z[1] ** 3])


def _fd_jacobian(fn, x, eps=1e-6):
    return np.stack([(fn(x + eps * e) - fn(x - eps * e)) / (2 * eps) for e in np.eye(len(x))], axis=1)


class _NoVmapSquare(torch.autograd.Function):
    """x**2 whose backward leaves torch (``.numpy()``), which a vmap cannot batch."""

    @staticmethod
    def forward(ctx, x):
        ctx.save_for_backward(x)
        return x * x

    @staticmethod
    def backward(ctx, g):
        (x,) = ctx.saved_tensors
        return torch.as_tensor(2.0 * x.detach().numpy() * g.detach().numpy())


def test_torch_jacobian_forms_agree_with_finite_differences():
    from jfto_drake.planning.adapter import TorchJacobian

    x = np.array([0.3, -0.7, 0.2])
    value = lambda xx: _rows_fn(torch.as_tensor(xx)).numpy()  # noqa: E731
    J_fd = _fd_jacobian(value, x)
    stacked = TorchJacobian(_rows_fn, (1, 1, 3))
    rows = TorchJacobian(lambda t: list(_rows_fn(t)), (1, 1, 3))          # the pruned per-row form
    one = TorchJacobian(lambda t: _rows_fn(t)[1:2], (1, 1, 3))
    for jac, sel in ((stacked, slice(None)), (rows, slice(None)), (one, slice(1, 2))):
        v, J = jac(x)
        np.testing.assert_allclose(v, value(x)[sel], rtol=0, atol=0)
        np.testing.assert_allclose(J, J_fd[sel], rtol=1e-7, atol=1e-9)
    assert stacked.batched and stacked.fallback_reason is None
    # the batched backward and the rows form give the same numbers, bit for bit
    np.testing.assert_array_equal(stacked(x)[1], rows(x)[1])
    # an input a row does not use gets a zero column, not an error
    v, J = TorchJacobian(lambda t: torch.stack([t.reshape(-1)[0] * 2.0, t.reshape(-1)[0] ** 2]), (3,))(x)
    np.testing.assert_allclose(J, [[2.0, 0, 0], [2 * x[0], 0, 0]])


def test_torch_jacobian_falls_back_to_rows_where_vmap_cannot_batch():
    from jfto_drake.planning.adapter import TorchJacobian

    fn = lambda t: torch.stack([_NoVmapSquare.apply(t.reshape(-1)).sum(), t.reshape(-1)[0]])  # noqa: E731
    jac = TorchJacobian(fn, (3,))
    x = np.array([0.5, -1.0, 2.0])
    v, J = jac(x)
    np.testing.assert_allclose(v, [x @ x, x[0]])
    np.testing.assert_allclose(J, [2 * x, [1.0, 0, 0]])
    assert not jac.batched and jac.fallback_reason  # says why, and stays on rows
    np.testing.assert_allclose(jac(2 * x)[1], [4 * x, [1.0, 0, 0]])


def test_constraint_on_q0_binds_only_its_variables_and_solves_as_before():
    n_wp, n_j = 5, 2
    lo, hi = -np.ones(n_j), np.ones(n_j)
    target = np.array([0.6, -0.4])
    results = []
    for n_vars in (None, n_j):
        tp = build_trajectory_program(n_wp, lo, hi, v_max=np.full(n_j, 2.0), dt=0.1, q_init=np.zeros((n_wp, n_j)))
        add_cost(tp, torch_value_and_grad(lambda x: torch.sum((x.reshape(n_wp, n_j) - torch.as_tensor(target)) ** 2)),
                 "target")
        # q_0[0] + q_0[1] >= 0.5 (active: the target sums to 0.2)
        if n_vars is None:
            g = lambda x: (np.array([x[0] + x[1]]), np.r_[1.0, 1.0, np.zeros(len(x) - 2)][None])  # noqa: E731
        else:
            g = lambda x: (np.array([x[0] + x[1]]), np.array([[1.0, 1.0]]))  # noqa: E731
        a = add_vector_constraint(tp, g, 1, [0.5], [np.inf], "q0_sum", n_vars=n_vars)
        assert a.n == (n_wp * n_j if n_vars is None else n_j)
        assert len(tp.bindings["q0_sum"].variables()) == a.n
        results.append(solve_program(tp, SnoptCfg()))
    np.testing.assert_allclose(results[0].q, results[1].q, atol=1e-8)
    assert results[1].q[0].sum() == pytest.approx(0.5, abs=1e-7)
    with pytest.raises(ProgramSpecError, match="n_vars"):
        add_vector_constraint(tp, g, 1, [0.5], [np.inf], "bad", n_vars=0)


def test_constraint_on_q0_is_zero_padded_for_a_program_view():
    """A program that is not a TrajectoryProgram (the B-spline view) gets the full-width form."""
    from types import SimpleNamespace

    added = {}
    prog = SimpleNamespace(AddConstraint=lambda ad, lb, ub, v, name: added.setdefault(name, (ad, v)))
    view = SimpleNamespace(q_vars=np.empty((3, 2), dtype=object), prog=prog, bindings={}, constraints=[])
    view.flat_vars = view.q_vars.reshape(-1)
    a = add_vector_constraint(view, lambda x: (np.array([x @ x]), 2 * x[None]), 1, [0.0], [1.0], "q0_norm", n_vars=2)
    assert a.n == 6 and len(added["q0_norm"][1]) == 6
    g, J = a.evaluate(np.arange(6.0))
    np.testing.assert_allclose(g, [1.0])
    np.testing.assert_allclose(J, [[0.0, 2.0, 0, 0, 0, 0]])


def test_snopt_without_its_derivative_check_takes_the_same_steps_one_evaluation_sooner():
    """``SnoptCfg.verify_level`` -1 (the default) skips SNOPT's "cheap" gradient check, one evaluation at
    a perturbed copy of the start: the solution is the same bit for bit and so is every later evaluation;
    only that one entry of the history is missing. Bad levels are refused."""
    n_wp, n_j = 4, 2
    target = np.array([0.3, -0.2])

    def vg(x):
        d = x.reshape(n_wp, n_j) - target
        return float(np.sum(d ** 4) + np.sum(d ** 2) + 0.1 * np.sum(np.sin(3 * d))), \
            (4 * d ** 3 + 2 * d + 0.3 * np.cos(3 * d)).reshape(-1)

    def solve(cfg):
        tp = build_trajectory_program(n_wp, -np.ones(n_j) * 2, np.ones(n_j) * 2, v_max=np.ones(n_j) * 5, dt=0.1,
                                      q_init=np.full((n_wp, n_j), 1.5))
        add_cost(tp, vg, "bowl")
        return solve_program(tp, cfg)

    checked, plain = solve(SnoptCfg(verify_level=0)), solve(SnoptCfg())
    assert SnoptCfg().verify_level == -1
    assert np.array_equal(checked.q, plain.q) and checked.objective == plain.objective
    assert checked.evaluations == plain.evaluations + 1
    hc, hp = [v for _, v in checked.history], [v for _, v in plain.history]
    assert hc[0] == hp[0] and hc[2:] == hp[1:] and hc[1] != hp[1]
    with pytest.raises(ValueError, match="verify_level"):
        SnoptCfg(verify_level=4)


