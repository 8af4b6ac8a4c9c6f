"""Numpy value and Jacobian of the grasp constraints on ``q_0`` (feasibility logit, grasp on object).

Both depend on ``q_0`` only through the grasp ``X_OG(q_0) = inv(X_WO_ref0) X_WG(q_0)``. With the
body twist ``xi = (rho, phi)`` of G (``X_OG exp(xi)``: ``dp = R drho``, ``dR = R hat(dphi)``, the
grasp model's convention) and Drake's spatial Jacobian ``J`` of G (rows ``omega; v`` in W, the
torch FK's :meth:`~jfto_drake.robot.PiperTorchFK.X_WG_and_jacobian`),
``d xi / d q_0 = [R_WG^T J_v; R_WG^T J_omega]`` (``inv(X_WO_ref0)`` is constant, so X_OG and X_WG
share their body twist). Each term then needs only its gradient in ``xi``:

- the classifier's logit: :meth:`GraspModel.logit_grad` (hand-written numpy MLP and encoding);
- the smooth minimum distance from G's origin to the object points
  (:meth:`JftoObjective.grasp_distance`): ``d = -tau logsumexp(-d_i / tau)``, ``d_i =
  sqrt(||p_OG - p_i||^2 + 1e-12)``, so ``dd/dp_OG = sum_i w_i (p_OG - p_i) / d_i`` with ``w =
  softmax(-d_i / tau)``, ``dd/drho = R_OG^T dd/dp_OG``, ``dd/dphi = 0``.

The robot's scene clearance at the grasp (:func:`robot_clearance_value_and_jac`) needs the
link poses instead: a sphere centre ``c`` on link L moves with ``dc/dq_j = w_j x (c - p_j)``
for the arm joints j that move L (axes ``w_j`` and origins ``p_j`` in W, the fingers held at
the carrying opening), and the field gives ``grad d(c)``.

The torch route (FK, the term and one backward pass per constraint, through eager autograd)
cost 2.7-3.2 ms CPU per evaluation and constraint in the cup's solve (``benchmarks/bench_planner.py``,
stop 15); this one shares one FK evaluation between the two constraints (cached on ``q_0``).
``tests/test_planning_q0_terms.py`` checks values and Jacobians against the torch route.
"""
from __future__ import annotations

import numpy as np
import torch

from jfto_drake.geometry import se3_inverse


class Q0Grasp:
    """``q_0 (6,) -> (X_OG (4, 4), d xi / d q_0 (6, 6))`` with the torch FK (no autograd), cached on ``q_0``."""

    def __init__(self, fk, X_WO_ref0) -> None:
        self.fk = fk
        self.X_OW = se3_inverse(X_WO_ref0.detach().numpy() if torch.is_tensor(X_WO_ref0) else X_WO_ref0)
        self._last: tuple | None = None

    def __call__(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q0 = np.asarray(q0, float).reshape(-1)
        if self._last is not None and np.array_equal(q0, self._last[0]):
            return self._last[1], self._last[2]
        with torch.no_grad():
            X_WG, J = self.fk.X_WG_and_jacobian(torch.as_tensor(q0[None]))
        X_WG, J = X_WG[0].numpy(), J[0].numpy()
        R_T = X_WG[:3, :3].T
        J_xi = np.concatenate([R_T @ J[3:], R_T @ J[:3]], axis=0)
        X_OG = self.X_OW @ X_WG
        self._last = (q0.copy(), X_OG, J_xi)
        return X_OG, J_xi

    def prime(self, q0: np.ndarray, X_OG: np.ndarray, J_xi: np.ndarray) -> None:
        """Remember ``X_OG`` and ``J_xi`` at ``q0``, computed by the caller from the same kinematics
        (``numpy_cost.NumpyCost``, which evaluates the FK at every waypoint anyway)."""
        self._last = (np.asarray(q0, float).reshape(-1).copy(), X_OG, J_xi)


def supports_numpy_q0(ctx) -> bool:
    """The context's FK gives the grasp frame's Jacobian (the torch Piper FK does; test stand-ins may not)."""
    return hasattr(ctx.fk, "X_WG_and_jacobian")


def logit_value_and_jac(q0_grasp: Q0Grasp, model):
    """``q_0 (6,) -> ([logit], (1, 6))`` of the grasp classifier at ``X_OG(q_0)``."""

    def value_and_jac(q0: np.ndarray):
        X_OG, J_xi = q0_grasp(q0)
        z, g = model.logit_grad(X_OG[None])
        return np.asarray(z, float).reshape(1), (np.asarray(g, float).reshape(1, 6) @ J_xi)

    return value_and_jac


def smooth_min(v: np.ndarray, tau: float) -> tuple[float, np.ndarray]:
    """``-tau logsumexp(-v / tau)`` of ``v`` (n,) and its gradient ``softmax(-v / tau)`` (n,)."""
    a = -v / tau
    amax = a.max()
    e = np.exp(a - amax)
    s = e.sum()
    return float(-tau * (amax + np.log(s))), e / s


def grasp_distance_and_grad(X_OG: np.ndarray, points_O: np.ndarray, tau: float) -> tuple[float, np.ndarray]:
    """The smooth minimum distance d from G's origin to ``points_O`` (N, 3) (``JftoObjective.grasp_distance``)
    and dd/dxi (6,) for ``X_OG exp(xi)``: ``dd/drho = R_OG^T dd/dp_OG``, ``dd/dphi = 0``."""
    dp = X_OG[:3, 3][None] - points_O
    d_i = np.sqrt((dp * dp).sum(-1) + 1e-12)
    d, w = smooth_min(d_i, tau)
    g_xi = np.zeros(6)
    g_xi[:3] = X_OG[:3, :3].T @ ((w / d_i) @ dp)
    return d, g_xi


def grasp_distance_value_and_jac(q0_grasp: Q0Grasp, points_O: np.ndarray, tau: float):
    """``q_0 (6,) -> ([d], (1, 6))``: the smooth minimum distance from G's origin to ``points_O``."""
    P = np.asarray(points_O.detach() if torch.is_tensor(points_O) else points_O, float).reshape(-1, 3)

    def value_and_jac(q0: np.ndarray):
        X_OG, J_xi = q0_grasp(q0)
        d, g_xi = grasp_distance_and_grad(X_OG, P, tau)
        return np.array([d]), (g_xi @ J_xi)[None]

    return value_and_jac


def supports_numpy_clearance(ctx, rsc) -> bool:
    """The context's FK gives link poses with joint axes, and the collision terms expose their spheres."""
    return (hasattr(ctx.fk, "link_poses_and_joint_axes") and hasattr(rsc, "sphere_link_index")
            and hasattr(ctx.field, "distance_and_gradient"))


def robot_clearance_value_and_jac(fk, rsc, field, tau: float):
    """``q_0 (6,) -> ([c], (1, 6))``: the smooth minimum over the robot's spheres of the scene
    clearance ``d(c_s) - r_s`` at one configuration, ``c = -tau logsumexp(-(d_s - r_s) / tau)``
    (the torch route's ``planner._robot_clearance_q0``), with ``dc/dq_j = sum_s w_s grad d(c_s) .
    (w_j x (c_s - p_j))``, ``w = softmax(-(d - r) / tau)``."""
    link = np.asarray(rsc.sphere_link_index, dtype=np.int64)
    c_L = np.asarray(rsc.sphere_centers_L, float)
    radii = np.asarray(rsc.sphere_radii.detach().cpu().numpy() if torch.is_tensor(rsc.sphere_radii)
                       else rsc.sphere_radii, float)
    moves = fk.joint_moves_link()[:, link].T[:, :, None]            # (S, 6, 1)
    opening = float(rsc.opening)

    def value_and_jac(q0: np.ndarray):
        with torch.no_grad():
            X, w, p_J = fk.link_poses_and_joint_axes(torch.as_tensor(np.asarray(q0, float).reshape(1, 6)), opening)
        X, w, p_J = X[0].numpy(), w[0].numpy(), p_J[0].numpy()
        c = np.einsum("sij,sj->si", X[link, :3, :3], c_L) + X[link, :3, 3]     # (S, 3)
        d, g = field.distance_and_gradient(c)
        value, wts = smooth_min(d - radii, tau)
        dc_dq = np.cross(w[None], c[:, None, :] - p_J[None]) * moves          # (S, 6, 3)
        jac = np.einsum("s,sk,sjk->j", wts, g, dc_dq)
        return np.array([value]), jac[None]

    return value_and_jac


def grasp_geometry_value_and_jac(q0_grasp: Q0Grasp, geometry):
    """``q_0 (6,) -> (v (V,), (V, 6))``: the smooth grasp tests at ``X_OG(q_0)``
    (:meth:`~jfto_drake.planning.grasp_geometry.GraspGeometry.values_and_jacobian`, numpy forward mode)."""

    def value_and_jac(q0: np.ndarray):
        X_OG, J_xi = q0_grasp(q0)
        v, J = geometry.values_and_jacobian(X_OG)
        return v, J @ J_xi

    return value_and_jac
