"""The kinematic quantities every term reads, computed once per evaluation.

``X_OG = inv(X_WO_ref0) X_WG(q_0)`` is the grasp and ``X_WO_t = X_WG(q_t) inv(X_OG)`` the carried
object. In numpy, G's body Jacobian at every waypoint comes from one FK pass (the arm joints'
axes ``w_j`` and origins ``p_j`` in W: ``v_j = w_j x (p_G - p_j)``, ``omega_j = w_j``, rotated into
G), so a body twist ``xi`` of G at waypoint t moves the object by ``X_WO_t exp(Ad_{X_OG} xi)`` and a
twist of the grasp moves it by ``exp(-Ad_{X_OG} xi)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from jfto_drake.geometry import cross3, hat, se3_inverse


@dataclass
class TorchKinematics:
    """``q`` (B, T+1, 6), the grasp ``X_OG`` (B, 4, 4), the object ``X_WO`` (B, T+1, 4, 4), and the
    objective (for its collision points)."""

    q: torch.Tensor
    X_OG: torch.Tensor
    X_WO: torch.Tensor
    objective: Any


@dataclass
class NumpyKinematics:
    """One trajectory's kinematics: ``q`` (T+1, 6); ``links`` the FK's (link poses, joint axes, joint
    origins); ``X_WG`` (T+1, 4, 4) and G's body Jacobians ``Jb`` (T+1, 6, 6) (rows rho; phi); the grasp
    ``X_OG``, its inverse ``X_GO``, its Jacobian ``J_xi = Jb[0]`` and ``Ad = Ad_{X_OG}``."""

    q: np.ndarray
    links: tuple
    X_WG: np.ndarray
    Jb: np.ndarray
    X_OG: np.ndarray
    X_GO: np.ndarray
    J_xi: np.ndarray
    Ad: np.ndarray


def numpy_kinematics(fk, X_OW: np.ndarray, q: np.ndarray, opening: float, i6: int) -> NumpyKinematics:
    """:class:`NumpyKinematics` at ``q`` (T+1, 6): the fingers at ``opening``, ``X_OW = inv(X_WO_ref0)``,
    ``i6`` the index of link6 in the FK's links."""
    if hasattr(fk, "link_poses_and_joint_axes_np"):
        X, w, p_J = fk.link_poses_and_joint_axes_np(q, opening)
    else:
        with torch.no_grad():
            X, w, p_J = (a.numpy() for a in fk.link_poses_and_joint_axes(torch.as_tensor(q), opening))
    X_WG = X[:, i6] @ fk.X_6G
    R, p_G = X_WG[:, :3, :3], X_WG[:, :3, 3]
    J_w = np.swapaxes(w, 1, 2)                                           # (T1, 3, 6) omega columns
    J_v = np.swapaxes(cross3(w, p_G[:, None] - p_J), 1, 2)              # (T1, 3, 6)
    Rt = np.swapaxes(R, 1, 2)
    Jb = np.concatenate([Rt @ J_v, Rt @ J_w], axis=1)                     # (T1, 6, 6)
    X_OG = X_OW @ X_WG[0]
    R_OG, p_OG = X_OG[:3, :3], X_OG[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = Ad[3:, 3:] = R_OG
    Ad[:3, 3:] = hat(p_OG) @ R_OG
    return NumpyKinematics(q=q, links=(X, w, p_J), X_WG=X_WG, Jb=Jb, X_OG=X_OG, X_GO=se3_inverse(X_OG),
                           J_xi=Jb[0], Ad=Ad)


class Q0Grasp:
    """``q_0 (6,) -> (X_OG (4, 4), d xi / d q_0 (6, 6))`` with the torch FK (no autograd), cached on
    ``q_0``: the grasp constraints of one program share one FK evaluation per ``q_0``.

    With Drake's spatial Jacobian ``J`` of G (rows ``omega; v`` in W),
    ``d xi / d q_0 = [R_WG^T J_v; R_WG^T J_omega]`` (``inv(X_WO_ref0)`` is constant, so X_OG and X_WG
    share their body twist)."""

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
        """Remember ``X_OG`` and ``J_xi`` at ``q0``, computed by the Drake cost from the same kinematics."""
        self._last = (np.asarray(q0, float).reshape(-1).copy(), X_OG, J_xi)


def smooth_min(v: np.ndarray, tau: float) -> tuple[float, np.ndarray]:
    """``-tau logsumexp(-v / tau)`` of ``v`` (n,) and its gradient ``softmax(-v / tau)`` (n,)."""
    a = -v / tau
    amax = a.max()
    e = np.exp(a - amax)
    s = e.sum()
    return float(-tau * (amax + np.log(s))), e / s
