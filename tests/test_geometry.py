"""SE(3)/SO(3) math: round trips (near 0 and near pi), group axioms, torch == numpy,
closed forms, finite gradients at the identity, Haar sampling and normalisation."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from jfto_drake import geometry as G
from jfto_drake.geometry import lie_torch as GT

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, (3,), elements=finite)
vec6 = arrays(np.float64, (6,), elements=finite)


def _axis(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return np.array([1.0, 0.0, 0.0]) if n < 1e-3 else v / n


angles = st.one_of(
    st.floats(0.0, np.pi, allow_nan=False),
    st.sampled_from([0.0, 1e-12, 1e-8, 1e-6, 1e-4, 1e-3, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9, np.pi]),
)


@settings(max_examples=300, deadline=None)
@given(vec3, angles)
def test_so3_exp_log_roundtrip_including_0_and_pi(v, theta):
    phi = _axis(v) * theta
    R = G.so3_exp(phi)
    assert G.orthonormality_error(R) < 1e-12
    R2 = G.so3_exp(G.so3_log(R))
    assert np.abs(R2 - R).max() < 1e-10
    # log returns an angle in [0, pi] and the same vector away from the antipodal ambiguity
    back = G.so3_log(R)
    assert np.linalg.norm(back) <= np.pi + 1e-12
    if theta < np.pi - 1e-6:
        assert np.abs(back - phi).max() < 1e-8


@settings(max_examples=200, deadline=None)
@given(vec6, angles)
def test_se3_exp_log_roundtrip(xi, theta):
    xi = xi.copy()
    xi[3:] = _axis(xi[3:]) * theta
    X = G.se3_exp(xi)
    X2 = G.se3_exp(G.se3_log(X))
    assert np.abs(X2 - X).max() < 1e-9
    if theta < np.pi - 1e-6:
        assert np.abs(G.se3_log(X) - xi).max() < 1e-8


def test_group_axioms():
    rng = np.random.default_rng(1)
    X = G.se3_exp(rng.normal(size=(200, 6)))
    Y = G.se3_exp(rng.normal(size=(200, 6)))
    Z = G.se3_exp(rng.normal(size=(200, 6)))
    I = np.eye(4)
    # identity, inverse, associativity, closure (rotation stays orthonormal)
    assert np.abs(G.se3_compose(X, I) - X).max() < 1e-14
    assert np.abs(G.se3_compose(X, G.se3_inverse(X)) - I).max() < 1e-12
    assert np.abs(G.se3_compose(G.se3_compose(X, Y), Z) - G.se3_compose(X, G.se3_compose(Y, Z))).max() < 1e-12
    assert G.orthonormality_error(G.se3_compose(X, Y)[:, :3, :3]).max() < 1e-12
    # exp(xi) exp(-xi) = I and exp of a pure translation is that translation
    xi = rng.normal(size=(50, 6))
    assert np.abs(G.se3_exp(xi) @ G.se3_exp(-xi) - I).max() < 1e-12
    t = rng.normal(size=(50, 3))
    assert np.abs(G.se3_exp(np.concatenate([t, np.zeros((50, 3))], 1))[:, :3, 3] - t).max() < 1e-15


def test_closed_forms():
    # rotation by pi/2 about z maps x to y; rotation angle of it is pi/2
    R = G.so3_exp(np.array([0, 0, np.pi / 2]))
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    assert np.isclose(G.rotation_angle(R), np.pi / 2)
    # screw motion: rotate pi about z while translating (rho) -> known V(phi) rho
    xi = np.array([1.0, 0.0, 0.0, 0.0, 0.0, np.pi])
    X = G.se3_exp(xi)
    # V = I + (2/pi^2) K + (1/pi^2) K^2 with K = pi [z]x -> V e_x = (0, 2/pi, 0)
    assert np.allclose(X[:3, 3], [0.0, 2 / np.pi, 0.0], atol=1e-14)
    # the paper's pose distance
    X1 = G.make_pose(np.eye(3), [0.0, 0.0, 0.0])
    X2 = G.make_pose(G.so3_exp([0.3, 0.0, 0.0]), [0.3, 0.4, 0.0])
    assert np.isclose(G.pose_distance(X1, X2, gamma=0.7), 0.7 * 0.5 + 0.3 * 0.3)
    with pytest.raises(ValueError, match="gamma"):
        G.pose_distance(X1, X2, gamma=1.5)
    # perturbation is right multiplication
    eps = np.array([0.01, 0, 0, 0, 0, 0.02])
    assert np.allclose(G.perturb(X2, eps), X2 @ G.se3_exp(eps))


def test_rotation_vector_conversions_and_quaternions():
    rng = np.random.default_rng(2)
    R = G.random_rotations(500, rng)
    q = G.matrix_to_quat(R)
    assert np.all(q[:, 0] >= 0)
    assert np.abs(G.quat_to_matrix(q) - R).max() < 1e-12
    assert np.abs(G.rotvec_to_matrix(G.matrix_to_rotvec(R)) - R).max() < 1e-12
    u = G.pose_to_vec6(G.make_pose(R, rng.normal(size=(500, 3))))
    assert np.abs(G.vec6_to_pose(u)[:, :3, :3] - R).max() < 1e-12


def test_torch_matches_numpy():
    rng = np.random.default_rng(3)
    xi = rng.normal(size=(300, 6)) * 1.5
    X = G.se3_exp(xi)
    Xt = torch.tensor(X)
    assert np.abs(GT.se3_exp(torch.tensor(xi)).numpy() - X).max() < 1e-12
    assert np.abs(GT.se3_log(Xt).numpy() - G.se3_log(X)).max() < 1e-10
    assert np.abs(GT.so3_log(Xt[:, :3, :3]).numpy() - G.so3_log(X[:, :3, :3])).max() < 1e-10
    assert np.abs(GT.se3_inverse(Xt).numpy() - G.se3_inverse(X)).max() < 1e-13
    assert np.abs(GT.rotation_angle(Xt[:-1, :3, :3], Xt[1:, :3, :3]).numpy() - G.rotation_angle(X[:-1, :3, :3], X[1:, :3, :3])).max() < 1e-10
    assert np.abs(GT.pose_distance(Xt[:-1], Xt[1:], 0.4).numpy() - G.pose_distance(X[:-1], X[1:], 0.4)).max() < 1e-10
    phi = rng.normal(size=(100, 3))
    assert np.abs(GT.haar_log_density_expcoords(torch.tensor(phi)).numpy() - G.haar_log_density_expcoords(phi)).max() < 1e-12
    # near pi in torch too
    ax = rng.normal(size=(50, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    for th in (np.pi, np.pi - 1e-7):
        Rt = GT.so3_exp(torch.tensor(ax * th))
        assert (GT.so3_exp(GT.so3_log(Rt)) - Rt).abs().max() < 1e-10


def test_gradients_finite_at_identity_and_match_finite_differences():
    for fn in (lambda e: GT.se3_log(GT.se3_exp(e)), lambda e: GT.so3_log(GT.so3_exp(e[3:])),
               lambda e: GT.pose_to_vec6(GT.se3_exp(e)), lambda e: GT.haar_log_density_expcoords(e[3:])):
        e = torch.zeros(6, dtype=torch.float64, requires_grad=True)
        out = fn(e).sum()
        (g,) = torch.autograd.grad(out, e)
        assert torch.isfinite(g).all()
    # log(exp(e)) = e near the identity: the Jacobian is the identity
    e = torch.zeros(6, dtype=torch.float64)
    J = torch.autograd.functional.jacobian(lambda v: GT.se3_log(GT.se3_exp(v)), e)
    assert torch.allclose(J, torch.eye(6, dtype=torch.float64), atol=1e-12)
    # gradcheck away from the identity (random points, angles < pi)
    g = torch.Generator().manual_seed(0)
    x = (torch.rand(4, 6, generator=g, dtype=torch.float64) - 0.5) * 2.0
    assert torch.autograd.gradcheck(lambda v: GT.se3_log(GT.se3_exp(v)), (x.requires_grad_(),))
    # the paper's distance rotation-vector gradient is finite at coincident translations
    X1 = GT.se3_exp(torch.zeros(1, 6, dtype=torch.float64))
    xi = torch.zeros(1, 6, dtype=torch.float64, requires_grad=True)
    (gd,) = torch.autograd.grad(GT.pose_distance(GT.se3_exp(xi), X1).sum(), xi)
    assert torch.isfinite(gd).all()


def test_haar_sampling_is_uniform_and_density_normalised():
    rng = np.random.default_rng(4)
    R = G.random_rotations(200_000, rng)
    theta = G.rotation_angle(R)
    # Haar: the angle has density (1 - cos t)/pi on [0, pi] -> CDF (t - sin t)/pi
    for t in (0.5, 1.0, 2.0, 3.0):
        assert abs(np.mean(theta < t) - (t - np.sin(t)) / np.pi) < 0.004
    # the axis is uniform on the sphere: mean of each coordinate ~ 0
    axis = G.so3_log(R) / np.maximum(theta[:, None], 1e-12)
    assert np.abs(axis.mean(0)).max() < 0.01
    # Haar density in exponential coordinates integrates to 1 over the ball |phi| < pi
    n = 400_000
    phi = rng.uniform(-np.pi, np.pi, size=(n, 3))
    inside = np.linalg.norm(phi, axis=1) < np.pi
    mass = np.exp(G.haar_log_density_expcoords(phi[inside])).sum() * (2 * np.pi) ** 3 / n
    assert abs(mass - 1.0) < 0.01
    # torch sampler agrees in law (angle CDF)
    Rt = GT.random_rotations(50_000, torch.Generator().manual_seed(0))
    tt = GT.rotation_angle(Rt).numpy()
    assert abs(np.mean(tt < 2.0) - (2.0 - np.sin(2.0)) / np.pi) < 0.01


def test_project_to_so3():
    rng = np.random.default_rng(5)
    R = G.random_rotations(20, rng)
    noisy = R + 1e-3 * rng.normal(size=R.shape)
    P = G.project_to_so3(noisy)
    assert G.orthonormality_error(P).max() < 1e-12
    assert np.abs(P - R).max() < 5e-3
    assert G.orthonormality_error(noisy).min() > 1e-5


def test_cross3_equals_numpy_cross_with_broadcasting():
    from jfto_drake.geometry import cross3

    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(4, 7, 3)), rng.normal(size=(7, 3))
    np.testing.assert_allclose(cross3(a, b), np.cross(a, b), atol=1e-15)
    np.testing.assert_allclose(cross3(b[:1], a), np.cross(b[:1], a), atol=1e-15)
    np.testing.assert_array_equal(cross3([1.0, 0, 0], [0, 1.0, 0]), [0, 0, 1.0])
