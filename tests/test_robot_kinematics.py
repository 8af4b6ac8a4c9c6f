"""Piper kinematics: torch FK vs Drake, Jacobians, IK round trips, limits, validation."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake.robot import Piper, PiperTorchFK


@pytest.fixture(scope="module")
def piper() -> Piper:
    return Piper()


@pytest.fixture(scope="module")
def fk(piper: Piper) -> PiperTorchFK:
    return PiperTorchFK(piper, dtype=torch.float64)


def _random_q(piper: Piper, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(piper.q_lower, piper.q_upper, size=(n, 6))


def test_torch_link_poses_match_drake(piper: Piper, fk: PiperTorchFK):
    Q = _random_q(piper, 200, seed=1)
    O = np.random.default_rng(2).uniform(0.0, piper.max_opening, size=200)
    L = fk.link_poses(torch.as_tensor(Q), torch.as_tensor(O)).numpy()
    assert L.shape == (200, len(piper.link_names), 4, 4)
    err = 0.0
    for i in range(len(Q)):
        ref = piper.link_poses(Q[i], O[i])
        for k, name in enumerate(piper.link_names):
            err = max(err, float(np.abs(L[i, k] - ref[name]).max()))
    assert err <= 1e-9


def test_torch_X_WG_and_jacobian_match_drake(piper: Piper, fk: PiperTorchFK):
    Q = _random_q(piper, 200, seed=3)
    X, J = fk.X_WG_and_jacobian(torch.as_tensor(Q))
    X_only = fk.X_WG(torch.as_tensor(Q))
    for i in range(len(Q)):
        np.testing.assert_allclose(X[i].numpy(), piper.X_WG(Q[i]), atol=1e-9, rtol=0)
        np.testing.assert_allclose(J[i].numpy(), piper.jacobian_G(Q[i]), atol=1e-9, rtol=0)
    np.testing.assert_allclose(X_only.numpy(), X.numpy(), atol=1e-12, rtol=0)
    np.testing.assert_allclose(piper.X_WG_batch(Q[:5]), X[:5].numpy(), atol=1e-9, rtol=0)


@pytest.mark.parametrize("frame", ["G", "link4", "link7"])
def test_drake_jacobian_matches_finite_differences(piper: Piper, frame: str):
    """J_V_WF rows (omega; v): columns are the spatial velocity of F per unit joint rate."""
    from jfto_drake import geometry as G

    def pose(q):
        return piper.X_WG(q) if frame == "G" else piper.link_poses(q, 0.03)[frame]

    h = 1e-6
    for q in _random_q(piper, 4, seed=4):
        J = piper.jacobian(q, frame, opening=0.03)
        if frame == "G":
            np.testing.assert_allclose(J, piper.jacobian_G(q), atol=1e-15)
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            Xp, Xm = pose(q + dq), pose(q - dq)
            v = (Xp[:3, 3] - Xm[:3, 3]) / (2 * h)
            w = G.so3_log(Xp[:3, :3] @ Xm[:3, :3].T) / (2 * h)
            np.testing.assert_allclose(J[:3, j], w, atol=1e-6)
            np.testing.assert_allclose(J[3:, j], v, atol=1e-6)
    with pytest.raises(ValueError, match="unknown frame"):
        piper.jacobian(np.zeros(6), "hand")


def test_torch_jacobian_matches_autograd(fk: PiperTorchFK, piper: Piper):
    q = torch.as_tensor(_random_q(piper, 1, seed=5)).requires_grad_(True)
    X, J = fk.X_WG_and_jacobian(q)
    for r in range(3):  # linear-velocity rows are d p_WG / dq
        (g,) = torch.autograd.grad(X[0, r, 3], q, retain_graph=True)
        np.testing.assert_allclose(g[0].numpy(), J[0, 3 + r].detach().numpy(), atol=1e-10)


def test_torch_fk_float32_and_sphere_centres(fk: PiperTorchFK, piper: Piper):
    Q = _random_q(piper, 4, seed=6)
    c = fk.sphere_centers_W(torch.as_tensor(Q), 0.05).numpy()
    assert c.shape == (4, len(piper.sphere_set), 3)
    for i in range(4):
        ref = piper.sphere_set.centers_W(piper.link_poses(Q[i], 0.05))
        np.testing.assert_allclose(c[i], ref, atol=1e-9)
    fk32 = PiperTorchFK(piper, dtype=torch.float32)
    X32 = fk32.X_WG(torch.as_tensor(Q, dtype=torch.float32))
    assert X32.dtype == torch.float32
    np.testing.assert_allclose(X32.numpy(), fk.X_WG(torch.as_tensor(Q)).numpy(), atol=2e-6)


def test_ik_round_trip(piper: Piper):
    pos_tol, rot_tol = 1e-3, 1e-2
    for q_true in _random_q(piper, 25, seed=7):
        X = piper.X_WG(q_true)
        q, ok = piper.ik(X, pos_tol=pos_tol, rot_tol=rot_tol)
        assert ok, f"IK failed for q = {q_true}"
        Xs = piper.X_WG(q)
        assert np.linalg.norm(Xs[:3, 3] - X[:3, 3]) <= pos_tol
        R = Xs[:3, :3].T @ X[:3, :3]
        assert np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)) <= rot_tol
        assert piper.within_limits(q, tol=1e-9)


def test_ik_unreachable_target_reports_failure(piper: Piper):
    X = np.eye(4)
    X[:3, 3] = [2.0, 0.0, 0.5]  # 2 m away: the Piper reaches about 0.65 m
    q, ok = piper.ik(X, restarts=2)
    assert not ok
    assert q.shape == (6,) and piper.within_limits(q, tol=1e-9)


def test_limits_are_the_manufacturers_and_velocities_realistic(piper: Piper):
    np.testing.assert_allclose(piper.q_lower, [-2.618, 0.0, -2.967, -1.832, -1.22, -3.14])
    np.testing.assert_allclose(piper.q_upper, [2.618, 3.14, 0.0, 1.832, 1.22, 3.14])
    assert np.all((piper.v_max > np.deg2rad(90)) & (piper.v_max < np.deg2rad(360)))
    assert piper.within_limits(piper.q_home)
    assert piper.finger_travel == pytest.approx(0.038)
    assert piper.max_opening == pytest.approx(0.076)
    assert len(piper.arm_joint_names) == 6


def test_opening_moves_fingers_apart_along_y_G(piper: Piper):
    q = piper.q_home
    X_GW = np.linalg.inv(piper.X_WG(q))
    for o in (0.0, 0.02, 0.076):
        L = piper.link_poses(q, o)
        y7 = (X_GW @ L["link7"])[1, 3]
        y8 = (X_GW @ L["link8"])[1, 3]
        # finger frames one at -o/2, one at +o/2 (the manufacturer rounds pi/2 to 1.5708)
        assert y8 - y7 == pytest.approx(o, abs=1e-9)


@pytest.mark.parametrize(
    "call",
    [
        lambda p: p.X_WG(np.zeros(5)),
        lambda p: p.X_WG([0, 0, 0, 0, np.nan, 0]),
        lambda p: p.link_poses(np.zeros(6), opening=0.1),
        lambda p: p.link_poses(np.zeros(6), opening=-0.01),
        lambda p: p.X_WG_batch(np.zeros(6)),
        lambda p: p.ik(np.zeros((4, 4))),
        lambda p: p.ik(np.eye(4), pos_tol=0.0),
    ],
)
def test_bad_input_raises(piper: Piper, call):
    with pytest.raises(ValueError):
        call(piper)


def test_torch_bad_input_raises(fk: PiperTorchFK):
    with pytest.raises(ValueError, match=r"\(B,6\)"):
        fk.X_WG(torch.zeros(3, 5, dtype=torch.float64))
    with pytest.raises(ValueError, match="opening"):
        fk.link_poses(torch.zeros(2, 6, dtype=torch.float64), opening=0.2)


def test_numpy_link_poses_and_joint_axes_equal_the_torch_form(piper: Piper, fk: PiperTorchFK):
    """The numpy twin (the planner's cost evaluates it once per SNOPT evaluation) gives the torch
    form's link poses, joint axes and joint origins, which match Drake (above), at any opening."""
    Q = _random_q(piper, 50, seed=3)
    for opening in (0.0, 0.5 * piper.max_opening, piper.max_opening):
        Xt, wt, pt = (a.numpy() for a in fk.link_poses_and_joint_axes(torch.as_tensor(Q), opening))
        Xn, wn, pn = fk.link_poses_and_joint_axes_np(Q, opening)
        assert Xn.shape == Xt.shape and wn.shape == wt.shape and pn.shape == pt.shape
        np.testing.assert_allclose(Xn, Xt, atol=1e-13)
        np.testing.assert_allclose(wn, wt, atol=1e-13)
        np.testing.assert_allclose(pn, pt, atol=1e-13)
    with pytest.raises(ValueError, match="opening"):
        fk.link_poses_and_joint_axes_np(Q, piper.max_opening + 0.01)
    with pytest.raises(ValueError, match=r"\(B,6\)"):
        fk.link_poses_and_joint_axes_np(Q[:, :5], 0.0)
