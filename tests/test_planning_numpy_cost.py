"""The joint method's Drake cost in numpy (``planning/numpy_cost.py``) is the torch cost: value and
gradient at trajectories where every term is active, with and without the log-density floor."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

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
    from jfto_drake.planning.q0_terms import Q0Grasp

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
    from jfto_drake.planning import problem as PR

    ctx, _ = cup_joint_ctx
    assert ctx.objective("distance").numpy_cost is None                  # the distance term: torch
    assert replace(ctx, grasp_score_fn=lambda X: X[:, 0, 3]).objective("joint").numpy_cost is None
    old = PR.NUMPY_COST
    PR.NUMPY_COST = False
    try:
        assert ctx.objective("joint").numpy_cost is None
    finally:
        PR.NUMPY_COST = old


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
    fn = ctx._numpy_grasp(ctx.X_WO_demos[0, 0])["grasp_score_grad"]
    s_numpy = np.array([fn(x)[0] for x in X])
    np.testing.assert_allclose(s_torch, expect, atol=1e-6)  # the torch classifier runs in float32
    np.testing.assert_allclose(s_numpy, expect, atol=1e-12)
