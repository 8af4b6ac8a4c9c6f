"""The planning pipeline (starts, methods, verification, metrics, report) on a toy arm.

Stand-ins (tests only) with the contracts' signatures: the toy POE arm of
``test_planning_objective`` wrapped as a ``Piper`` (damped least-squares IK), a
Gaussian density, a quadratic grasp score and feasibility, the floor as the scene.
"""
from __future__ import annotations

import functools
import json

import numpy as np
import pytest
import torch

from jfto_drake.data.demoset import DemoSet, Demonstration
from jfto_drake.geometry import lie_torch as GT
from jfto_drake.planning.planner import PlannerCfg, plan, worse_status
from jfto_drake.planning.solvers import SolveStatus
from jfto_drake.planning.problem import PlanningContext, ProblemCfg
from jfto_drake.planning.starts import Start, make_starts
from jfto_drake.planning.report import build_report, write_outputs
from jfto_drake.planning.verify import (GraspCheck, PathCheck, VerifyCfg, executed_object_trajectory,
                                        trajectory_errors, verify_plan)

from test_planning_objective import ToyFK, floor_collision_score, make_gaussian_log_prob


class ToyPiper:
    """The toy arm with the robot contract's planning-side methods."""

    def __init__(self):
        self.fk = ToyFK()
        self.q_lower, self.q_upper, self.v_max = self.fk.q_lower, self.fk.q_upper, self.fk.v_max
        self.q_home = np.zeros(6)

    def X_WG_batch(self, q):
        with torch.no_grad():
            return self.fk.X_WG(torch.as_tensor(np.asarray(q, float))).numpy()

    def ik(self, X_WG_target, q_init=None, pos_tol=5e-3, rot_tol=0.05):
        q = torch.tensor(self.q_home if q_init is None else q_init, dtype=torch.float64)
        Xt = torch.as_tensor(X_WG_target, dtype=torch.float64)
        err = lambda qq: GT.se3_log(GT.se3_inverse(self.fk.X_WG(qq[None])[0]) @ Xt)  # noqa: E731
        for _ in range(8):  # Gauss-Newton, forward-mode Jacobian
            J = torch.func.jacfwd(err)(q)
            dq = -torch.linalg.solve(J.T @ J + 1e-6 * torch.eye(6, dtype=torch.float64), J.T @ err(q))
            q = (q + dq).clamp(torch.as_tensor(self.q_lower), torch.as_tensor(self.q_upper))
        X = self.fk.X_WG(q[None])[0]
        ok = bool((X[:3, 3] - Xt[:3, 3]).norm() < pos_tol and GT.rotation_angle(X[:3, :3], Xt[:3, :3]) < rot_tol)
        return q.numpy(), ok


class ToyDensity:
    def __init__(self, X_WO_modes):
        self._lp = make_gaussian_log_prob(torch.as_tensor(X_WO_modes), sigma_p=0.02)

    def log_prob_torch(self, X, s):
        return self._lp(X, s)

    def log_prob(self, X, s, exact=False):
        with torch.no_grad():
            return self._lp(torch.as_tensor(X), torch.as_tensor(s)).numpy()


class ToyGrasp:
    """Feasible within 3 cm of the grasp the demonstrations were made with."""

    def __init__(self, X_OG_true):
        self.p = np.asarray(X_OG_true)[:3, 3]

    def feasibility(self, X_OG):
        return np.exp(-np.sum((np.asarray(X_OG)[:, :3, 3] - self.p) ** 2, -1) / (2 * 0.03**2))


def _toy_grasp_check(X_OG, p):
    """Stand-in geometric check: valid within 3 cm of the demonstrated grasp."""
    d = float(np.linalg.norm(np.asarray(X_OG)[:3, 3] - p))
    return GraspCheck(valid=d <= 0.03, failed_tests=[] if d <= 0.03 else ["off_centre"], grasp_to_object_m=d)


def _toy_grasp_score(X_OG, p):
    return -((X_OG[:, :3, 3] - torch.as_tensor(p)) ** 2).sum(-1) / 0.03**2


def make_toy_context():
    """(context, q_star, X_OG_true) of the toy task; module-level so worker processes can build it."""
    piper = ToyPiper()
    fk = piper.fk
    T1 = 9
    s = torch.linspace(0, 1, T1, dtype=torch.float64)
    q_star = torch.stack([0.3 * s, -0.2 - 0.3 * s, -0.4 + 0.2 * s, 0.1 * s, 0.5 - 0.4 * s, 0.2 * s], dim=1)
    X_OG_true = GT.make_pose(GT.so3_exp(torch.tensor([0.1, 0.2, 0.0], dtype=torch.float64)),
                             torch.tensor([0.0, 0.02, -0.05], dtype=torch.float64))
    X_WO = (fk.X_WG(q_star) @ GT.se3_inverse(X_OG_true)).numpy()
    demo = Demonstration(t=np.linspace(0, 4.0, T1), X_WO=X_WO, X_WH=X_WO[0] @ X_OG_true.numpy(), name="d0")
    rng = np.random.default_rng(0)
    obj_pts = rng.normal(scale=0.02, size=(50, 3))
    floor = np.c_[rng.uniform(-0.5, 0.8, size=(400, 2)), np.zeros(400)]
    demos = DemoSet([demo], obj_pts, floor)
    X_OG_h = X_OG_true.numpy()[None]
    gm = ToyGrasp(X_OG_true.numpy())

    grasp_score = functools.partial(_toy_grasp_score, p=gm.p)

    ctx = PlanningContext(demos=demos, piper=piper, fk=fk, density=ToyDensity(X_WO[None]), grasp_model=gm,
                          field=None, X_OG_human=X_OG_h, cfg=ProblemCfg(n_waypoints=T1, n_object_points=8),
                          X_OG_candidates=np.stack([X_OG_h[0], X_OG_h[0] @ GT.se3_exp(torch.tensor(
                              [0.01, 0, 0, 0, 0, 0.1], dtype=torch.float64)).numpy()]),
                          grasp_score_fn=grasp_score, collision_score_fn=floor_collision_score,
                          grasp_check_fn=functools.partial(_toy_grasp_check, p=gm.p))
    return ctx, q_star.numpy(), X_OG_true.numpy()


def toy_context_factory():
    return make_toy_context()[0]


@pytest.fixture(scope="module")
def toy_ctx():
    return make_toy_context()


def floor_checker(piper, interp=10):
    """Dense-path floor check on the toy arm: spheres must stay above z = 0."""

    def check(q, X_OG):
        q = np.asarray(q)
        a = np.linspace(0, 1, interp, endpoint=False)
        dense = np.concatenate([q[:-1, None] * (1 - a[:, None]) + q[1:, None] * a[:, None]
                                for _ in [0]], axis=0).reshape(-1, q.shape[1])
        dense = np.vstack([dense, q[-1:]])
        with torch.no_grad():
            c = piper.fk.sphere_centers_W(torch.as_tensor(dense)).numpy()
        clear = c[..., 2] - piper.fk.radii.numpy()
        k = np.unravel_index(np.argmin(clear), clear.shape)
        return PathCheck(float(clear.min()), bool(clear.min() < 0), False, f"sample {k[0]} sphere {k[1]}")

    return check


def _starts(q_star, X_OG, n=2):
    rng = np.random.default_rng(3)
    return [Start(q=q_star + rng.normal(scale=0.03, size=q_star.shape), X_OG=X_OG, demo=0, grasp_index=i,
                  reached=np.ones(len(q_star), bool)) for i in range(n)]


def test_make_starts_follows_the_demonstration(toy_ctx):
    ctx, q_star, X_OG_true = toy_ctx
    starts = make_starts(ctx.piper, ctx.X_WO_demos, X_OG_true[None], n_starts=1)
    assert len(starts) == 1 and starts[0].reach_fraction == 1.0
    X_WG = ctx.piper.X_WG_batch(starts[0].q)
    np.testing.assert_allclose(X_WG[:, :3, 3], (ctx.X_WO_demos[0] @ X_OG_true)[:, :3, 3], atol=5e-3)


@pytest.mark.parametrize("method", ["joint", "sequential", "distance"])
def test_methods_run_and_verify(toy_ctx, method):
    ctx, q_star, X_OG_true = toy_ctx
    res = plan(ctx, PlannerCfg(method=method, n_starts=2, stop_at_first_verified=False),
               path_checker=floor_checker(ctx.piper), starts=_starts(q_star, X_OG_true))
    assert len(res.candidates) == 2
    assert res.success, res.best.verification.failures
    # sequential: the grasp chosen alone (stage 1) need not suit the motion; it still tracks the demo
    assert res.metrics["avg_dist_diff_m"] < (0.06 if method == "sequential" else 0.01)
    assert res.metrics["avg_rot_diff_rad"] < (0.3 if method == "sequential" else 0.05)
    assert res.metrics["closest_demonstration"] == 0
    # the executed object starts exactly at the demonstrated start
    np.testing.assert_allclose(res.X_WO[0], ctx.X_WO_demos[0, 0], atol=1e-9)
    assert isinstance(res.best.status, SolveStatus)
    assert res.best.solver_status.startswith(res.best.status.value)
    if method == "sequential":  # two solves: the note names each stage's own status
        stage1, stage2 = res.best.note.split("; stage2 ")
        assert stage1.startswith("stage1 ")
        st = [SolveStatus(stage1.split(" ")[1]), SolveStatus(stage2.split(" ")[0])]
        assert res.best.status == worse_status(*st)


def test_serial_plan_stops_at_the_first_verified_start(toy_ctx):
    """Default in-process planning: starts in rank order, the first verified one wins."""
    ctx, q_star, X_OG_true = toy_ctx
    res = plan(ctx, PlannerCfg(method="joint", n_starts=2), path_checker=floor_checker(ctx.piper),
               starts=_starts(q_star, X_OG_true))
    assert res.success and len(res.candidates) == 1 and res.best.start_index == 0
    assert res.best.verification is not None and res.best.verification.success


def test_serial_plan_goes_on_past_a_verified_plan_that_lost_against_its_start(toy_ctx, monkeypatch):
    """Planted objectives over real toy solves: a verified plan more than ``first_verified_max_loss``
    (5%) above its own start's objective does not end the loop; the next start is solved and the best
    verified objective wins; the first plan that did not lose ends it; None keeps the old rule."""
    from jfto_drake.planning import planner as PL

    ctx, q_star, X_OG_true = toy_ctx
    real = PL.solve_start
    planted = {0: (-10.0, -8.0), 1: (-10.0, -9.8), 2: (-10.0, -12.0), 3: (-10.0, -13.0)}  # start, final

    def fake(ctx_, cfg_, start, index):
        c = real(ctx_, cfg_, start, index)
        v0, v = planted[index]
        c.history, c.objective = [(0.0, v0), (0.1, v)], v
        return c

    monkeypatch.setattr(PL, "solve_start", fake)
    kw = dict(path_checker=floor_checker(ctx.piper), starts=_starts(q_star, X_OG_true, n=4))
    res = plan(ctx, PlannerCfg(method="joint", n_starts=4), **kw)
    # start 0 lost 20% (goes on), start 1 lost 2% (ends the loop): the better of the two wins
    assert res.success and len(res.candidates) == 2 and res.best.start_index == 1
    res = plan(ctx, PlannerCfg(method="joint", n_starts=4, first_verified_max_loss=None), **kw)
    assert len(res.candidates) == 1 and res.best.start_index == 0
    planted[1] = (-10.0, -7.0)  # lost too, and worse than start 0: start 2 is solved and ends it
    res = plan(ctx, PlannerCfg(method="joint", n_starts=4), **kw)
    assert len(res.candidates) == 3 and res.best.start_index == 2
    with pytest.raises(Exception, match="first_verified_max_loss"):
        PlannerCfg(first_verified_max_loss=-0.1)
    assert not PL.lost_against_start(res.best, 0.05) and PL.lost_against_start(res.candidates[0], 0.05)


def test_a_solver_returning_nan_joints_is_reported_not_verified(toy_ctx, monkeypatch):
    """Planted: the solver hands back NaN joints (NLopt's SLSQP did on four benchmark tasks). The
    plan does not raise; the start is kept in their place, marked, never verified, success False."""
    from jfto_drake.planning import solvers as S

    class NanResult:
        def __init__(self, r):
            self._r = r

        def GetSolution(self, v):
            return np.full(np.shape(self._r.GetSolution(v)), np.nan)

        def __getattr__(self, name):
            return getattr(self._r, name)

    real = S.SnoptSolver

    class NanSnopt(real):
        def Solve(self, *a, **k):
            return NanResult(super().Solve(*a, **k))

    monkeypatch.setattr(S, "SnoptSolver", NanSnopt)
    ctx, q_star, X_OG_true = toy_ctx
    starts = _starts(q_star, X_OG_true)
    res = plan(ctx, PlannerCfg(method="joint", n_starts=2), path_checker=floor_checker(ctx.piper), starts=starts)
    assert not res.success and len(res.candidates) == 2
    for c, s in zip(res.candidates, starts):
        assert c.status == S.SolveStatus.NONFINITE and not c.solver_success and c.objective == np.inf
        np.testing.assert_allclose(c.q, np.clip(s.q, ctx.piper.q_lower, ctx.piper.q_upper))  # the start, finite
        assert not c.verification.success
        assert any("non-finite joints" in f for f in c.verification.failures)
    assert np.all(np.isfinite(res.q)) and np.isfinite(res.metrics["avg_dist_diff_m"])


def test_adam_solver_runs_the_same_objective(toy_ctx):
    ctx, q_star, X_OG_true = toy_ctx
    res = plan(ctx, PlannerCfg(method="joint", solver="adam", n_starts=2), path_checker=floor_checker(ctx.piper),
               starts=_starts(q_star, X_OG_true))
    assert res.success, res.best.verification.failures
    assert res.metrics["avg_dist_diff_m"] < 0.02
    # the reported objective is the cost the Drake programs minimise (``flat_cost``), evaluated
    # afresh on the returned joints by a new objective
    obj = ctx.objective("joint", ref_demo=res.best.demo)
    x = np.asarray(res.q, float).reshape(-1)
    assert res.best.objective == pytest.approx(obj.flat_cost()(x)[0], rel=1e-9, abs=1e-12)
    # its S_T part recomputed apart from the objective's code: the grasp the arm holds at q_0, the
    # object it carries by the toy arm's numpy FK, the density's numpy log p on the phase grid
    X_WG = ctx.piper.X_WG_batch(res.q)
    X_OG = np.linalg.inv(ctx.X_WO_demos[res.best.demo, 0]) @ X_WG[0]
    X_WO = X_WG @ np.linalg.inv(X_OG)
    S_T = float(np.mean(ctx.density.log_prob(X_WO, np.linspace(0.0, 1.0, len(res.q)))))
    assert obj.evaluate_numpy(res.q)["S_T"] == pytest.approx(S_T, rel=1e-9, abs=1e-12)
    # Adam improved on its start
    start = _starts(q_star, X_OG_true)[res.best.start_index]
    assert res.best.objective < obj.flat_cost()(np.asarray(start.q, float).reshape(-1))[0] - 1e-3

def test_verification_rejects_planted_faults(toy_ctx):
    ctx, q_star, X_OG_true = toy_ctx
    lo, hi, vm = ctx.piper.q_lower, ctx.piper.q_upper, ctx.piper.v_max
    checker = floor_checker(ctx.piper)
    gc = ctx.grasp_checker()
    ok = verify_plan(q_star, X_OG_true, lo, hi, vm, ctx.dt, checker, lambda X: 1.0, grasp_check=gc)
    assert ok.success and ok.failures == [] and ok.grasp_valid
    # without a geometric grasp check the grasp is unverified: no success
    v = verify_plan(q_star, X_OG_true, lo, hi, vm, ctx.dt, checker, lambda X: 1.0)
    assert not v.success and any("grasp not checked" in f for f in v.failures)
    # planted collision: the shoulder driven down so the arm goes through the floor mid-path
    q_bad = q_star.copy()
    q_bad[4:6, 1] = 2.2
    q_bad[3, 1] = 1.6
    q_bad[6, 1] = 1.6
    v = verify_plan(q_bad, X_OG_true, lo, hi, np.full(6, 100.0), ctx.dt, checker, lambda X: 1.0, grasp_check=gc)
    assert not v.success and v.in_collision and v.min_clearance_m < 0
    assert any("collision" in f for f in v.failures)
    # planted joint-limit, velocity and grasp faults
    q_lim = q_star.copy()
    q_lim[2, 0] = hi[0] + 0.1
    v = verify_plan(q_lim, X_OG_true, lo, hi, vm, ctx.dt, checker, lambda X: 0.2, grasp_check=gc)
    assert not v.success and v.joint_limit_violation_rad == pytest.approx(0.1)
    assert any("velocity" in f for f in v.failures) and any("grasp rejected" in f for f in v.failures)
    v = verify_plan(np.full_like(q_star, np.nan), X_OG_true, lo, hi, vm, ctx.dt, checker, lambda X: 1.0,
                    grasp_check=gc)
    assert not v.success
    # planted grasp fault: the classifier accepts a grasp 0.2 m off; the geometric check does not
    X_far = X_OG_true.copy()
    X_far[:3, 3] += [0.2, 0.0, 0.0]
    v = verify_plan(q_star, X_far, lo, hi, vm, ctx.dt, checker, lambda X: 1.0, grasp_check=gc)
    assert not v.success and not v.grasp_valid and any("grasp" in f for f in v.failures)


def test_trajectory_errors_closed_form():
    X = np.tile(np.eye(4), (5, 1, 1))
    d0 = X.copy()
    d0[:, 0, 3] += 0.03                       # 3 cm off
    d1 = X.copy()
    c, s_ = np.cos(0.2), np.sin(0.2)
    d1[:, :3, :3] = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])  # 0.2 rad off
    e = trajectory_errors(X, np.stack([d0, d1]))
    assert e["per_demo_dist_m"] == pytest.approx([0.03, 0.0])
    assert e["per_demo_rot_rad"] == pytest.approx([0.0, 0.2])
    assert e["closest_demonstration"] == 0 and e["avg_dist_diff_m"] == pytest.approx(0.03)


def test_report_has_architecture_fields(toy_ctx, tmp_path):
    ctx, q_star, X_OG_true = toy_ctx
    res = plan(ctx, PlannerCfg(method="joint", n_starts=1), path_checker=floor_checker(ctx.piper),
               starts=_starts(q_star, X_OG_true, 1))
    rep = build_report(res, "toy", "joint", "snopt", 0)
    paths = write_outputs(tmp_path, rep, res)
    back = json.loads(paths["report"].read_text())
    for k in ("task", "method", "solver", "seed", "success", "solver_status", "metrics", "timing", "versions"):
        assert k in back
    for k in ("avg_dist_diff_m", "avg_rot_diff_rad", "avg_log_density", "grasp_feasibility",
              "grasp_human_distance", "collision_score", "min_clearance_m", "joint_limit_violation_rad",
              "follows_demonstration", "closest_demonstration"):
        assert k in back["metrics"], k
    for k in ("total_s", "solve_s", "cost_evaluations"):
        assert k in back["timing"]
    assert back["timing"]["cost_evaluations"] == res.best.evaluations > 0
    assert back["metrics"]["grasp_valid"] is True
    assert back["metrics"]["grasp_to_object_m"] == pytest.approx(
        np.linalg.norm(res.X_OG[:3, 3] - X_OG_true[:3, 3]))  # the stand-in's distance
    z = np.load(paths["plan"])
    np.testing.assert_array_equal(z["q"], res.q)
    np.testing.assert_allclose(z["phase"], ctx.phase)
    assert float(z["opening"]) == ctx.opening
    assert z["X_WO"].shape == (9, 4, 4) and z["X_OG"].shape == (4, 4)


@pytest.mark.slow
def test_parallel_workers_give_the_serial_result(toy_ctx):
    """Local spawn processes solve the same starts as in-process (Ray: tests/test_planning_ray.py)."""
    from jfto_drake.planning.planner import _solve_all

    ctx, q_star, X_OG_true = toy_ctx
    starts = _starts(q_star, X_OG_true, 2)
    serial = _solve_all(ctx, PlannerCfg(n_starts=2, workers=1), starts, None, None)
    pool = _solve_all(ctx, PlannerCfg(n_starts=2, workers=2), starts, toy_context_factory, None)
    for a, b in zip(serial, pool):
        np.testing.assert_allclose(a.q, b.q, atol=1e-9)
        assert a.objective == pytest.approx(b.objective, rel=1e-9)


def test_planner_cfg_rejects_impossible_settings():
    from jfto_drake.errors import JftoError

    with pytest.raises(JftoError, match="sequential baseline runs with a Drake solver"):
        PlannerCfg(method="sequential", solver="adam")
    with pytest.raises(JftoError, match="method must be one of"):
        PlannerCfg(method="mean")


@pytest.mark.parametrize("method,sequential_grasp,expected", [
    ("sequential", "t0", "t0"), ("sequential", "trajectory", "trajectory"), ("joint", "t0", "trajectory")])
def test_sequential_baseline_ranks_its_grasps_at_t0(toy_ctx, monkeypatch, method, sequential_grasp, expected):
    """Only the sequential baseline (by default) ranks its grasps by what is known at t = 0."""
    import jfto_drake.planning.planner as P

    ctx, q_star, X_OG_true = toy_ctx
    seen = []

    def fake_make_starts(*args, rank_by="trajectory", **kw):
        seen.append(rank_by)
        return _starts(q_star, X_OG_true)

    monkeypatch.setattr(P, "make_starts", fake_make_starts)
    P.initial_guesses(ctx, PlannerCfg(method=method, sequential_grasp=sequential_grasp))
    assert seen == [expected]
    from jfto_drake.errors import JftoError

    with pytest.raises(JftoError, match="sequential_grasp"):
        PlannerCfg(method="sequential", sequential_grasp="reach")


@pytest.mark.parametrize("target", ["reference", "all"])
def test_sequential_baseline_hands_its_target_to_stage_two(toy_ctx, monkeypatch, target):
    """``PlannerCfg.sequential_target`` reaches the second stage's objective (and only it)."""
    ctx, q_star, X_OG_true = toy_ctx
    seen = []
    real = type(ctx).objective

    def spy(self, method, ref_demo=0, stage=None, stage2_demos="reference"):
        seen.append((method, stage, stage2_demos))
        return real(self, method, ref_demo=ref_demo, stage=stage, stage2_demos=stage2_demos)

    monkeypatch.setattr(type(ctx), "objective", spy)
    from jfto_drake.planning.planner import solve_start

    solve_start(ctx, PlannerCfg(method="sequential", sequential_target=target), _starts(q_star, X_OG_true, 1)[0], 0)
    assert ("sequential", 1, "reference") in seen and ("sequential", 2, target) in seen
    from jfto_drake.errors import JftoError

    with pytest.raises(JftoError, match="sequential_target"):
        PlannerCfg(method="sequential", sequential_target="nearest")


def test_verification_rejects_a_plan_that_does_not_reach_the_demonstrated_motion(toy_ctx):
    """Planted fault: the plan is feasible, but from some phase on every demonstration lies
    farther than ``reach_tol_m`` from the carried object (a grasp that cannot follow, a task
    out of reach): the plan fails and the phases are named. Closed form on a straight line."""
    from jfto_drake.planning.verify import unreached_phases

    ctx, q_star, X_OG_true = toy_ctx
    lo, hi, vm = ctx.piper.q_lower, ctx.piper.q_upper, ctx.piper.v_max
    checker, gc = floor_checker(ctx.piper), ctx.grasp_checker()
    X_WG = np.asarray(ctx.piper.X_WG_batch(q_star))
    X_OG, X_WO = executed_object_trajectory(X_WG, ctx.X_WO_demos[0, 0])
    n = len(X_WO)
    args = (q_star, X_OG, lo, hi, vm, ctx.dt, checker, lambda X: 1.0)
    ok = verify_plan(*args, grasp_check=gc, X_WO_exec=X_WO, X_WO_demos=ctx.X_WO_demos, phase=ctx.phase)
    assert ok.success and ok.unreached_phases == [] and ok.max_phase_dist_m < 0.02, ok.failures
    # demonstrations moved away linearly in phase: 0 at the start, 0.3 m at the end, so the
    # phases past 1/3 (distance > 0.10 m) are unreached
    demos = np.array(ctx.X_WO_demos, float)
    shift = 0.3 * np.arange(n) / (n - 1)
    far_demos = demos.copy()
    far_demos[:, :, 1, 3] += shift[None, :]
    d_expected = np.linalg.norm(far_demos[:, :, :3, 3] - X_WO[None, :, :3, 3], axis=-1).min(0)
    v = verify_plan(*args, grasp_check=gc, X_WO_exec=X_WO, X_WO_demos=far_demos, phase=ctx.phase)
    expected = [float(ctx.phase[t]) for t in np.flatnonzero(d_expected > 0.10)]
    assert not v.success and len(expected) > 0 and v.unreached_phases == expected
    assert v.max_phase_dist_m == pytest.approx(d_expected.max(), abs=1e-12)
    assert abs(v.max_phase_dist_m - 0.3) < 0.05
    assert any("does not follow the demonstrations" in f for f in v.failures)
    # every other check still passes: the reach check alone failed the plan
    assert len(v.failures) == 1 and v.grasp_valid and not v.in_collision
    # a wider tolerance or the check switched off accepts it
    wide = verify_plan(*args, VerifyCfg(reach_tol_m=0.5), grasp_check=gc, X_WO_exec=X_WO, X_WO_demos=far_demos)
    off = verify_plan(*args, VerifyCfg(reach_tol_m=None), grasp_check=gc, X_WO_exec=X_WO, X_WO_demos=far_demos)
    assert wide.success and off.success and off.unreached_phases == []
    # the nearest demonstration counts, per phase: one demonstration left in place suffices
    far_demos[0] = demos[0]
    assert unreached_phases(X_WO, far_demos, ctx.phase, 0.10)[0] == []
    with pytest.raises(ValueError, match="phase grid|one entry per waypoint|must be"):
        unreached_phases(X_WO, demos[:, :-1], None, 0.1)


def test_planner_fails_a_plan_whose_grasp_cannot_follow_the_demonstrations(toy_ctx):
    """End to end through ``plan``: the toy objective still pulls the object along its own
    motion, but the demonstrations the verification compares with are moved 25 cm up after
    t = 0, out of the plan's way: the feasible plan comes back with success False, every
    phase after the first named, and the report carries it."""
    import copy

    ctx, q_star, X_OG_true = toy_ctx
    cfg = PlannerCfg(method="joint", n_starts=1)
    res = plan(ctx, cfg, path_checker=floor_checker(ctx.piper), starts=_starts(q_star, X_OG_true)[:1])
    assert res.success and res.best.verification.unreached_phases == []
    far = copy.copy(ctx)
    demos = np.array(ctx.X_WO_demos, float)
    demos[:, 1:, 2, 3] += 0.25
    far.X_WO_demos = demos
    res_far = plan(far, cfg, path_checker=floor_checker(ctx.piper), starts=_starts(q_star, X_OG_true)[:1])
    v = res_far.best.verification
    assert not res_far.success and v.unreached_phases == [float(p) for p in ctx.phase[1:]]
    assert [f for f in v.failures if "does not follow" in f] and v.max_phase_dist_m > 0.15
    rep = build_report(res_far, task="toy", method="joint", solver="snopt", seed=0)
    assert rep["success"] is False and rep["verification"]["unreached_phases"] == v.unreached_phases
