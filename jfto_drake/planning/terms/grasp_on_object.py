"""S_O, G's origin on the object, and the ``grasp_on_object`` constraint.

``d(X_OG)``: the smooth minimum (temperature ``grasp_contact_softmin_m``, a lower bound) of the
distance from G's origin to the object points, ``d = -tau logsumexp(-d_i / tau)``,
``d_i = sqrt(||p_OG - p_i||^2 + 1e-12)``; its gradient ``dd/dp_OG = sum_i w_i (p_OG - p_i) / d_i``
(``w = softmax(-d_i / tau)``), ``dd/drho = R_OG^T dd/dp_OG``, ``dd/dphi = 0``.

S_O = ``sqrt(h^2 + delta^2) - delta`` with ``h = max(d - grasp_contact_tol_m, 0)``, delta = 1 mm:
zero on the object, C1, ~h beyond. The classifier alone does not keep G on the object: it
extrapolates far from its training grasps.

``grasp_on_object``: ``d(X_OG(q_0)) <= max(grasp_on_object_tol_m, d_start + grasp_on_object_slack_m)``,
``d_start`` at the start's grasp, so a grasp across a thick part may stay as deep as it started.
S_O alone does not hold G there where the demonstrated motion pulls harder (S_T's slopes are
~100 per cm). Adam's form: ``1e5 relu(d - grasp_contact_tol_m)^2`` (1 at 3 mm beyond).
"""
from __future__ import annotations

import numpy as np
import torch

from .base import Q0Constraint, Term
from .kinematics import smooth_min

#: Adam's penalty weight per m^2 beyond the tolerance (also the smooth grasp tests')
ON_OBJECT_PENALTY = 1e5
DELTA_M = 1e-3


def grasp_distance_torch(X_OG: torch.Tensor, points_O: torch.Tensor, tau: float) -> torch.Tensor:
    """``d`` (B,) for ``X_OG`` (B, 4, 4) and ``points_O`` (P, 3)."""
    dp = points_O[None] - X_OG[:, None, :3, 3]
    d = torch.sqrt((dp * dp).sum(-1) + 1e-12)
    return -tau * torch.logsumexp(-d / tau, dim=-1)


def grasp_distance_and_grad(X_OG: np.ndarray, points_O: np.ndarray, tau: float) -> tuple[float, np.ndarray]:
    """``d`` and dd/dxi (6,) for ``X_OG exp(xi)``, in numpy."""
    dp = X_OG[:3, 3][None] - points_O
    d_i = np.sqrt((dp * dp).sum(-1) + 1e-12)
    d, w = smooth_min(d_i, tau)
    g_xi = np.zeros(6)
    g_xi[:3] = X_OG[:3, :3].T @ ((w / d_i) @ dp)
    return d, g_xi


class GraspOnObject(Term):
    """S_O over ``points_O`` (P, 3) torch, with tolerance ``tol`` and temperature ``tau`` (m)."""

    key = "S_O"
    has_numpy = True

    def __init__(self, points_O: torch.Tensor, tol: float, tau: float) -> None:
        self.points_O, self.tol, self.tau = points_O, float(tol), float(tau)
        self.points_np = points_O.detach().cpu().numpy()

    def weight(self, cfg) -> float:
        return -cfg.grasp_contact_weight

    def torch(self, k) -> torch.Tensor:
        h = torch.relu(grasp_distance_torch(k.X_OG, self.points_O, self.tau) - self.tol)
        return torch.sqrt(h * h + DELTA_M * DELTA_M) - DELTA_M

    def numpy(self, k):
        d, g_d = grasp_distance_and_grad(k.X_OG, self.points_np, self.tau)
        h = max(d - self.tol, 0.0)
        root = np.sqrt(h * h + DELTA_M * DELTA_M)
        return float(root - DELTA_M), None, ((h / root) * g_d if h > 0 else np.zeros(6))


class GraspOnObjectBound(Q0Constraint):
    """``d(X_OG(q_0)) <= upper`` (m) over ``points_O`` (P, 3), temperature ``tau``; Adam's penalty beyond
    ``penalty_tol``."""

    name = "grasp_on_object"

    def __init__(self, points_O, tau: float, upper: float, penalty_tol: float) -> None:
        self.points_O = torch.as_tensor(points_O, dtype=torch.float64).reshape(-1, 3)
        self.points_np = self.points_O.numpy()
        self.tau, self.penalty_tol = float(tau), float(penalty_tol)
        self.lo, self.hi = np.array([-np.inf]), np.array([float(upper)])

    def torch(self, X_OG, q0):
        return grasp_distance_torch(X_OG, self.points_O, self.tau)[:, None]

    def numpy(self, q0_grasp):
        P, tau = self.points_np, self.tau

        def value_and_jac(q0: np.ndarray):
            X_OG, J_xi = q0_grasp(q0)
            d, g_xi = grasp_distance_and_grad(X_OG, P, tau)
            return np.array([d]), (g_xi @ J_xi)[None]

        return value_and_jac

    def penalty(self, X_OG, q0):
        d = grasp_distance_torch(X_OG, self.points_O, self.tau)
        return ON_OBJECT_PENALTY * torch.relu(d - self.penalty_tol) ** 2
