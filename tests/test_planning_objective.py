"""The JFTO objective and its solvers on a toy arm with stand-ins of the learned models.

The stand-ins have the contracts' signatures (tests only): a product-of-exponentials
6-joint arm for ``PiperTorchFK``, a Gaussian (or Gaussian-mixture) log-density around
the demonstrations for ``log_prob_torch``, a quadratic grasp score, and the floor
plane z = 0 as the distance field.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake.geometry import lie_torch as GT
from jfto_drake.planning.adam import AdamCfg, project_velocity, solve_adam
from jfto_drake.planning.objective import JftoObjective, ObjectiveCfg, pose_geodesic_distance
from jfto_drake.planning.program import add_cost, build_trajectory_program
from jfto_drake.planning.solvers import SnoptCfg, solve_program


class ToyFK:
    """6-joint POE arm (z, y, y, x, y, z axes), Piper-like reach, spheres at the joint frames."""

    def __init__(self):
        ax = torch.tensor([[0, 0, 1], [0, 1, 0], [0, 1, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=torch.float64)
        pts = torch.tensor([[0, 0, 0.12], [0, 0, 0.12], [0.28, 0, 0.12], [0.28, 0, 0.35],
                            [0.28, 0, 0.35], [0.28, 0, 0.45]], dtype=torch.float64)
        self.twists = torch.cat([-torch.cross(ax, pts, dim=1), ax], dim=1)  # (rho, phi)
        self.M = torch.eye(4, dtype=torch.float64)
        self.M[:3, 3] = torch.tensor([0.28, 0.0, 0.55])
        self.radii = torch.full((7,), 0.03, dtype=torch.float64)
        self.q_lower = np.full(6, -2.5)
        self.q_upper = np.full(6, 2.5)
        self.v_max = np.full(6, 3.0)

    def _chain(self, q):
        if getattr(self, "_last", None) is not None and self._last[0] is q:
            return self._last[1]  # same tensor: reuse (keeps one autograd graph, halves the cost)
        Xs, X = [], torch.eye(4, dtype=torch.float64).expand(q.shape[0], 4, 4)
        E = GT.se3_exp(self.twists[None] * q[:, :, None])  # (B, 6, 4, 4) in one batched call
        for j in range(6):
            X = X @ E[:, j]
            Xs.append(X)
        self._last = (q, Xs)
        return Xs

    def X_WG(self, q):
        return self._chain(q)[-1] @ self.M

    def sphere_centers_W(self, q, opening=0.0):
        Xs = self._chain(q)
        pts = [torch.tensor([0, 0, 0.12, 1.0], dtype=torch.float64), torch.tensor([0, 0, 0.12, 1.0], dtype=torch.float64),
               torch.tensor([0.28, 0, 0.12, 1.0], dtype=torch.float64), torch.tensor([0.28, 0, 0.35, 1.0], dtype=torch.float64),
               torch.tensor([0.28, 0, 0.35, 1.0], dtype=torch.float64), torch.tensor([0.28, 0, 0.45, 1.0], dtype=torch.float64)]
        c = [(Xs[j] @ pts[j])[:, :3] for j in range(6)]
        c.append(self.X_WG(q)[:, :3, 3])
        return torch.stack(c, dim=1)


def make_gaussian_log_prob(X_WO_modes: torch.Tensor, sigma_p=0.02, sigma_r=0.1):
    """Stand-in for ``log_prob_torch``: mixture of Gaussians around (n_modes, T+1, 4, 4) on the grid."""
    n_modes, T1 = X_WO_modes.shape[:2]

    def log_prob(X, s):
        idx = torch.round(s * (T1 - 1)).long()
        ref = X_WO_modes[:, idx]  # (n_modes, N, 4, 4)
        dp = ((X[None, :, :3, 3] - ref[..., :3, 3]) ** 2).sum(-1)
        ang = pose_geodesic_distance(X[None], ref, gamma=0.0)
        lp = -dp / (2 * sigma_p**2) - ang**2 / (2 * sigma_r**2)
        return torch.logsumexp(lp, dim=0) - np.log(n_modes)

    return log_prob


def floor_collision_score(points_W, radii, margin=0.01):
    d = points_W[..., 2] - radii
    return (torch.relu(margin - d) / margin).sum(-1).mean(-1)


@pytest.fixture(scope="module")
def toy():
    fk = ToyFK()
    T1 = 9
    s = torch.linspace(0, 1, T1, dtype=torch.float64)
    q_star = torch.stack([0.3 * s, 0.2 + 0.3 * s, -0.4 + 0.2 * s, 0.1 * s, 0.5 - 0.4 * s, 0.2 * s], dim=1)
    X_OG_true = GT.make_pose(GT.so3_exp(torch.tensor([0.1, 0.2, 0.0], dtype=torch.float64)),
                             torch.tensor([0.0, 0.02, -0.05], dtype=torch.float64))
    X_WO_demo = fk.X_WG(q_star) @ GT.se3_inverse(X_OG_true)
    return fk, s, q_star, X_WO_demo


def _objective(toy, cfg=None, **kw):
    fk, s, q_star, X_WO_demo = toy
    cfg = cfg or ObjectiveCfg(beta=0.0, gamma=0.0, smooth_weight=0.0)
    return JftoObjective(fk=fk, phase=s, X_WO_ref0=X_WO_demo[0], cfg=cfg,
                         log_prob=kw.pop("log_prob", make_gaussian_log_prob(X_WO_demo[None])),
                         X_WO_demos=kw.pop("X_WO_demos", X_WO_demo[None]), **kw)


def test_object_at_t0_is_demo_and_grasp_formula(toy):
    fk, s, q_star, X_WO_demo = toy
    obj = _objective(toy)
    q = (q_star + 0.05 * torch.randn_like(q_star))[None]
    X_WG, X_OG, X_WO = obj.grasp_and_object(q)
    torch.testing.assert_close(X_WO[0, 0], X_WO_demo[0], atol=1e-12, rtol=0)
    torch.testing.assert_close(X_OG[0], GT.se3_inverse(X_WO_demo[0]) @ fk.X_WG(q[0, :1])[0], atol=1e-12, rtol=0)
    torch.testing.assert_close(X_WO[0, 3], X_WG[0, 3] @ GT.se3_inverse(X_OG[0]), atol=1e-12, rtol=0)


def test_flat_cost_gradient_matches_finite_differences(toy):
    fk, s, q_star, X_WO_demo = toy
    obj = _objective(toy, cfg=ObjectiveCfg(), grasp_score=lambda X_OG: -(X_OG[:, :3, 3] ** 2).sum(-1),
                     collision_score=floor_collision_score, object_points_O=torch.tensor([[0.0, 0.0, -0.1]]))
    vg = obj.flat_cost()
    rng = np.random.default_rng(0)
    x = (q_star.numpy() + 0.05 * rng.normal(size=q_star.shape)).reshape(-1)
    v, g = vg(x)
    eps = 1e-6
    idx = rng.choice(x.size, 12, replace=False)
    idx[0] = 0  # a q_0 coordinate: gradient through the grasp
    for i in idx:
        e = np.zeros_like(x)
        e[i] = eps
        fd = (vg(x + e)[0] - vg(x - e)[0]) / (2 * eps)
        assert g[i] == pytest.approx(fd, rel=1e-5, abs=1e-6)


def test_collision_term_counts_floor_penetration(toy):
    fk, s, q_star, X_WO_demo = toy
    obj = _objective(toy, cfg=ObjectiveCfg(gamma=1.0), collision_score=floor_collision_score,
                     object_points_O=torch.tensor([[0.0, 0.0, 0.0]]))
    # base sphere at z=0.12 r=0.03 clear; an object point forced below the floor penetrates by its depth
    q = q_star[None]
    pts, radii = obj.collision_points(q, obj.grasp_and_object(q)[2])
    assert pts.shape == (1, 9, 8, 3) and radii.shape == (8,)
    S_C = obj.terms(q)["S_C"]
    torch.testing.assert_close(S_C, floor_collision_score(pts, radii))


def test_snopt_and_adam_recover_demonstrated_motion(toy):
    fk, s, q_star, X_WO_demo = toy
    obj = _objective(toy, cfg=ObjectiveCfg(beta=0.0, gamma=0.0, smooth_weight=1e-3))
    T1 = s.shape[0]
    q_init = q_star.numpy() + np.random.default_rng(1).normal(scale=0.03, size=(T1, 6))
    tp = build_trajectory_program(T1, fk.q_lower, fk.q_upper, fk.v_max, dt=0.25, q_init=q_init)
    add_cost(tp, obj.flat_cost(), "jfto_objective")
    res = solve_program(tp, SnoptCfg())
    X_WO = obj.grasp_and_object(torch.tensor(res.q)[None])[2][0]
    pos_err = (X_WO[:, :3, 3] - X_WO_demo[:, :3, 3]).norm(dim=-1).mean()
    assert pos_err < 2e-3
    assert res.objective == pytest.approx(-obj.evaluate_numpy(res.q)["score"], rel=1e-9, abs=1e-9)
    assert res.evaluations > 5 and res.history
    ares = solve_adam(obj.score, np.stack([q_init, q_init + 0.02]), fk.q_lower, fk.q_upper, fk.v_max, 0.25,
                      AdamCfg(lr=0.01, iterations=300))
    assert ares.objective < -obj.evaluate_numpy(q_init)["score"]       # Adam improved on the guess
    assert ares.candidate_objectives.shape == (2,) and ares.objective == ares.candidate_objectives.min()
    # velocity limits hold exactly after projection
    assert np.all(np.abs(np.diff(ares.q, axis=0)) <= fk.v_max * 0.25 + 1e-12)


def test_flow_picks_a_mode_distance_averages(toy):
    """Two demonstrated modes +-6 cm in y mid-way, a start 2 cm towards the +y mode and 4 cm above
    both: the mixture density climbs into the nearer mode (|dy| = 6 cm, dz = 0); the distance term,
    whose minimum is the whole segment between the modes, comes down onto it and stays between them
    (|dy| < 4 cm). The start satisfies neither, so a solve that does nothing fails both."""
    fk, s, q_star, X_WO_demo = toy
    T1 = s.shape[0]
    bump = torch.sin(np.pi * s)  # modes agree at t=0 and t=T, separate mid-way
    modes = []
    for sign in (1.0, -1.0):
        m = X_WO_demo.clone()
        m[:, 1, 3] += sign * 0.06 * bump
        modes.append(m)
    modes = torch.stack(modes)

    def mid_offset(obj, q):
        X_WO = obj.grasp_and_object(torch.as_tensor(q)[None])[2][0]
        return (X_WO[T1 // 2, :3, 3] - X_WO_demo[T1 // 2, :3, 3]).numpy()

    # the start: a plan that tracks the demonstration shifted by (0, +2, +4) cm mid-way
    off = X_WO_demo.clone()
    off[:, 1, 3] += 0.02 * bump
    off[:, 2, 3] += 0.04 * bump
    obj0 = _objective(toy, cfg=ObjectiveCfg(beta=0.0, gamma=0.0, smooth_weight=1e-3),
                      log_prob=make_gaussian_log_prob(off[None], sigma_p=0.02))
    tp = build_trajectory_program(T1, fk.q_lower, fk.q_upper, fk.v_max, dt=0.25, q_init=q_star.numpy())
    add_cost(tp, obj0.flat_cost(), "jfto_objective")
    q_init = solve_program(tp, SnoptCfg()).q
    np.testing.assert_allclose(mid_offset(obj0, q_init)[1:], [0.02, 0.04], atol=2e-3)
    out = {}
    for term in ("flow", "distance"):
        obj = _objective(toy, cfg=ObjectiveCfg(beta=0.0, gamma=0.0, smooth_weight=1e-3, trajectory_term=term),
                         log_prob=make_gaussian_log_prob(modes, sigma_p=0.02), X_WO_demos=modes)
        tp = build_trajectory_program(T1, fk.q_lower, fk.q_upper, fk.v_max, dt=0.25, q_init=q_init)
        add_cost(tp, obj.flat_cost(), "jfto_objective")
        # the distance term's valley floor is flat along the segment: SNOPT stalls there (info 41)
        out[term] = mid_offset(obj, solve_program(tp, SnoptCfg(major_iterations_limit=300)).q)
    dy, dz = out["flow"][1:]
    assert abs(dy - 0.06) < 0.01 and abs(dz) < 0.01       # in the nearer mode
    dy, dz = out["distance"][1:]
    assert abs(dy) < 0.04 and abs(dz) < 0.01              # on the segment, between the modes


def test_project_velocity_closed_form():
    q = torch.tensor([[[0.0], [1.0], [1.0], [-1.0]]], dtype=torch.float64)
    out = project_velocity(q, torch.tensor([0.5], dtype=torch.float64))
    torch.testing.assert_close(out[0, :, 0], torch.tensor([0.0, 0.5, 1.0, 0.5], dtype=torch.float64))


def test_objective_cfg_validation():
    with pytest.raises(ValueError, match="trajectory_term"):
        ObjectiveCfg(trajectory_term="mean")
    with pytest.raises(ValueError, match="alpha"):
        ObjectiveCfg(alpha=-1.0)


def test_log_prob_soft_floor_closed_form(toy):
    """The S_T soft floor: identity above, f - log(1 + f - lp) below, C1 and increasing."""
    from jfto_drake.planning.objective import soft_floor

    lp = torch.tensor([-500.0, -51.0, -50.0, -10.0, 5.0], dtype=torch.float64, requires_grad=True)
    y = soft_floor(lp, -50.0)
    torch.testing.assert_close(y.detach(), torch.tensor([-50.0 - np.log(451.0), -50.0 - np.log(2.0), -50.0, -10.0, 5.0],
                                                        dtype=torch.float64))
    (g,) = torch.autograd.grad(y.sum(), lp)
    torch.testing.assert_close(g, torch.tensor([1 / 451.0, 0.5, 1.0, 1.0, 1.0], dtype=torch.float64))
    assert soft_floor(lp, None) is lp
    # in the objective: S_T is the mean of the floored per-waypoint log-densities
    fk, s, q_star, X_WO_demo = toy
    q = (q_star + 0.3)[None]  # away from the demonstration: log p below the floor
    lp_fn = make_gaussian_log_prob(X_WO_demo[None])
    raw = _objective(toy, log_prob=lp_fn)
    X_WO = raw.grasp_and_object(q)[2][0]
    lps = lp_fn(X_WO, s)
    assert float(lps.min()) < -5.0
    fl = _objective(toy, cfg=ObjectiveCfg(beta=0.0, gamma=0.0, smooth_weight=0.0, log_prob_floor=-5.0),
                    log_prob=lp_fn)
    assert float(fl.terms(q)["S_T"][0]) == pytest.approx(float(soft_floor(lps, -5.0).mean()), rel=1e-12)
    assert float(raw.terms(q)["S_T"][0]) == pytest.approx(float(lps.mean()), rel=1e-12)
    assert float(fl.terms(q)["S_T"][0]) > float(raw.terms(q)["S_T"][0])  # the floor lifted some waypoints
    with pytest.raises(ValueError, match="log_prob_floor"):
        ObjectiveCfg(log_prob_floor=float("nan"))


# -- the fast paths equal the eager ones on a real context (Piper, scene, the cup's mesh) --------
@pytest.fixture(scope="module")
def real_cup():
    """A cup planning context with the real robot, torch FK, collision module and grasp geometry;
    stand-ins only for the learned density and grasp score (no training), an exact distance field."""
    from jfto_drake.collision.fields import ExactDistanceField
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.planning.fk_cache import SharedFK
    from jfto_drake.task_models import carry_opening, human_grasps_gripper_O
    from jfto_drake.planning.problem import PlanningContext, ProblemCfg
    from jfto_drake.robot import Piper, PiperTorchFK

    demos = DemoSet.load(resolve_task("cup"))
    piper = Piper()
    opening = carry_opening(demos, piper)
    ctx = PlanningContext(demos=demos, piper=piper, fk=SharedFK(PiperTorchFK(piper), opening), density=None,
                          grasp_model=None, field=ExactDistanceField(demos.scene_points_W),
                          X_OG_human=human_grasps_gripper_O(demos), cfg=ProblemCfg(n_waypoints=9), opening=opening,
                          grasp_score_fn=lambda X: -(X[:, :3, 3] ** 2).sum(-1))
    # a grasp on the object: the first human grasp mapped to the gripper, reached by IK at t = 0
    X_WG0 = ctx.X_WO_demos[0, 0] @ ctx.X_OG_human[0]
    q0, _ = piper.ik(X_WG0)
    return ctx, np.asarray(q0, float)


def _eager_rows_jacobian(f, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The planner's earlier form: one backward pass per row over the stacked rows."""
    x = torch.tensor(q0.reshape(1, 1, -1), requires_grad=True)
    v = f(x).reshape(-1)
    J = torch.stack([torch.autograd.grad(v[k], x, retain_graph=True)[0].reshape(-1) for k in range(len(v))])
    return v.detach().numpy(), J.numpy()


def test_q0_constraints_fast_jacobian_equals_eager_on_a_real_context(real_cup):
    from dataclasses import replace

    from jfto_drake.planning import planner as PL
    from jfto_drake.planning.adapter import TorchJacobian

    ctx, q0 = real_cup
    # the torch forms of every q_0 constraint (their numpy forms: test_planning_terms.py)
    ctx = replace(ctx, cfg=replace(ctx.cfg, gradients="torch"))
    obj = ctx.objective("distance")
    lo, hi = np.asarray(ctx.piper.q_lower, float), np.asarray(ctx.piper.q_upper, float)
    q_init = np.repeat(q0[None], ctx.cfg.n_waypoints, 0)
    tp = build_trajectory_program(ctx.cfg.n_waypoints, lo, hi, None, ctx.dt, q_init=q_init)
    cons = [c for c in PL.q0_constraints(ctx, obj, None, q0) if c.name != "grasp_feasibility"]
    PL.add_q0_constraints(tp, ctx, obj, cons)
    names = [a.name for a in tp.constraints]
    assert {"grasp_on_object", "grasp_geometry", "grasp_clearance"} <= set(names)
    rng = np.random.default_rng(0)
    for a in tp.constraints:
        assert a.n == 6 and len(tp.bindings[a.name].variables()) == 6       # bound to q_0 only
        assert isinstance(a.value_and_jac, TorchJacobian)
        for _ in range(2):
            x = q0 + 0.01 * rng.standard_normal(6)
            v, J = a.value_and_jac(x)
            v0, J0 = _eager_rows_jacobian(a.value_and_jac.fn, x)
            np.testing.assert_allclose(v, v0, rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(J, J0, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(J0).max()))
        assert a.value_and_jac.fallback_reason is None
    gg = next(a for a in tp.constraints if a.name == "grasp_geometry")
    assert gg.m >= 3


def test_sequential_second_stage_follows_one_or_all_demonstrations(real_cup):
    """Stage 2 of the sequential baseline: the D_SE3 to the start's demonstration ("reference") or
    the mean D_SE3 to every demonstration ("all", the distance baseline's S_T), grasp weight 0."""
    from jfto_drake.planning.objective import pose_geodesic_distance

    ctx, q0 = real_cup
    n_demo = ctx.X_WO_demos.shape[0]
    assert n_demo >= 2
    q = np.repeat(q0[None], ctx.cfg.n_waypoints, 0) + 0.02 * np.random.default_rng(5).standard_normal((9, 6))
    ref = ctx.objective("sequential", ref_demo=1, stage=2)
    every = ctx.objective("sequential", ref_demo=1, stage=2, stage2_demos="all")
    assert ref.X_WO_demos.shape[0] == 1 and every.X_WO_demos.shape[0] == n_demo
    assert ref.cfg.beta == every.cfg.beta == 0.0
    with torch.no_grad():
        X_WO = ref.grasp_and_object(torch.as_tensor(q[None]))[2][0]                  # (T+1, 4, 4)
        d = pose_geodesic_distance(X_WO[None], torch.as_tensor(ctx.X_WO_demos), ref.cfg.distance_gamma)  # (n, T+1)
    assert ref.evaluate_numpy(q)["S_T"] == pytest.approx(-float(d[1].mean()), rel=1e-12)
    assert every.evaluate_numpy(q)["S_T"] == pytest.approx(-float(d.mean()), rel=1e-12)
    assert every.evaluate_numpy(q)["S_T"] == pytest.approx(ctx.objective("distance", ref_demo=1).evaluate_numpy(q)["S_T"],
                                                           rel=1e-12)
    assert float(d[1].mean()) != pytest.approx(float(d.mean()), rel=1e-3)   # the two targets differ here
    with pytest.raises(ValueError, match="stage2_demos"):
        ctx.objective("sequential", stage=2, stage2_demos="nearest")


def test_adam_history_stamped_when_the_cost_is_known(monkeypatch):
    """Adam's history times an iteration's cost when its forward pass has it, before the backward pass
    and the step (as the Drake solvers' adapter stamps an evaluation): a planted clock that only the
    backward pass advances, by 1 s, reads k - 1 at iteration k's entry (stamped after the backward it
    would read k)."""
    import types

    import jfto_drake.planning.adam as adam_mod

    clock = {"t": 0.0}

    class _SlowBackward(torch.autograd.Function):
        @staticmethod
        def forward(ctx, q):  # noqa: ANN001, ANN205
            return q

        @staticmethod
        def backward(ctx, g):  # noqa: ANN001, ANN205
            clock["t"] += 1.0
            return g

    def score(q):  # noqa: ANN001, ANN202
        q = _SlowBackward.apply(q)
        return -((q - 0.3) ** 2).sum(dim=(1, 2))

    monkeypatch.setattr(adam_mod, "time", types.SimpleNamespace(perf_counter=lambda: clock["t"]))
    res = solve_adam(score, np.zeros((3, 2)), -np.ones(2), np.ones(2), None, 0.1, AdamCfg(lr=0.05, iterations=7))
    assert [t for t, _ in res.history] == [float(k) for k in range(7)]
    assert res.solve_s == 7.0  # the whole solve still counts every backward pass
    costs = [v for _, v in res.history]
    assert costs[0] == pytest.approx(6 * 0.09) and all(b <= a for a, b in zip(costs, costs[1:]))
