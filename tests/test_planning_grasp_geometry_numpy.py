"""The numpy twin of the smooth grasp tests (``GraspGeometry.values_and_jacobian``, forward mode in the
grasp's body twist) against the torch values and their autograd Jacobian, against central differences,
and as the planner's ``grasp_geometry`` constraint (the numpy q_0 route against the torch route)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from test_planning_grasp_geometry_cull import _geometry, _grasps


def _torch_jacobian(gg, X: np.ndarray, cull: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    from jfto_drake.geometry import lie_torch as GT

    X0 = torch.as_tensor(X)
    with torch.no_grad():
        v = gg.values(X0[None], cull=cull)[0].numpy()
    f = lambda z: gg.values((X0 @ GT.se3_exp(z))[None], cull=cull)[0]  # noqa: E731
    return v, torch.autograd.functional.jacobian(f, torch.zeros(6, dtype=torch.float64)).numpy()


def _agree(gg, X: np.ndarray, cull: bool | None = None) -> None:
    v_t, J_t = _torch_jacobian(gg, X, cull)
    v_n, J_n = gg.values_and_jacobian(X, cull=cull)
    assert v_n.shape == (len(gg.names),) and J_n.shape == (len(gg.names), 6)
    np.testing.assert_allclose(v_n, v_t, rtol=1e-10, atol=1e-12)
    scale = np.maximum(np.abs(J_t).max(axis=1, keepdims=True), 1e-9)     # per row
    assert np.max(np.abs(J_n - J_t) / scale) < 1e-6


@pytest.mark.parametrize("task", ["cup", "solder"])
def test_numpy_values_and_jacobian_equal_torch_autograd(task):
    """GPG grasps, the same turned and shifted, and grasps 10 cm off the object; culled and not."""
    gg, P, N, dims = _geometry(task)
    X = _grasps(P, N, dims, seed=3)
    J_max = 0.0
    for k in range(len(X)):
        _agree(gg, X[k])
        J_max = max(J_max, float(np.abs(gg.values_and_jacobian(X[k])[1]).max()))
    for k in (0, 13):
        _agree(gg, X[k], cull=False)
    assert J_max > 1.0                                                   # the Jacobians are not all zero
    # a grasp 1 m off holds no point in the closing region: every point enters the soft terms there
    X_far = X[0].copy()
    X_far[:3, 3] += np.array([0.0, 0.0, 1.0])
    assert not gg._active_masks(X_far)[2]
    _agree(gg, X_far)


def test_numpy_legacy_antipodal_and_outward_shift_equal_torch():
    """The options the default path does not take: the legacy antipodal form, an outward patch shift."""
    from jfto_drake.grasp.grasp_geometry import GraspGeometry

    gg, P, N, dims = _geometry("cup")
    X = _grasps(P, N, dims, seed=4)
    for cfg in (replace(gg.cfg, antipodal_form="legacy"), replace(gg.cfg, antipodal_shift_out=1.5)):
        g2 = GraspGeometry(P, dims, cfg, normals_O=N)
        for k in (0, 5, 14):
            _agree(g2, X[k])
    g3 = GraspGeometry(P, dims, gg.cfg, normals_O=None)                 # no normals: three values
    _agree(g3, X[0])
    assert len(g3.values_and_jacobian(X[0])[0]) == 3


def test_numpy_jacobian_equals_central_differences():
    """Independent of torch: d values / d xi by central differences of ``X_OG exp(xi)``."""
    from jfto_drake.geometry import lie as L

    gg, P, N, dims = _geometry("drill")
    X = _grasps(P, N, dims, seed=5)
    h = 1e-7
    for k in (0, 12):
        v, J = gg.values_and_jacobian(X[k])
        J_fd = np.stack([(gg.values_and_jacobian(X[k] @ L.se3_exp(h * e))[0]
                          - gg.values_and_jacobian(X[k] @ L.se3_exp(-h * e))[0]) / (2 * h) for e in np.eye(6)], axis=1)
        scale = np.maximum(np.abs(J).max(axis=1, keepdims=True), 1e-6)
        assert np.max(np.abs(J - J_fd) / scale) < 1e-4
        assert np.all(np.isfinite(v))


def test_planner_grasp_geometry_constraint_takes_the_numpy_route():
    """The program's ``grasp_geometry`` constraint over q_0: the numpy route (not a TorchJacobian) by
    default, equal in value and Jacobian to the torch route, bound to q_0's six variables."""
    from _cup_context import cup_context

    from jfto_drake.planning import planner as PL
    from jfto_drake.planning.adapter import TorchJacobian
    from jfto_drake.planning.program import build_trajectory_program

    ctx, q0, _ = cup_context(5, grasp_score_fn=lambda X: -(X[:, :3, 3] ** 2).sum(-1))
    ctx.cfg = replace(ctx.cfg, grasp_geometry_constraint=True)
    assert ctx.grasp_geometry() is not None
    obj = ctx.objective("distance")
    lo, hi = np.asarray(ctx.piper.q_lower, float), np.asarray(ctx.piper.q_upper, float)
    routes = {}
    for numpy_route in (True, False):
        rctx = replace(ctx, cfg=replace(ctx.cfg, gradients="numpy" if numpy_route else "torch"))
        tp = build_trajectory_program(5, lo, hi, None, ctx.dt, q_init=np.repeat(q0[None], 5, 0))
        cons = [c for c in PL.q0_constraints(rctx, obj, PL.PlannerCfg(grasp_geometry="always"), q0)
                if c.name == "grasp_geometry"]
        PL.add_q0_constraints(tp, rctx, obj, cons)
        (c,) = [a for a in tp.constraints if a.name == "grasp_geometry"]
        assert c.n == 6 and len(tp.bindings["grasp_geometry"].variables()) == 6
        routes[numpy_route] = c
    assert not isinstance(routes[True].value_and_jac, TorchJacobian)
    assert isinstance(routes[False].value_and_jac, TorchJacobian)
    rng = np.random.default_rng(0)
    for dq in (np.zeros(6), rng.normal(0, 0.02, 6)):
        g_n, J_n = routes[True].value_and_jac(q0 + dq)
        g_t, J_t = routes[False].value_and_jac(q0 + dq)
        np.testing.assert_allclose(g_n, g_t, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(J_n, J_t, rtol=1e-6, atol=1e-8 * np.abs(J_t).max())
        assert np.abs(J_t).max() > 1e-3
