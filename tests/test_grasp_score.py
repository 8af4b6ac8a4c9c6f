"""D_SE3, D_H (hard and smooth min), S_G by hand, gradients of S_G; human pinch -> G."""
from __future__ import annotations

import math

import numpy as np
import pytest

from jfto_drake import geometry as G
from jfto_drake.grasp import (
    GraspModel,
    grasp_score,
    grasp_score_grad,
    grasp_score_torch,
    human_distance,
    human_distance_torch,
    human_grasps_O,
    human_pinch_to_gripper,
    pinch_from_keypoints,
)
from jfto_drake.grasp.encoding import EncodingCfg


def tiny_model(seed: int = 0) -> GraspModel:
    """A GraspModel with random weights on a small encoding (K = 1 band, hidden 4)."""
    enc = EncodingCfg(center=(0.01, -0.02, 0.03), half_width=0.2, n_bands_pos=1, n_bands_rot=1)
    rng = np.random.default_rng(seed)
    W1, b1 = rng.normal(size=(4, enc.dim)) * 0.5, rng.normal(size=4) * 0.1
    W2, b2 = rng.normal(size=(1, 4)), rng.normal(size=1) * 0.1
    return GraspModel(enc, (4,), [(W1, b1), (W2, b2)])


def fixed_poses():
    X = G.make_pose(G.so3_exp(np.array([0.1, -0.2, 0.3])), np.array([0.02, 0.0, -0.01]))
    H1 = G.make_pose(G.so3_exp(np.array([0.0, 0.0, 0.5])), np.array([0.05, 0.0, -0.01]))
    H2 = G.make_pose(G.so3_exp(np.array([0.1, -0.2, 0.0])), np.array([0.02, 0.03, 0.03]))
    return X, np.stack([H1, H2])


def test_score_matches_hand_computation():
    model = tiny_model()
    X, H = fixed_poses()
    gamma, lam = 0.7, 0.4
    # D_SE3 by hand: gamma |dt|_2 + (1 - gamma) |dphi|_1
    d1 = gamma * 0.03 + (1 - gamma) * (0.1 + 0.2 + 0.2)
    d2 = gamma * math.sqrt(0.03**2 + 0.04**2) + (1 - gamma) * 0.3
    D_H = min(d1, d2)
    # the MLP by hand: u = (p_hat, R / 2), features [u, sin(pi u), cos(pi u)], SiLU layer, linear out
    enc = model.enc
    u = np.concatenate([(X[:3, 3] - np.array(enc.center)) / (2 * enc.half_width), X[:3, :3].reshape(9) / 2])
    feats = np.concatenate([u, np.sin(np.pi * u), np.cos(np.pi * u)])
    (W1, b1), (W2, b2) = model.weights
    z1 = W1 @ feats + b1
    h1 = z1 / (1 + np.exp(-z1))
    f = 1 / (1 + np.exp(-(W2 @ h1 + b2)[0]))
    expected = f - lam * D_H
    assert human_distance(X[None], H, gamma)[0] == pytest.approx(D_H, abs=1e-12)
    assert grasp_score(model, X[None], H, lam=lam, gamma=gamma)[0] == pytest.approx(expected, abs=1e-12)
    import torch

    st = grasp_score_torch(model, torch.as_tensor(X[None]), torch.as_tensor(H), lam=lam, gamma=gamma)
    assert float(st[0]) == pytest.approx(expected, abs=1e-12)


def test_smooth_min_bounds_and_limit():
    X = G.make_pose(G.random_rotations(20, np.random.default_rng(0)), np.random.default_rng(1).normal(size=(20, 3)) * 0.05)
    H = X[:3] @ G.se3_exp(np.full(6, 0.05))
    hard = human_distance(X, H, 0.5)
    for tau in (0.3, 0.03):
        soft = human_distance(X, H, 0.5, tau=tau)
        assert np.all(soft <= hard + 1e-12)
        assert np.all(soft >= hard - tau * math.log(3) - 1e-12)
    np.testing.assert_allclose(human_distance(X, H, 0.5, tau=1e-6), hard, atol=1e-5)
    # one human grasp: the smooth min is the distance itself
    np.testing.assert_allclose(human_distance(X, H[:1], 0.5, tau=0.1), human_distance(X, H[:1], 0.5), atol=1e-12)
    import torch

    np.testing.assert_allclose(human_distance_torch(torch.as_tensor(X), torch.as_tensor(H), 0.5, tau=0.03).numpy(),
                               human_distance(X, H, 0.5, tau=0.03), atol=1e-12)
    with pytest.raises(ValueError, match="tau"):
        human_distance(X, H, 0.5, tau=0.0)
    with pytest.raises(ValueError, match="at least one"):
        human_distance(X, np.zeros((0, 4, 4)), 0.5)


def test_score_gradient_finite_differences():
    model = tiny_model(1)
    rng = np.random.default_rng(5)
    X = G.make_pose(G.random_rotations(8, rng), rng.normal(size=(8, 3)) * 0.05)
    H = X[[0, 3]] @ G.se3_exp(rng.normal(size=(2, 6)) * 0.3)
    h = 1e-6
    for tau in (None, 0.05):
        S, g = grasp_score_grad(model, X, H, lam=0.5, gamma=0.6, tau=tau)
        np.testing.assert_allclose(S, grasp_score(model, X, H, 0.5, 0.6, tau), atol=1e-12)
        fd = np.zeros_like(g)
        for i in range(6):
            e = np.zeros(6)
            e[i] = h
            fd[:, i] = (grasp_score(model, G.perturb(X, e), H, 0.5, 0.6, tau)
                        - grasp_score(model, G.perturb(X, -e), H, 0.5, 0.6, tau)) / (2 * h)
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)
    # the rotvec encoding goes through torch autograd: same finite-difference check
    enc = EncodingCfg(half_width=0.2, rotation="rotvec", n_bands_pos=2, n_bands_rot=2)
    W1 = rng.normal(size=(4, enc.dim)) * 0.5
    m = GraspModel(enc, (4,), [(W1, np.zeros(4)), (rng.normal(size=(1, 4)), np.zeros(1))])
    _, g = m.feasibility_grad(X)
    fd = np.stack([(m.feasibility(G.perturb(X, e)) - m.feasibility(G.perturb(X, -e))) / (2 * h)
                   for e in np.eye(6) * h], 1)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7)


def test_pinch_from_the_data_hand_model():
    """The demonstration hand model poses its keypoints in H (G's convention): the
    keypoint mapping must give back X_WH and the opening."""
    from jfto_drake.data.tasks.hand_model import hand_keypoints_W

    rng = np.random.default_rng(2)
    for _ in range(5):
        X_WH = G.make_pose(G.random_rotations(1, rng)[0], rng.normal(size=3) * 0.3)
        kp = hand_keypoints_W(X_WH, 0.03)
        X_WG, opening = pinch_from_keypoints(kp)
        np.testing.assert_allclose(X_WG, X_WH, atol=1e-9)
        assert opening == pytest.approx(0.03, abs=1e-9)
        np.testing.assert_allclose(human_pinch_to_gripper(None, kp), X_WH, atol=1e-9)


def test_pinch_hand_made_keypoints_and_errors():
    kp = np.zeros((21, 3))
    kp[4] = [0.0, -0.02, 0.10]        # thumb tip
    kp[8] = [0.0, 0.02, 0.12]         # index tip (pinch line tilted in y-z)
    kp[0] = [0.0, 0.0, 0.0]           # wrist
    kp[5] = [0.02, 0.01, 0.07]
    kp[9] = [0.0, 0.01, 0.075]
    X, o = pinch_from_keypoints(kp)
    y = np.array([0.0, 0.04, 0.02]) / np.linalg.norm([0.0, 0.04, 0.02])
    np.testing.assert_allclose(X[:3, 3], [0.0, 0.0, 0.11])
    np.testing.assert_allclose(X[:3, 1], y, atol=1e-12)
    d = np.array([0.0, 0.0, 0.11])
    z = d - d @ y * y
    np.testing.assert_allclose(X[:3, 2], z / np.linalg.norm(z), atol=1e-12)
    assert o == pytest.approx(np.linalg.norm([0.0, 0.04, 0.02]))
    assert np.linalg.det(X[:3, :3]) == pytest.approx(1.0)
    bad = kp.copy()
    bad[8] = bad[4]
    with pytest.raises(ValueError, match="thumb tip"):
        pinch_from_keypoints(bad)
    with pytest.raises(ValueError, match="neither"):
        human_pinch_to_gripper(None, None)


def test_human_grasps_in_object_frame():
    from jfto_drake.data.demoset import Demonstration

    rng = np.random.default_rng(4)
    X_WO = G.make_pose(G.random_rotations(3, rng), rng.normal(size=(3, 3)) * 0.2 + [0.3, 0, 0.2])
    X_WH = G.make_pose(G.random_rotations(1, rng)[0], np.array([0.3, 0.1, 0.25]))
    d1 = Demonstration(np.linspace(0, 1, 3), X_WO, X_WH, name="a")
    d2 = Demonstration(np.linspace(0, 1, 3), X_WO, None, name="b")
    X_OG = human_grasps_O([d1, d2])
    assert X_OG.shape == (1, 4, 4)
    np.testing.assert_allclose(X_OG[0], G.se3_inverse(X_WO[0]) @ X_WH, atol=1e-12)


def test_human_distance_gradient_closed_form_equals_torch_autograd():
    """``human_distance_grad`` (numpy, the Drake cost's S_G) equals autograd through the torch D_H,
    rotations up to ~0.98 pi included; the inverse right Jacobian matches differences of log."""
    import torch

    from jfto_drake.geometry import lie_torch as GT
    from jfto_drake.grasp.score import human_distance_grad

    rng = np.random.default_rng(7)
    X = G.make_pose(G.random_rotations(40, rng), rng.normal(size=(40, 3)) * 0.05)
    H = G.make_pose(G.random_rotations(5, rng), rng.normal(size=(5, 3)) * 0.05)
    angles = np.linalg.norm(G.so3_log(X[:, :3, :3]), axis=1)
    assert angles.max() > 2.5 and angles.min() < 1.0
    for tau in (None, 0.05):
        d, g = human_distance_grad(X, H, 0.6, tau)
        xi = torch.zeros(40, 6, dtype=torch.float64, requires_grad=True)
        dt = human_distance_torch(torch.as_tensor(X) @ GT.se3_exp(xi), torch.as_tensor(H), 0.6, tau)
        (gt,) = torch.autograd.grad(dt.sum(), xi)
        np.testing.assert_allclose(d, dt.detach().numpy(), atol=1e-12)
        np.testing.assert_allclose(d, human_distance(X, H, 0.6, tau), atol=1e-12)
        np.testing.assert_allclose(g, gt.numpy(), atol=1e-10)
    for phi in (np.array([1e-5, -2e-5, 1e-5]), np.array([0.3, -1.2, 0.4]), np.array([2.0, 1.5, -1.0])):
        J = G.so3_right_jacobian_inv(phi)
        h = 1e-6
        fd = np.stack([(G.so3_log(G.so3_exp(phi) @ G.so3_exp(h * e)) - G.so3_log(G.so3_exp(phi) @ G.so3_exp(-h * e)))
                       / (2 * h) for e in np.eye(3)], 1)
        np.testing.assert_allclose(J, fd, atol=1e-7)


def test_wrapped_human_distance_is_continuous_at_angle_pi_and_keeps_the_paper_value_elsewhere():
    """``wrap=True`` (the planner's S_G): D_H of a grasp turned 1e-4 rad off a human grasp at angle
    exactly pi is ~1e-4 (the paper's rotation vector jumps there: D_H ~2.7, planted below); its
    closed-form gradient equals differences and torch autograd next to pi (angles on both sides
    of the cut, a second coordinate of angle 2 pi - t in use); and where every angle is below
    pi / 2 it equals the paper's D_H exactly."""
    import torch

    from jfto_drake.geometry import lie_torch as GT
    from jfto_drake.grasp.score import human_distance_grad

    rng = np.random.default_rng(3)
    a = np.array([1.0, 0.0, 1.0]) / math.sqrt(2.0)
    H = np.stack([G.make_pose(G.so3_exp(math.pi * a), np.zeros(3)),
                  G.make_pose(G.so3_exp(np.array([0.4, -0.3, 0.2])), np.array([0.03, 0.0, 0.01]))])
    turns = [H[0] @ G.se3_exp(np.r_[0.0, 0.0, 0.0, 1e-4 * rng.normal(size=3)]) for _ in range(8)]
    for tau in (None, 0.05):
        paper = human_distance(np.stack(turns), H, 0.5, tau, wrap=False)
        wrapped = human_distance(np.stack(turns), H, 0.5, tau, wrap=True)
        assert wrapped.max() < 5e-4
        assert paper.max() > 1.0  # the jump the wrap removes (some turns cross the cut)
    # gradients next to pi and generic, against differences and torch
    X = []
    for k in range(12):
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        t = math.pi + rng.uniform(-0.03, 0.03) if k < 8 else rng.uniform(0.2, 3.0)
        X.append(G.make_pose(G.so3_exp(t * ax), rng.normal(size=3) * 0.05))
    X = np.stack(X)
    Hn = np.stack([G.make_pose(G.so3_exp((math.pi - 0.01) * s * a + 0.05 * rng.normal(size=3)), rng.normal(size=3) * 0.05)
                   for s in (1, -1, 1)])
    used_second = 0
    for tau in (None, 0.05):
        d, g = human_distance_grad(X, Hn, 0.5, tau, wrap=True)
        np.testing.assert_allclose(d, human_distance(X, Hn, 0.5, tau, wrap=True), atol=1e-13)
        h = 1e-7
        fd = np.stack([(human_distance(X @ G.se3_exp(h * e), Hn, 0.5, tau, True)
                        - human_distance(X @ G.se3_exp(-h * e), Hn, 0.5, tau, True)) / (2 * h) for e in np.eye(6)], 1)
        np.testing.assert_allclose(g, fd, atol=2e-6)
        xi = torch.zeros(len(X), 6, dtype=torch.float64, requires_grad=True)
        dt = human_distance_torch(torch.as_tensor(X) @ GT.se3_exp(xi), torch.as_tensor(Hn), 0.5, tau, wrap=True)
        (gt,) = torch.autograd.grad(dt.sum(), xi)
        np.testing.assert_allclose(dt.detach().numpy(), d, atol=1e-12)
        np.testing.assert_allclose(gt.numpy(), g, atol=1e-10)
        used_second += int((d < human_distance(X, Hn, 0.5, tau, wrap=False) - 1e-9).sum())
    assert used_second > 0  # some minima come from a second coordinate
    # every angle below pi / 2: the paper's value
    Xs = G.make_pose(np.stack([G.so3_exp(rng.uniform(-0.8, 0.8, 3)) for _ in range(20)]), rng.normal(size=(20, 3)) * 0.05)
    Hs = np.stack([G.make_pose(G.so3_exp(rng.uniform(-0.8, 0.8, 3)), rng.normal(size=3) * 0.05) for _ in range(3)])
    assert np.linalg.norm(G.so3_log(Xs[:, :3, :3]), axis=1).max() < 0.5 * math.pi
    for tau in (None, 0.05):
        np.testing.assert_allclose(human_distance(Xs, Hs, 0.5, tau, True), human_distance(Xs, Hs, 0.5, tau, False),
                                   atol=1e-15)


def test_human_grasp_vectors_are_remembered_by_value():
    """The human grasps' 6-vectors are cached by value: the same array gives the same D_H, and an
    array changed in place (or a new one) is computed afresh, never a stale entry."""
    from jfto_drake.grasp import score as S

    rng = np.random.default_rng(11)
    X = G.make_pose(G.random_rotations(3, rng), rng.normal(size=(3, 3)) * 0.05)
    H = G.make_pose(G.random_rotations(4, rng), rng.normal(size=(4, 3)) * 0.05)
    d1, g1 = S.human_distance_grad(X, H, 0.5, 0.05)
    np.testing.assert_allclose(d1, S.human_distance(X, H, 0.5, 0.05), atol=1e-12)
    H[2, :3, 3] += 0.1  # in place
    d2, _ = S.human_distance_grad(X, H, 0.5, 0.05)
    np.testing.assert_allclose(d2, S.human_distance(X, H, 0.5, 0.05), atol=1e-12)
    assert not np.allclose(d1, d2)
    np.testing.assert_array_equal(S._human_vec6(H), G.pose_to_vec6(H))
