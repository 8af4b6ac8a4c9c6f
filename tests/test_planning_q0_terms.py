"""The numpy q_0 constraints (``planning/q0_terms.py``) equal the torch route and finite differences;
the torch FK's joint axes give Drake's point Jacobians."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake.planning.program import build_trajectory_program


@pytest.fixture(scope="module")
def cup_ctx():
    """The cup with the real Piper and torch FK, a random-weight grasp classifier of the default
    architecture (no training: the route, not the model, is under test) and the cup's points."""
    from _cup_context import cup_context

    ctx, q0, _ = cup_context(5, grasp_score_fn=lambda X: -(X[:, :3, 3] ** 2).sum(-1))
    return ctx, q0


def _built(ctx, q0, numpy_route: bool, add):
    """A program at ``q0`` with ``add(PL, tp)``'s constraints, built with the numpy q_0 route on or off."""
    from jfto_drake.planning import planner as PL

    lo, hi = np.asarray(ctx.piper.q_lower, float), np.asarray(ctx.piper.q_upper, float)
    tp = build_trajectory_program(ctx.cfg.n_waypoints, lo, hi, None, ctx.dt,
                                  q_init=np.repeat(q0[None], ctx.cfg.n_waypoints, 0))
    old = PL.NUMPY_Q0_TERMS
    PL.NUMPY_Q0_TERMS = numpy_route
    try:
        add(PL, tp)
    finally:
        PL.NUMPY_Q0_TERMS = old
    return tp


def _program(ctx, q0, numpy_route: bool):
    obj = ctx.objective("distance")

    def add(PL, tp):
        PL._add_grasp_constraint(tp, ctx, obj)
        PL._add_grasp_on_object_constraint(tp, ctx, obj, q0)

    tp = _built(ctx, q0, numpy_route, add)
    return {a.name: a for a in tp.constraints}, tp


def test_numpy_q0_constraints_equal_the_torch_route(cup_ctx):
    from jfto_drake.planning.adapter import TorchJacobian

    ctx, q0 = cup_ctx
    fast, tp = _program(ctx, q0, True)
    slow, _ = _program(ctx, q0, False)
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
    fast, _ = _program(ctx, q0, True)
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
    from jfto_drake.planning.q0_terms import Q0Grasp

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


def _clearance(ctx, q0, numpy_route: bool):
    tp = _built(ctx, q0, numpy_route, lambda PL, tp: PL._add_grasp_clearance_constraint(tp, ctx))
    (a,) = tp.constraints
    assert a.name == "grasp_clearance" and a.n == 6 and len(tp.bindings["grasp_clearance"].variables()) == 6
    return a


def test_numpy_grasp_clearance_equals_the_torch_route_and_differences(cup_scene_ctx):
    from jfto_drake.planning.adapter import TorchJacobian

    ctx, q0 = cup_scene_ctx
    fast, slow = _clearance(ctx, q0, True), _clearance(ctx, q0, False)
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


def test_drake_cost_with_numpy_grasp_score_equals_the_torch_cost(cup_ctx):
    """The Drake cost's S_G through numpy (``JftoObjective.grasp_score_grad``, the default) gives the
    torch cost's value and gradient; the program's q_0 constraints share the objective's grasp map."""
    from dataclasses import replace

    from jfto_drake.planning import planner as PL
    from jfto_drake.planning import problem as PR

    ctx, q0 = cup_ctx
    ctx = replace(ctx, grasp_score_fn=None)       # the real S_G: classifier plus human-grasp term
    fast = ctx.objective("distance")
    old = PR.NUMPY_GRASP_SCORE
    PR.NUMPY_GRASP_SCORE = False
    try:
        slow = ctx.objective("distance")
    finally:
        PR.NUMPY_GRASP_SCORE = old
    assert fast.uses_numpy_grasp() and not slow.uses_numpy_grasp()
    f, f0 = fast.flat_cost(), slow.flat_cost()
    rng = np.random.default_rng(6)
    T1 = ctx.cfg.n_waypoints
    for k in range(3):
        x = (np.repeat(q0[None], T1, 0) + 0.05 * k * rng.standard_normal((T1, 6))).reshape(-1)
        v, g = f(x)
        v0, g0 = f0(x)
        assert v == pytest.approx(v0, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(g, g0, rtol=1e-9, atol=1e-11 * max(1.0, np.abs(g0).max()))
        assert np.abs(g[:6]).max() > 0
    # the grasp score is not trivially zero here
    terms = fast.evaluate_numpy(x.reshape(T1, 6))
    assert terms["S_G"] != 0.0
    lo, hi = np.asarray(ctx.piper.q_lower, float), np.asarray(ctx.piper.q_upper, float)
    tp = build_trajectory_program(T1, lo, hi, None, ctx.dt, q_init=np.repeat(q0[None], T1, 0))
    assert PL._q0_grasp(tp, ctx, fast) is fast.q0_grasp
