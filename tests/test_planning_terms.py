"""Each JFTO term and each constraint on q_0 (``jfto_drake/planning/terms/``): the numpy forms the Drake
programs use equal the torch forms (value and gradient) and central differences; the objective's numpy
cost is the torch cost; the torch FK's joint axes give Drake's point Jacobians."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from jfto_drake.planning.program import build_trajectory_program


TINY = dict(n_phase=8, hidden=16, n_layers=2, n_iters=40, batch_size=64, fast_hidden=8, fast_points=256,
            fast_iters=30, fast_steps=2, exact_steps=2, sample_steps=2)


@pytest.fixture(scope="module")
def cup_joint_ctx():
    """The cup with the real Piper, torch FK, the collision module on a grid field of the cup's scene,
    a tiny flow density (40 iterations: the route, not the model, is under test), a random-weight
    grasp classifier of the default architecture and the real human-grasp term."""
    from _cup_context import cup_context

    from jfto_drake.collision import GridDistanceField
    from jfto_drake.density import FlowDensity

    ctx, q0, X_WG0 = cup_context(9, density=lambda demos: FlowDensity.fit(demos, seed=0, **TINY),
                                 field=lambda demos: GridDistanceField.from_points(demos.scene_points_W))
    piper = ctx.piper
    # IK along the first demonstration with that grasp: a trajectory near the demonstrated motion
    q = [np.asarray(q0, float)]
    for X_WO in ctx.X_WO_demos[0, 1:]:
        qt, _ = piper.ik(X_WO @ np.linalg.inv(ctx.X_WO_demos[0, 0]) @ X_WG0, q_init=q[-1])
        q.append(np.asarray(qt, float))
    return ctx, np.stack(q)


@pytest.mark.parametrize("floor", [None, 5.0])
def test_numpy_cost_equals_the_torch_cost(cup_joint_ctx, floor):
    ctx, q = cup_joint_ctx
    ctx = replace(ctx, cfg=replace(ctx.cfg, objective=replace(ctx.cfg.objective, log_prob_floor=floor)))
    obj = ctx.objective("joint")
    assert obj.numpy_cost is not None and obj.flat_cost() is obj.numpy_cost
    f, f0 = obj.numpy_cost, obj.torch_flat_cost()
    rng = np.random.default_rng(8)
    seen = {k: [] for k in ("S_T", "S_G", "S_C", "S_O", "smooth")}
    below_floor = 0
    for k in range(5):
        qk = q + 0.04 * k * rng.standard_normal(q.shape)
        qk[:, 1] -= 0.05 * k            # lower the arm towards the table: S_C > 0 from some k on
        x = qk.reshape(-1)
        v, g = f(x)
        v0, g0 = f0(x)
        assert v == pytest.approx(v0, rel=1e-11, abs=1e-11)
        np.testing.assert_allclose(g, g0, rtol=1e-9, atol=1e-10 * max(1.0, np.abs(g0).max()))
        terms = obj.evaluate_numpy(qk)
        for name in seen:
            seen[name].append(terms[name])
        if floor is not None:
            with torch.no_grad():
                X_WO = obj.grasp_and_object(torch.as_tensor(qk[None]))[2][0]
                below_floor += int((ctx.density.log_prob_torch(X_WO, obj.phase) < floor).sum())
    for name, vals in seen.items():   # every term is exercised by some of these trajectories
        assert np.any(np.abs(vals) > 1e-6), (name, vals)
    if floor is not None:
        assert below_floor > 0        # the floor's lower branch was evaluated


def test_numpy_cost_primes_the_constraints_grasp_map(cup_joint_ctx):
    """The cost hands X_OG and its Jacobian to the q_0 constraints' shared grasp map (no second FK)."""
    from jfto_drake.planning.terms import Q0Grasp

    ctx, q = cup_joint_ctx
    obj = ctx.objective("joint")
    x = (q + 0.01).reshape(-1)
    obj.numpy_cost(x)
    X_primed, J_primed = obj.q0_grasp._last[1], obj.q0_grasp._last[2]
    np.testing.assert_array_equal(obj.q0_grasp._last[0], x[:6])
    X_ref, J_ref = Q0Grasp(ctx.fk, obj.X_WO_ref0)(x[:6])
    np.testing.assert_allclose(X_primed, X_ref, atol=1e-13)
    np.testing.assert_allclose(J_primed, J_ref, atol=1e-13)


def test_numpy_cost_is_left_out_where_a_piece_has_no_numpy_gradient(cup_joint_ctx):
    ctx, _ = cup_joint_ctx
    assert ctx.objective("distance").numpy_cost is None                  # the distance term: torch
    assert replace(ctx, grasp_score_fn=lambda X: X[:, 0, 3]).objective("joint").numpy_cost is None
    torch_ctx = replace(ctx, cfg=replace(ctx.cfg, gradients="torch"))     # the setting, not a module switch
    assert torch_ctx.objective("joint").numpy_cost is None
    assert ctx.objective("joint").numpy_cost is not None


def test_gradients_setting_is_checked():
    from jfto_drake.planning.problem import ProblemCfg

    with pytest.raises(ValueError, match="gradients"):
        ProblemCfg(gradients="autograd")


@pytest.mark.parametrize("wrap", [True, False])
def test_grasp_rotvec_wrap_reaches_both_grasp_score_routes(cup_joint_ctx, wrap):
    """``ProblemCfg.grasp_rotvec_wrap`` reaches the torch S_G (reports, Adam) and the numpy one (the Drake
    cost) alike: with a human grasp at angle exactly pi, both equal the classifier minus lambda times
    the wrapped (or the paper's) D_H at grasps turned 1e-4 rad off it, and the two D_H differ there."""
    from jfto_drake import geometry as G
    from jfto_drake.grasp import human_distance

    ctx, _ = cup_joint_ctx
    a = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    H = ctx.X_OG_human.copy()
    H[0] = G.make_pose(G.so3_exp(np.pi * a), H[0, :3, 3])
    ctx = replace(ctx, X_OG_human=H, cfg=replace(ctx.cfg, grasp_rotvec_wrap=wrap))
    cfg = ctx.cfg
    rng = np.random.default_rng(0)
    X = np.stack([H[0] @ G.se3_exp(np.r_[0.0, 0.0, 0.0, 1e-4 * rng.normal(size=3)]) for _ in range(6)])
    d_wrap = human_distance(X, H, cfg.grasp_gamma, cfg.grasp_tau, True)
    d_paper = human_distance(X, H, cfg.grasp_gamma, cfg.grasp_tau, False)
    assert np.abs(d_paper - d_wrap).max() > 0.5
    expect = ctx.grasp_model.feasibility(X) - cfg.grasp_lambda * (d_wrap if wrap else d_paper)
    s_torch = ctx._grasp_score()(torch.as_tensor(X)).detach().numpy()
    fn = ctx._numpy_forms(ctx.X_WO_demos[0, 0])["grasp_score_grad"]
    s_numpy = np.array([fn(x)[0] for x in X])
    np.testing.assert_allclose(s_torch, expect, atol=1e-6)  # the torch classifier runs in float32
    np.testing.assert_allclose(s_numpy, expect, atol=1e-12)


@pytest.fixture(scope="module")
def cup_ctx():
    """The cup with the real Piper and torch FK, a random-weight grasp classifier of the default
    architecture (no training: the route, not the model, is under test) and the cup's points."""
    from _cup_context import cup_context

    ctx, q0, _ = cup_context(5, grasp_score_fn=lambda X: -(X[:, :3, 3] ** 2).sum(-1))
    return ctx, q0


def _built(ctx, q0, route: str, names=None):
    """A one-start program at ``q0`` holding the planner's constraints on q_0 (those in ``names``, or all),
    built with ``ProblemCfg.gradients`` = ``route``."""
    from jfto_drake.planning import planner as PL

    ctx = replace(ctx, cfg=replace(ctx.cfg, gradients=route))
    obj = ctx.objective("distance")
    lo, hi = np.asarray(ctx.piper.q_lower, float), np.asarray(ctx.piper.q_upper, float)
    tp = build_trajectory_program(ctx.cfg.n_waypoints, lo, hi, None, ctx.dt,
                                  q_init=np.repeat(q0[None], ctx.cfg.n_waypoints, 0))
    cons = [c for c in PL.q0_constraints(ctx, obj, None, q0) if names is None or c.name in names]
    PL.add_q0_constraints(tp, ctx, obj, cons)
    return tp


def _program(ctx, q0, route: str):
    tp = _built(ctx, q0, route, names=("grasp_feasibility", "grasp_on_object"))
    return {a.name: a for a in tp.constraints}, tp


def test_numpy_q0_constraints_equal_the_torch_route(cup_ctx):
    from jfto_drake.planning.adapter import TorchJacobian

    ctx, q0 = cup_ctx
    fast, tp = _program(ctx, q0, "numpy")
    slow, _ = _program(ctx, q0, "torch")
    assert set(fast) == set(slow) == {"grasp_feasibility", "grasp_on_object"}
    for name in fast:
        assert not isinstance(fast[name].value_and_jac, TorchJacobian)      # the numpy route was taken
        assert isinstance(slow[name].value_and_jac, TorchJacobian)
        assert fast[name].n == 6 and len(tp.bindings[name].variables()) == 6  # bound to q_0 only
    rng = np.random.default_rng(0)
    for k in range(4):
        # near the grasp, and 3-6 cm away (the distance constraint's active side)
        x = q0 + (0.01 if k < 2 else 0.1) * rng.standard_normal(6)
        for name in fast:
            v, J = fast[name].value_and_jac(x)
            v0, J0 = slow[name].value_and_jac(x)
            np.testing.assert_allclose(v, v0, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(J, J0, rtol=1e-7, atol=1e-9 * max(1.0, np.abs(J0).max()))
            assert np.abs(J).max() > 0                                          # not a zero Jacobian


def test_numpy_q0_jacobian_matches_central_differences(cup_ctx):
    ctx, q0 = cup_ctx
    fast, _ = _program(ctx, q0, "numpy")
    x = q0 + 0.05 * np.random.default_rng(1).standard_normal(6)
    h = 1e-6
    for name, a in fast.items():
        _, J = a.value_and_jac(x)
        Jfd = np.zeros_like(J)
        for i in range(6):
            e = np.zeros(6)
            e[i] = h
            Jfd[:, i] = (a.value_and_jac(x + e)[0] - a.value_and_jac(x - e)[0]) / (2 * h)
        np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-7 * max(1.0, np.abs(Jfd).max()))


def test_q0_grasp_cache_follows_its_input(cup_ctx):
    from jfto_drake.planning.terms import Q0Grasp

    ctx, q0 = cup_ctx
    obj = ctx.objective("distance")
    g = Q0Grasp(ctx.fk, obj.X_WO_ref0)
    X1, _ = g(q0)
    X2, _ = g(q0 + 0.1)
    assert not np.allclose(X1, X2)
    with torch.no_grad():
        X_ref = obj.grasp_and_object(torch.as_tensor((q0 + 0.1).reshape(1, 1, 6)))[1][0].numpy()
    np.testing.assert_allclose(X2, X_ref, atol=1e-12)


@pytest.fixture(scope="module")
def cup_scene_ctx(cup_ctx):
    """The cup context with a scene: a grid field of the synthetic tabletop (the robot's spheres
    near the table at the cup's grasp), so the grasp clearance constraint exists."""
    from dataclasses import replace

    from jfto_drake.collision import GridDistanceField
    from jfto_drake.collision.synthetic import tabletop_scene

    ctx, q0 = cup_ctx
    field = GridDistanceField.from_points(tabletop_scene())
    return replace(ctx, field=field), q0


def _clearance(ctx, q0, route: str):
    tp = _built(ctx, q0, route, names=("grasp_clearance",))
    (a,) = tp.constraints
    assert a.name == "grasp_clearance" and a.n == 6 and len(tp.bindings["grasp_clearance"].variables()) == 6
    return a


def test_numpy_grasp_clearance_equals_the_torch_route_and_differences(cup_scene_ctx):
    from jfto_drake.planning.adapter import TorchJacobian

    ctx, q0 = cup_scene_ctx
    fast, slow = _clearance(ctx, q0, "numpy"), _clearance(ctx, q0, "torch")
    assert not isinstance(fast.value_and_jac, TorchJacobian) and isinstance(slow.value_and_jac, TorchJacobian)
    rng = np.random.default_rng(2)
    values = []
    for k in range(4):
        x = q0 + (0.0 if k == 0 else 0.1) * rng.standard_normal(6)
        v, J = fast.value_and_jac(x)
        v0, J0 = slow.value_and_jac(x)
        np.testing.assert_allclose(v, v0, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(J, J0, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(J0).max()))
        assert np.abs(J).max() > 0.01      # the clearance moves with the joints (m per rad)
        values.append(float(v[0]))
        h = 1e-6
        Jfd = np.array([(fast.value_and_jac(x + h * e)[0] - fast.value_and_jac(x - h * e)[0]) / (2 * h)
                        for e in np.eye(6)]).T
        np.testing.assert_allclose(J, Jfd, rtol=1e-4, atol=1e-6)
    assert len(set(np.round(values, 9))) == 4   # four different configurations, four clearances


def test_torch_fk_joint_axes_give_drakes_point_jacobians(cup_ctx):
    """``dc/dq_j = w_j x (c - p_j)`` for the joints ``joint_moves_link`` names: Drake's translational
    Jacobian of a point fixed to each link (fingers at a fixed opening)."""
    from pydrake.multibody.tree import JacobianWrtVariable

    ctx, q0 = cup_ctx
    piper, fk = ctx.piper, ctx.fk
    moves = fk.joint_moves_link()
    assert moves.shape == (6, len(fk.link_names)) and not moves[:, 0].any() and moves[:, -1].all()
    rng = np.random.default_rng(4)
    q = q0 + 0.2 * rng.standard_normal(6)
    opening = 0.03
    with torch.no_grad():
        X, w, p_J = fk.link_poses_and_joint_axes(torch.as_tensor(q[None]), opening)
    X, w, p_J = X[0].numpy(), w[0].numpy(), p_J[0].numpy()
    plant = piper.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, piper.model_instance, piper.full_positions(q, opening))
    arm_cols = [plant.GetJointByName(f"joint{j + 1}", piper.model_instance).velocity_start() for j in range(6)]
    for L, name in enumerate(fk.link_names):
        body = plant.GetBodyByName(name, piper.model_instance)
        np.testing.assert_allclose(X[L], plant.EvalBodyPoseInWorld(context, body).GetAsMatrix4(), atol=1e-12)
        c_L = rng.uniform(-0.05, 0.05, 3)
        c_W = X[L, :3, :3] @ c_L + X[L, :3, 3]
        J_drake = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, body.body_frame(), c_L,
                                                          plant.world_frame(), plant.world_frame())[:, arm_cols]
        J_ours = np.stack([np.cross(w[j], c_W - p_J[j]) * moves[j, L] for j in range(6)], axis=1)
        np.testing.assert_allclose(J_ours, J_drake, atol=1e-12)


def test_each_q0_constraint_penalty_vanishes_inside_its_bounds_and_grows_outside(cup_ctx):
    """Adam's form of each constraint on q_0 (its penalty) is zero where the constraint form holds and
    positive where it is broken, at the same configurations (the two forms of one term agree)."""
    from jfto_drake.planning import planner as PL

    ctx, q0 = cup_ctx
    obj = ctx.objective("distance")
    cons = [c for c in PL.q0_constraints(ctx, obj, None, q0) if c.penalty(*_grasp_at(obj, q0)) is not None]
    assert {c.name for c in cons} >= {"grasp_feasibility", "grasp_on_object"}
    rng = np.random.default_rng(3)
    seen_broken = set()
    for k in range(12):
        x = q0 + (0.0 if k == 0 else 0.08 * k ** 0.5) * rng.standard_normal(6)
        X_OG, q0t = _grasp_at(obj, x)
        for c in cons:
            with torch.no_grad():
                v = c.torch(X_OG, q0t)[0].numpy()
                p = float(c.penalty(X_OG, q0t)[0])
            broken = bool(np.any(v < c.lo - 1e-9) or np.any(v > c.hi + 1e-9))
            if broken:
                seen_broken.add(c.name)
                assert p > 0, (c.name, v, c.lo, c.hi)
            else:
                assert p == pytest.approx(0.0, abs=1e-12), (c.name, v, p)
    assert "grasp_on_object" in seen_broken         # the broken branch was exercised


def _grasp_at(obj, q0):
    q = torch.as_tensor(np.asarray(q0, float).reshape(1, 1, -1))
    with torch.no_grad():
        return obj.grasp_and_object(q)[1], q[:, 0]
