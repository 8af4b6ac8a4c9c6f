"""The Drake cost of the joint method, ``-score(q)`` and its gradient, in numpy.

The same function as :meth:`JftoObjective.flat_cost`'s torch form (``tests/test_planning_numpy_cost.py``
checks value and gradient against it), evaluated without autograd: in the cup's T = 32 solve torch's
forward and backward passes over ~1500 small tensor operations cost more than the arithmetic.
One FK pass (``fk.link_poses_and_joint_axes``, the fingers at the carrying opening) gives every
link pose and the arm joints' axes ``w_j`` and origins ``p_j`` in W at every waypoint; from them

- the grasp frame G at every waypoint, ``X_WG_t = X_W6,t X_6G``, and its body Jacobian ``Jb_t``
  (rows ``rho = R_WG^T v``, ``phi = R_WG^T omega``, ``v_j = w_j x (p_G - p_j)``, ``omega_j = w_j``);
- the grasp ``X_OG = inv(X_WO_ref0) X_WG_0`` (its body twist is G's at t = 0: ``J_xi = Jb_0``) and the
  carried object ``X_WO_t = X_WG_t inv(X_OG)``. A body twist ``xi`` of G at waypoint t moves the
  object by ``X_WO_t exp(Ad_{X_OG} xi)``; a twist of the grasp moves it by ``exp(-Ad_{X_OG} xi)``;

then each term needs only its own gradient:

- S_T: the density's numpy fast path (``FlowDensity.log_prob_and_grad``, d/deps for ``X exp(eps)``),
  through the soft floor, averaged over the waypoints;
- S_G: ``grasp.grasp_score_grad`` at ``X_OG`` (the objective's ``grasp_score_grad``);
- S_C: ``RobotSceneCollision.score_and_gradients`` from the same FK pass;
- S_O: the smooth hinge of the smooth-minimum distance from G's origin to the grasp points;
- the smoothness term ``sum |q_{t+1} - q_t|^2``.

It primes the objective's :class:`~jfto_drake.planning.q0_terms.Q0Grasp` with ``X_OG`` and ``J_xi``,
so the program's q_0 constraints, evaluated next at the same point, need no FK of their own.
"""
from __future__ import annotations

import numpy as np
import torch

from jfto_drake.geometry import cross3, hat, se3_inverse

from .q0_terms import grasp_distance_and_grad


def supports_numpy_cost(obj, density, rsc) -> bool:
    """The joint objective's pieces all have numpy gradients: a flow density with its fast path, the
    numpy S_G and grasp map (``obj.q0_grasp``, ``obj.grasp_score_grad``), the FK's joint axes, and the
    collision module's term (not a points-and-score stand-in) when S_C counts."""
    cfg = obj.cfg
    if cfg.trajectory_term != "flow" or density is None or not hasattr(density, "log_prob_and_grad") \
            or getattr(density, "fnet", None) is None:
        return False
    if obj.q0_grasp is None or not hasattr(obj.fk, "link_poses_and_joint_axes"):
        return False
    if cfg.beta > 0 and obj.grasp_score is not None and obj.grasp_score_grad is None:
        return False
    if cfg.gamma > 0 and obj.collision_term is None and obj.collision_score is not None:
        return False
    return not (cfg.gamma > 0 and obj.collision_term is not None and not hasattr(rsc, "score_and_gradients"))


class NumpyCost:
    """``x (6(T+1),) -> (-score, grad)`` of ``obj`` (a flow :class:`JftoObjective`) in numpy.

    Args:
        obj: the objective (its cfg, phase, grasp points, ``q0_grasp``, ``grasp_score_grad``).
        density: a ``FlowDensity`` (``log_prob_and_grad`` on the fast path).
        rsc: the collision module's ``RobotSceneCollision`` of the same FK and opening, or None
            when ``obj.cfg.gamma == 0`` or the objective has no collision term.
    """

    def __init__(self, obj, density, rsc) -> None:
        self.obj, self.density, self.rsc = obj, density, rsc
        self.cfg = obj.cfg
        fk = obj.fk
        self.fk = fk
        self.T1 = obj.n_waypoints
        self.phase = obj.phase.detach().cpu().numpy()
        self.X_OW = se3_inverse(obj.X_WO_ref0.detach().cpu().numpy())
        self.X_6G = fk.X_6G
        self.i6 = list(fk.link_names).index("link6")
        self.opening = float(rsc.opening) if rsc is not None else float(obj.opening)
        gp = obj.grasp_points_O
        self.grasp_points = None if gp is None or len(gp) == 0 else gp.detach().cpu().numpy()
        self.use_S_G = obj.grasp_score is not None and self.cfg.beta > 0
        self.use_S_C = obj.collision_term is not None and self.cfg.gamma > 0
        self.use_S_O = self.cfg.grasp_contact_weight > 0 and self.grasp_points is not None

    def kinematics(self, q: np.ndarray):
        """Link poses (T+1, L, 4, 4), joint axes and origins (T+1, 6, 3), X_WG (T+1, 4, 4) and G's
        body Jacobians (T+1, 6, 6) at ``q`` (T+1, 6)."""
        if hasattr(self.fk, "link_poses_and_joint_axes_np"):
            X, w, p_J = self.fk.link_poses_and_joint_axes_np(q, self.opening)
        else:
            with torch.no_grad():
                X, w, p_J = (a.numpy() for a in self.fk.link_poses_and_joint_axes(torch.as_tensor(q), self.opening))
        X_WG = X[:, self.i6] @ self.X_6G
        R, p_G = X_WG[:, :3, :3], X_WG[:, :3, 3]
        J_w = np.swapaxes(w, 1, 2)                                           # (T1, 3, 6) omega columns
        J_v = np.swapaxes(cross3(w, p_G[:, None] - p_J), 1, 2)              # (T1, 3, 6)
        Rt = np.swapaxes(R, 1, 2)
        Jb = np.concatenate([Rt @ J_v, Rt @ J_w], axis=1)                     # (T1, 6, 6) rows rho; phi
        return (X, w, p_J), X_WG, Jb

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        cfg, T1 = self.cfg, self.T1
        q = np.asarray(x, float).reshape(T1, 6)
        kin, X_WG, Jb = self.kinematics(q)
        X_OG = self.X_OW @ X_WG[0]
        J_xi = Jb[0]
        if hasattr(self.obj.q0_grasp, "prime"):
            self.obj.q0_grasp.prime(q[0], X_OG, J_xi)
        X_GO = se3_inverse(X_OG)
        R_OG, p_OG = X_OG[:3, :3], X_OG[:3, 3]
        Ad = np.zeros((6, 6))                                                # Ad_{X_OG}, twists (rho, phi)
        Ad[:3, :3] = Ad[3:, 3:] = R_OG
        Ad[:3, 3:] = hat(p_OG) @ R_OG
        score = 0.0
        g_q = np.zeros((T1, 6))
        g_xi = np.zeros(6)                                                   # d score / d (grasp twist)
        # S_T: mean soft-floored log-density of the carried object
        lp, g_eps = self.density.log_prob_and_grad(X_WG @ X_GO, self.phase)
        lp_f, dlp = _soft_floor(lp, cfg.log_prob_floor)
        score += cfg.alpha * float(lp_f.mean())
        g_eps = (cfg.alpha / T1) * dlp[:, None] * g_eps                       # (T1, 6)
        g_G = g_eps @ Ad                                                     # per waypoint, in G's twist
        g_q += np.einsum("ti,tij->tj", g_G, Jb)
        g_xi -= g_G.sum(0)
        if self.use_S_G:
            S_G, g = self.obj.grasp_score_grad(X_OG)
            score += cfg.beta * float(S_G)
            g_xi += cfg.beta * np.asarray(g, float).reshape(6)
        if self.use_S_C:
            S_C, dq, dxi = self.rsc.score_and_gradients(q, X_OG, kinematics=kin)
            score -= cfg.gamma * S_C
            g_q -= cfg.gamma * dq
            g_xi -= cfg.gamma * dxi
        if self.use_S_O:
            S_O, dS_O = self._on_object(X_OG)
            score -= cfg.grasp_contact_weight * S_O
            g_xi -= cfg.grasp_contact_weight * dS_O
        dq_t = q[1:] - q[:-1]
        score -= cfg.smooth_weight * float((dq_t * dq_t).sum())
        g_q[1:] -= 2 * cfg.smooth_weight * dq_t
        g_q[:-1] += 2 * cfg.smooth_weight * dq_t
        g_q[0] += g_xi @ J_xi
        return -score, -g_q.reshape(-1)

    def _on_object(self, X_OG: np.ndarray) -> tuple[float, np.ndarray]:
        """S_O and dS_O/dxi (``JftoObjective.grasp_on_object``): ``sqrt(h^2 + delta^2) - delta``,
        ``h = max(d - tol, 0)``, d the smooth-minimum distance from G's origin to the grasp points."""
        delta = 1e-3
        d, g_d = grasp_distance_and_grad(X_OG, self.grasp_points, self.cfg.grasp_contact_softmin_m)
        h = max(d - self.cfg.grasp_contact_tol_m, 0.0)
        root = np.sqrt(h * h + delta * delta)
        return float(root - delta), (h / root) * g_d if h > 0 else np.zeros(6)


def _soft_floor(lp: np.ndarray, floor: float | None) -> tuple[np.ndarray, np.ndarray]:
    """``objective.soft_floor`` and its derivative."""
    if floor is None:
        return lp, np.ones_like(lp)
    above = lp >= floor
    x = np.maximum(floor - lp, 0.0)
    return np.where(above, lp, floor - np.log1p(x)), np.where(above, 1.0, 1.0 / (1.0 + x))
