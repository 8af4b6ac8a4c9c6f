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

Both inherit D_SE3's L1 kink at phi1 = phi2. The rotation vector itself jumps where a
rotation's angle crosses pi (the paper's definition): ``wrap=False`` keeps that, ``wrap=True``
(the planner's S_G with ``ProblemCfg.grasp_rotvec_wrap``) makes D_H continuous there. A rotation of
angle t > pi/2 also has the exponential coordinate ``phi (1 - 2 pi / t)`` (angle 2 pi - t, the
other side of the cut), and the rotation term is the smallest L1 difference over the
coordinates of the two rotations: as an angle crosses pi its two coordinates swap, so the set
and its minimum move continuously. Where the canonical coordinates are the closest pair (every
rotation within pi/2 of pi of neither, or close to each other) it equals the paper's term. The
limit pi/2 keeps the second coordinate's angle below 3 pi / 2, where ``J_r^{-1}`` is finite; a
minimum that switches at it lies more than pi/2 away in the L1 norm.
Why: a grasp at exactly angle pi (saw's human grasps, rotations by pi about (1, 0, 1)/sqrt 2) has
D_H jump by 3.7 under a 1e-4 rad turn; SNOPT stopped at its start there (info 41). The trade-off
measured on the benchmark is in ``ProblemCfg``'s docstring.
"""
from __future__ import annotations

import numpy as np

from jfto_drake import geometry as G

#: angle above which a rotation also offers its second exponential coordinate (``wrap``)
WRAP_MIN_ANGLE = 0.5 * np.pi


def _rotvec_pairs(phi: np.ndarray, phi_h: np.ndarray, wrap: bool) -> tuple[np.ndarray, np.ndarray]:
    """(d (N, K, 3), r): the closest coordinate pair's difference ``r - r_h`` and the coordinate
    ``r`` of the first rotation it uses, for rotation vectors phi (N, 3), phi_h (K, 3); without
    ``wrap`` the canonical ones, r = phi (N, 1, 3) (one per rotation, broadcasting over K)."""
    if not wrap:
        return phi[:, None] - phi_h[None], phi[:, None]

    def reps(v):  # (M, 2, 3) coordinates, (M, 2) which exist
        t = np.linalg.norm(v, axis=-1, keepdims=True)
        ok = t[:, 0] > WRAP_MIN_ANGLE
        alt = v * (1.0 - 2.0 * np.pi / np.where(ok[:, None], t, 1.0))
        return np.stack([v, alt], 1), np.stack([np.ones_like(ok), ok], 1)

    r, m = reps(phi)
    rh, mh = reps(phi_h)
    d = r[:, None, :, None] - rh[None, :, None, :]                           # (N, K, 2, 2, 3)
    L = np.where(m[:, None, :, None] & mh[None, :, None, :], np.abs(d).sum(-1), np.inf)
    N, K = len(phi), len(phi_h)
    k = L.reshape(N, K, 4).argmin(-1)                                         # (N, K)
    n_idx, h_idx = np.arange(N)[:, None], np.arange(K)[None]
    return d.reshape(N, K, 4, 3)[n_idx, h_idx, k], r[n_idx, k // 2]


def _rotvec_pairs_torch(phi, phi_h):
    """The wrapped L1 rotation term (N, K) of :func:`_rotvec_pairs` for tensors, differentiable in phi."""
    import torch

    def reps(v):
        t = v.norm(dim=-1, keepdim=True)
        ok = t[:, 0] > WRAP_MIN_ANGLE
        alt = v * (1.0 - 2.0 * np.pi / torch.where(ok[:, None], t, torch.ones_like(t)))
        return torch.stack([v, alt], 1), torch.stack([torch.ones_like(ok), ok], 1)

    r, m = reps(phi)
    rh, mh = reps(phi_h)
    L = (r[:, None, :, None] - rh[None, :, None, :]).abs().sum(-1)          # (N, K, 2, 2)
    L = torch.where(m[:, None, :, None] & mh[None, :, None, :], L, torch.full_like(L, float("inf")))
    return L.flatten(2).min(-1).values


def _check_human(X_h, name: str = "X_OG_human"):
    if X_h.ndim != 3 or tuple(X_h.shape[1:]) != (4, 4) or X_h.shape[0] < 1:
        raise ValueError(f"{name} must hold at least one pose, shape (K, 4, 4), got {tuple(X_h.shape)}")


def _pair_distance(X: np.ndarray, H: np.ndarray, gamma: float, wrap: bool) -> np.ndarray:
    """D_SE3 (N, K) of poses X (N, 4, 4) to H (K, 4, 4); ``wrap=False`` is ``geometry.pose_distance``."""
    if not wrap:
        return G.pose_distance(X[:, None], H[None], gamma)
    u, uh = G.pose_to_vec6(X), G.pose_to_vec6(H)
    dphi, _ = _rotvec_pairs(u[:, 3:], uh[:, 3:], True)
    return gamma * np.linalg.norm(u[:, None, :3] - uh[None, :, :3], axis=-1) + (1 - gamma) * np.abs(dphi).sum(-1)


def human_distance(X_OG: np.ndarray, X_OG_human: np.ndarray, gamma: float = 0.5, tau: float | None = None,
                   wrap: bool = False) -> np.ndarray:
    """D_H (N,) of poses X_OG (N, 4, 4) to human grasps (K, 4, 4), numpy (``wrap``: module doc)."""
    X = np.asarray(X_OG, float).reshape(-1, 4, 4)
    H = np.asarray(X_OG_human, float)
    _check_human(H)
    D = _pair_distance(X, H, gamma, wrap)  # (N, K)
    if tau is None:
        return D.min(1)
    if not tau > 0:
        raise ValueError(f"smooth-min temperature tau must be > 0 (or None for the hard min), got {tau}")
    m = D.min(1, keepdims=True)
    return (m - tau * np.log(np.exp(-(D - m) / tau).sum(1, keepdims=True)))[:, 0]


_HUMAN_VEC6: dict = {}


def _human_vec6(H: np.ndarray) -> np.ndarray:
    """``pose_to_vec6`` of the human grasps (K, 4, 4), remembered by value (a solver evaluates S_G's
    gradient hundreds of times against the same few human grasps); at most 16 sets kept."""
    key = (H.shape, H.tobytes())
    u = _HUMAN_VEC6.get(key)
    if u is None:
        if len(_HUMAN_VEC6) >= 16:
            _HUMAN_VEC6.clear()
        u = _HUMAN_VEC6[key] = G.pose_to_vec6(H)
        u.setflags(write=False)
    return u


def human_distance_grad(X_OG: np.ndarray, X_OG_human: np.ndarray, gamma: float = 0.5,
                        tau: float | None = None, wrap: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(D_H (N,), d D_H(X exp(xi)) / d xi at 0 (N, 6)), xi = (rho, phi) in G, numpy in closed form.

    ``dt = R drho`` and ``d phi = J_r^{-1}(phi) d phi_body`` (``geometry.so3_right_jacobian_inv``);
    the position norm is the torch route's ``sqrt(|d|^2 + 1e-24)`` (``human_distance_torch``), the
    L1 norm's derivative at 0 is 0 as in torch. The smooth minimum's gradient is the
    softmax(-D / tau)-weighted mix, the hard minimum's that of the nearest human grasp. With
    ``wrap`` the rotation term's gradient is that of the closest coordinate pair."""
    X = np.asarray(X_OG, float).reshape(-1, 4, 4)
    H = np.asarray(X_OG_human, float)
    _check_human(H)
    if tau is not None and not tau > 0:
        raise ValueError(f"smooth-min temperature tau must be > 0 (or None for the hard min), got {tau}")
    u, uh = G.pose_to_vec6(X), _human_vec6(H)
    dt = u[:, None, :3] - uh[None, :, :3]                                 # (N, K, 3)
    n = np.sqrt((dt * dt).sum(-1) + 1e-24)
    dphi, r = _rotvec_pairs(u[:, 3:], uh[:, 3:], wrap)                    # (N, K, 3) each
    D = gamma * n + (1 - gamma) * np.abs(dphi).sum(-1)                    # (N, K)
    R = X[:, :3, :3]
    g_rho = gamma * np.einsum("nij,nki->nkj", R, dt / n[..., None])     # R^T (dt / n)
    # every exponential coordinate r of X moves by J_r^{-1}(r) d under X exp(d) (|r| < 2 pi):
    # J_r^{-1}(r)^T sign(dphi), one J per rotation without wrap, per pair with it
    g_phi = (1 - gamma) * (np.swapaxes(G.so3_right_jacobian_inv(r), -1, -2) @ np.sign(dphi)[..., None])[..., 0]
    g = np.concatenate([g_rho, g_phi], axis=-1)                          # (N, K, 6)
    if tau is None:
        k = D.argmin(1)
        idx = np.arange(len(X))
        return D[idx, k], g[idx, k]
    m = D.min(1, keepdims=True)
    e = np.exp(-(D - m) / tau)
    w = e / e.sum(1, keepdims=True)
    return (m - tau * np.log(e.sum(1, keepdims=True)))[:, 0], np.einsum("nk,nkj->nj", w, g)


def human_distance_torch(X_OG, X_OG_human, gamma: float = 0.5, tau: float | None = None, wrap: bool = False):
    """D_H (N,) for tensors X_OG (N, 4, 4), X_OG_human (K, 4, 4); differentiable in X_OG."""
    import torch

    from jfto_drake.geometry import lie_torch as GT

    _check_human(X_OG_human)
    if wrap:
        u, uh = GT.pose_to_vec6(X_OG), GT.pose_to_vec6(X_OG_human.to(X_OG.dtype))
        d = u[:, None, :3] - uh[None, :, :3]
        D = gamma * torch.sqrt((d * d).sum(-1) + 1e-24) + (1 - gamma) * _rotvec_pairs_torch(u[:, 3:], uh[:, 3:])
    else:
        D = GT.pose_distance(X_OG[:, None], X_OG_human[None].to(X_OG.dtype), gamma)
    if tau is None:
        return D.min(1).values
    if not tau > 0:
        raise ValueError(f"smooth-min temperature tau must be > 0 (or None for the hard min), got {tau}")
    return -tau * torch.logsumexp(-D / tau, dim=1)


def grasp_score(model, X_OG: np.ndarray, X_OG_human: np.ndarray, lam: float = 1.0, gamma: float = 0.5,
                tau: float | None = None, wrap: bool = False) -> np.ndarray:
    """S_G (N,) = model.feasibility(X_OG) - lam * D_H(X_OG), numpy."""
    return model.feasibility(X_OG) - lam * human_distance(X_OG, X_OG_human, gamma, tau, wrap)


def grasp_score_torch(model, X_OG, X_OG_human, lam: float = 1.0, gamma: float = 0.5, tau: float | None = None,
                      wrap: bool = False):
    """S_G (N,) = sigma(f(E(X_OG))) - lam * D_H(X_OG) for tensors, differentiable in X_OG."""
    return model.feasibility_torch(X_OG) - lam * human_distance_torch(X_OG, X_OG_human, gamma, tau, wrap)


def grasp_score_grad(model, X_OG: np.ndarray, X_OG_human: np.ndarray, lam: float = 1.0, gamma: float = 0.5,
                     tau: float | None = None, wrap: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(S_G (N,), d S_G(X exp(xi)) / d xi at 0 (N, 6)), xi = (rho, phi) in G.

    Feasibility through the model's numpy fast path, D_H in closed form (:func:`human_distance_grad`).
    """
    X = np.asarray(X_OG, float).reshape(-1, 4, 4)
    f, g_f = model.feasibility_grad(X)
    d, g_d = human_distance_grad(X, X_OG_human, gamma, tau, wrap)
    return f - lam * d, g_f - lam * g_d
