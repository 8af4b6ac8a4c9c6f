"""Human similarity D_H and the grasp score S_G = sigma(f(E(X_OG))) - lambda D_H(X_OG).

``D_SE3(X1, X2) = gamma ||t1 - t2||_2 + (1 - gamma) ||phi1 - phi2||_1`` (paper Sec. IV-D,
``geometry.pose_distance``), phi the rotation vector (angle in [0, pi]).
``D_H(X) = min_h D_SE3(X, X_h)`` over the human grasps X_h (K, 4, 4) in O.

Which minimum where:

- the hard minimum (``tau=None``) is the paper's D_H; reports and metrics
  (``grasp_human_distance``) use it;
- the smooth minimum ``-tau log sum_h exp(-D_SE3(X, X_h) / tau)`` (``tau > 0``, metres
  of D_SE3) is for gradient-based optimisation with several human grasps: its gradient
  is a softmax-weighted mix instead of jumping between grasps. It lies in
  ``[min - tau log K, min]``, so it equals the hard minimum for K = 1.

Both inherit D_SE3's kinks: the L1 norm at phi1 = phi2 and the jump of the rotation
vector at angle pi (the paper's definition, kept as is).
"""
from __future__ import annotations

import numpy as np

from jfto_drake import geometry as G


def _check_human(X_h, name: str = "X_OG_human"):
    if X_h.ndim != 3 or tuple(X_h.shape[1:]) != (4, 4) or X_h.shape[0] < 1:
        raise ValueError(f"{name} must hold at least one pose, shape (K, 4, 4), got {tuple(X_h.shape)}")


def human_distance(X_OG: np.ndarray, X_OG_human: np.ndarray, gamma: float = 0.5, tau: float | None = None) -> np.ndarray:
    """D_H (N,) of poses X_OG (N, 4, 4) to human grasps (K, 4, 4), numpy."""
    X = np.asarray(X_OG, float).reshape(-1, 4, 4)
    H = np.asarray(X_OG_human, float)
    _check_human(H)
    D = G.pose_distance(X[:, None], H[None], gamma)  # (N, K)
    if tau is None:
        return D.min(1)
    if not tau > 0:
        raise ValueError(f"smooth-min temperature tau must be > 0 (or None for the hard min), got {tau}")
    m = D.min(1, keepdims=True)
    return (m - tau * np.log(np.exp(-(D - m) / tau).sum(1, keepdims=True)))[:, 0]


def human_distance_grad(X_OG: np.ndarray, X_OG_human: np.ndarray, gamma: float = 0.5,
                        tau: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(D_H (N,), d D_H(X exp(xi)) / d xi at 0 (N, 6)), xi = (rho, phi) in G, numpy in closed form.

    ``dt = R drho`` and ``d phi = J_r^{-1}(phi) d phi_body`` (``geometry.so3_right_jacobian_inv``);
    the position norm is the torch route's ``sqrt(|d|^2 + 1e-24)`` (``human_distance_torch``), the
    L1 norm's derivative at 0 is 0 as in torch. The smooth minimum's gradient is the
    softmax(-D / tau)-weighted mix, the hard minimum's that of the nearest human grasp."""
    X = np.asarray(X_OG, float).reshape(-1, 4, 4)
    H = np.asarray(X_OG_human, float)
    _check_human(H)
    if tau is not None and not tau > 0:
        raise ValueError(f"smooth-min temperature tau must be > 0 (or None for the hard min), got {tau}")
    u, uh = G.pose_to_vec6(X), G.pose_to_vec6(H)
    dt = u[:, None, :3] - uh[None, :, :3]                                 # (N, K, 3)
    n = np.sqrt((dt * dt).sum(-1) + 1e-24)
    dphi = u[:, None, 3:] - uh[None, :, 3:]
    D = gamma * n + (1 - gamma) * np.abs(dphi).sum(-1)                    # (N, K)
    R = X[:, :3, :3]
    g_rho = gamma * np.einsum("nij,nki->nkj", R, dt / n[..., None])     # R^T (dt / n)
    g_phi = (1 - gamma) * np.einsum("nij,nki->nkj", G.so3_right_jacobian_inv(u[:, 3:]), np.sign(dphi))
    g = np.concatenate([g_rho, g_phi], axis=-1)                          # (N, K, 6)
    if tau is None:
        k = D.argmin(1)
        idx = np.arange(len(X))
        return D[idx, k], g[idx, k]
    m = D.min(1, keepdims=True)
    e = np.exp(-(D - m) / tau)
    w = e / e.sum(1, keepdims=True)
    return (m - tau * np.log(e.sum(1, keepdims=True)))[:, 0], np.einsum("nk,nkj->nj", w, g)


def human_distance_torch(X_OG, X_OG_human, gamma: float = 0.5, tau: float | None = None):
    """D_H (N,) for tensors X_OG (N, 4, 4), X_OG_human (K, 4, 4); differentiable in X_OG."""
    import torch

    from jfto_drake.geometry import lie_torch as GT

    _check_human(X_OG_human)
    D = GT.pose_distance(X_OG[:, None], X_OG_human[None].to(X_OG.dtype), gamma)
    if tau is None:
        return D.min(1).values
    if not tau > 0:
        raise ValueError(f"smooth-min temperature tau must be > 0 (or None for the hard min), got {tau}")
    return -tau * torch.logsumexp(-D / tau, dim=1)


def grasp_score(model, X_OG: np.ndarray, X_OG_human: np.ndarray, lam: float = 1.0, gamma: float = 0.5,
                tau: float | None = None) -> np.ndarray:
    """S_G (N,) = model.feasibility(X_OG) - lam * D_H(X_OG), numpy."""
    return model.feasibility(X_OG) - lam * human_distance(X_OG, X_OG_human, gamma, tau)


def grasp_score_torch(model, X_OG, X_OG_human, lam: float = 1.0, gamma: float = 0.5, tau: float | None = None):
    """S_G (N,) = sigma(f(E(X_OG))) - lam * D_H(X_OG) for tensors, differentiable in X_OG."""
    return model.feasibility_torch(X_OG) - lam * human_distance_torch(X_OG, X_OG_human, gamma, tau)


def grasp_score_grad(model, X_OG: np.ndarray, X_OG_human: np.ndarray, lam: float = 1.0, gamma: float = 0.5,
                     tau: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(S_G (N,), d S_G(X exp(xi)) / d xi at 0 (N, 6)), xi = (rho, phi) in G.

    Feasibility through the model's numpy fast path, D_H in closed form (:func:`human_distance_grad`).
    """
    X = np.asarray(X_OG, float).reshape(-1, 4, 4)
    f, g_f = model.feasibility_grad(X)
    d, g_d = human_distance_grad(X, X_OG_human, gamma, tau)
    return f - lam * d, g_f - lam * g_d
