"""The solver comparison's measure (bench/solver_comparison.py): the iterate recorder keeps what a
solver evaluated, only verified points count, and the three views in closed form."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from jfto_drake.bench import solver_comparison as SC


def _toy_program():
    """min (x0 - 2)^2 + (x1 - 2)^2 s.t. x0 + x1 <= 2: the best feasible objective is 2 at (1, 1),
    the unconstrained minimum 0 at (2, 2) is infeasible. Variables as a (2, 1) "trajectory"."""
    from pydrake.solvers import MathematicalProgram

    prog = MathematicalProgram()
    q = prog.NewContinuousVariables(2, 1, "q")
    x = q.reshape(-1)
    prog.AddQuadraticCost(2 * np.eye(2), np.array([-4.0, -4.0]), 8.0, x)
    prog.AddLinearConstraint(np.ones((1, 2)), np.array([-np.inf]), np.array([2.0]), x)
    return SimpleNamespace(prog=prog, q_vars=q, flat_vars=x)


def _toy_objective(Q):
    return ((Q.reshape(len(Q), -1) - 2.0) ** 2).sum(1)


def _toy_feasible(q):
    return float(q.sum()) <= 2.0 + 1e-6


def test_recorder_keeps_only_verified_iterates_on_a_closed_form_problem():
    from pydrake.solvers import SnoptSolver

    tp = _toy_program()
    rec = SC.DrakeIterateRecorder()
    rec.attach(tp, start_index=0, offset_s=0.5)
    rec.begin()
    x0 = np.array([0.0, 0.0])
    r = SnoptSolver().Solve(tp.prog, x0, None)
    assert r.is_success()
    log = rec.log("snopt", 1.0, ["ok"])
    # every evaluated point is recorded, the start first, stamped after the offset
    assert len(log.t_s) >= 2 and np.allclose(log.q[0].reshape(-1), x0) and log.t_s[0] >= 0.5
    assert np.all(np.diff(log.t_s) >= 0) and log.q.shape[1:] == (2, 1)
    # a planted infeasible iterate, earlier and better than anything feasible: (2, 2), objective 0
    t = np.concatenate([[0.0], log.t_s])
    Q = np.concatenate([np.full((1, 2, 1), 2.0), log.q])
    J = _toy_objective(Q)
    jl = SC.JudgedLog(t, J, lambda i: _toy_feasible(Q[i]))
    assert J[0] == 0.0 and not jl.ok(0)
    assert jl.best_within(np.inf) == pytest.approx(2.0, abs=1e-6)   # the known best feasible objective
    assert jl.first_verified_s() == pytest.approx(log.t_s[0])       # the start, not the planted point
    assert jl.best_within(0.25) is None                              # only the planted point is that early
    assert jl.time_to(2.0 + 1e-4) is not None and jl.time_to(1.0) is None
    # without the verification the planted point would have won: the measure is the verified one
    assert J.min() == 0.0


def test_judged_log_memoises_prefilters_and_caps():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    J = np.array([5.0, 4.0, np.nan, 1.0])
    calls = []

    def verify(i):
        calls.append(i)
        return i != 3

    jl = SC.JudgedLog(t, J, verify, prefilter=lambda i: i != 1, max_verifications=2)
    assert jl.best_within(np.inf) == 5.0   # 3 fails the verification, 1 the prefilter, 2 is not finite
    assert jl.best_within(np.inf) == 5.0 and calls == [3, 0]
    assert jl.first_verified_s() == 0.0 and jl.verifications == 2 and not jl.capped
    jl2 = SC.JudgedLog(t, np.array([4.0, 3.0, 2.0, 1.0]), lambda i: False, max_verifications=2)
    assert jl2.best_within(np.inf) is None and jl2.capped and jl2.verifications == 2


def test_limits_prefilter_is_the_verifications_limit_test():
    from jfto_drake.planning.verify import VerifyCfg, joint_limit_violation, max_velocity_ratio

    rng = np.random.default_rng(0)
    lo, hi, vmax, dt, vc = -np.ones(3), np.ones(3), np.full(3, 2.0), 0.1, VerifyCfg()
    Q = rng.uniform(-1.05, 1.05, (200, 5, 3)) * rng.uniform(0.0, 1.0, (200, 1, 1))
    got = SC.limits_prefilter(Q, lo, hi, vmax, dt, vc)
    want = [joint_limit_violation(q, lo, hi) <= vc.joint_tol_rad and max_velocity_ratio(q, vmax, dt) <= 1 + vc.velocity_tol
            for q in Q]
    assert got.tolist() == want and 0 < got.sum() < len(Q)


def test_adam_records_the_start_and_every_step():
    import torch

    from jfto_drake.planning.adam import AdamCfg, solve_adam

    pts = []
    q0 = np.zeros((2, 4, 1))
    r = solve_adam(lambda q: -((q - 0.3) ** 2).sum(dim=(1, 2)), q0, -np.ones(1), np.ones(1), None, 0.1,
                   AdamCfg(iterations=7, patience=100), record=lambda t, q: pts.append((t, q)))
    assert len(pts) == r.iterations + 1 == 8 and pts[0][0] == 0.0 and torch.equal(pts[0][1], torch.zeros(2, 4, 1))
    assert all(pts[k][0] <= pts[k + 1][0] for k in range(7)) and pts[-1][1].shape == (2, 4, 1)
    assert not torch.equal(pts[1][1], pts[0][1])  # a step's iterate, a copy, not the tensor Adam moves on
    r2 = solve_adam(lambda q: -((q - 0.3) ** 2).sum(dim=(1, 2)), q0, -np.ones(1), np.ones(1), None, 0.1,
                    AdamCfg(iterations=10 ** 6, patience=10 ** 6, time_limit_s=0.05))
    assert r2.iterations < 10 ** 6 and r2.status.value == "limit" and r2.solve_s < 5.0


def test_performance_profile_on_a_hand_made_table():
    # 5 problems; a's and b's times; floor 0.01 s: problem 4 compares 0.01 with 0.02; nobody solves 5
    times = {"a": [1.0, 2.0, None, 0.001, None], "b": [2.0, 1.0, 4.0, 0.02, None]}
    prof = SC.performance_profile(times, taus=(1.0, 2.0, 4.0), floor_s=0.01)
    # ratios a: 1, 2, inf, 1, inf; b: 2, 1, 1, 2, inf
    assert prof["a"] == pytest.approx([2 / 5, 3 / 5, 3 / 5])
    assert prof["b"] == pytest.approx([2 / 5, 4 / 5, 4 / 5])
    with pytest.raises(ValueError, match="every solver"):
        SC.performance_profile({"a": [1.0], "b": [1.0, 2.0]})


def _rec(task, seed, f_star, per):
    return {"task": task, "seed": seed, "f_star": f_star, "solved_target": SC.solved_target(f_star), "solvers": per}


def test_comparison_summary_and_tables_in_closed_form():
    def s(first, b, solved):
        return {"first_verified_s": first, "best_within": {str(k): v for k, v in zip(SC.BUDGETS_S, b)},
                "t_solved_s": solved}

    probs = [_rec("cup", 0, -10.0, {"snopt": s(0.05, [-9.0, -9.5, -10.0, -10.0], 0.8),
                                    "adam": s(0.01, [-8.0, -8.0, -9.0, -9.9], 2.9)}),
             _rec("saw", 0, -5.0, {"snopt": s(None, [None, None, None, None], None),
                                   "adam": s(0.2, [None, -4.0, -5.0, -5.0], 0.9)}),
             {"task": "drill", "seed": 0, "error": "RuntimeError: planted"}]
    out = SC.comparison_summary(probs, solvers=("snopt", "adam"))
    assert out["n_problems"] == 2 and out["errors"] == ["RuntimeError: planted"]
    assert out["first_verified"]["snopt"] == {"median_s": 0.05, "n": 1, "of": 2, "median_all_s": np.inf}
    assert out["first_verified"]["adam"]["median_s"] == pytest.approx(0.105)
    assert out["budgets"]["snopt"]["0.1"] == {"n": 1, "of": 2, "median_gap": pytest.approx(1.0)}
    assert out["budgets"]["adam"]["1.0"] == {"n": 2, "of": 2, "median_gap": pytest.approx(0.5)}   # gaps 1 and 0
    # profile: cup snopt 0.8 vs adam 2.9 (ratio 3.625); saw only adam
    assert out["profile"]["snopt"] == pytest.approx([0.5, 0.5, 0.5, 0.5, 0.5])
    assert out["profile"]["adam"] == pytest.approx([0.5, 0.5, 1.0, 1.0, 1.0])
    assert out["profile_curve"]["rho_adam"][-1] == 1.0 and len(out["profile_curve"]["tau"]) == 81
    md = SC.comparison_markdown(out)
    assert "| snopt | 0.050 | 1/2 | - |" in md and "| adam | 1/2, 2.000 | 2/2, 1.500 | 2/2, 0.500 | 2/2, 0.050 |" in md
    assert "| adam | 0.50 | 0.50 | 1.00 | 1.00 | 1.00 |" in md and "1 problems failed to run" in md
    assert out["cap_s"] is None and "| solver | 0.1 s | 0.3 s | 1 s | 3 s |" in md
    capped = SC.comparison_summary([dict(p, cap_s=2.0) for p in probs[:2]], solvers=("snopt", "adam"))
    assert capped["cap_s"] == 2.0 and "| 1 s | 3 s (past the 2 s cap) |" in SC.comparison_markdown(capped)


def test_problem_record_targets_the_best_verified_objective():
    t = np.array([0.1, 0.2, 0.3])
    a = SC.JudgedLog(t, np.array([-1.0, -5.0, -10.0]), lambda i: True)
    b = SC.JudgedLog(t, np.array([-2.0, -9.95, -20.0]), lambda i: i != 2)   # -20 is not verified
    logs = {k: SC.IterateLog(k, t, np.zeros((3, 1, 1)), np.zeros(3, int), 0.3) for k in "ab"}
    rec = SC.problem_record({"a": a, "b": b}, logs, budgets=(0.15, 1.0))
    assert rec["f_star"] == -10.0 and rec["solved_target"] == pytest.approx(-9.9)
    assert rec["solvers"]["a"]["t_solved_s"] == pytest.approx(0.3)
    assert rec["solvers"]["b"]["t_solved_s"] == pytest.approx(0.2) and rec["solvers"]["b"]["best_verified"] == -9.95
    assert rec["solvers"]["b"]["best_within"] == {"0.15": -2.0, "1.0": -9.95}
    log = SC.IterateLog("a", t, np.zeros((3, 1, 1)), np.arange(3), 0.3).until(0.25)
    assert log.t_s.tolist() == [0.1, 0.2] and log.start.tolist() == [0, 1]


def test_run_problem_on_the_toy_task_counts_only_verified_points():
    """SNOPT and Adam on the toy arm from the same two starts, the first of which the geometric grasp
    check rejects: Adam's batch holds the second (verified) at t = 0, SNOPT must move off the first;
    every view is bounded by the verified start and by the best verified objective f*."""
    import torch

    from jfto_drake.planning.planner import PlannerCfg, plan_verifier
    from test_planning_pipeline import _starts, floor_checker, make_toy_context

    ctx, q_star, X_OG_true = make_toy_context()
    starts = _starts(q_star, X_OG_true)
    checker = floor_checker(ctx.piper)
    check = plan_verifier(ctx, PlannerCfg(grasp_geometry="never"), checker)
    assert [bool(check(s.q, 0).success) for s in starts] == [False, True]
    rec = SC.run_problem(ctx, "toy", 0, solvers=("snopt", "adam"), n_starts=2, cap_s=5.0, starts=starts,
                         path_checker=checker)
    obj = ctx.objective("joint", ref_demo=0)
    with torch.no_grad():
        J0 = -obj.score(torch.as_tensor(np.stack([s.q for s in starts]))).numpy()
    a, s = rec["solvers"]["adam"], rec["solvers"]["snopt"]
    assert a["first_verified_s"] == 0.0 and a["best_within"]["0.1"] <= J0[1] + 1e-9
    assert s["first_verified_s"] is not None and s["first_verified_s"] > 0.0
    assert rec["f_star"] == min(s["best_verified"], a["best_verified"]) and rec["f_star"] < J0[1]
    assert rec["solved_target"] == pytest.approx(rec["f_star"] + 0.01 * max(1.0, abs(rec["f_star"])))
    assert rec["n_starts"] == 2 and rec["demo"] == 0 and "SnoptCfg(" in rec["settings"]["snopt"]
    assert any(d["t_solved_s"] is not None for d in (a, s))
    for d in (a, s):
        assert not d["verification_capped"] and d["points"] > 2
        vals = [v for v in d["best_within"].values() if v is not None]   # budgets in increasing order
        assert all(x >= y - 1e-12 for x, y in zip(vals, vals[1:])) and min(vals) >= rec["f_star"] - 1e-12
