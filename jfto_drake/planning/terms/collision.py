"""S_C, the collision score, and the clearance constraints.

S_C (paper Sec. IV-E): the hinge penetration of the arm's and gripper's spheres and the carried
object's points into the scene's distance field, with the collision module's expected contacts
(the object on its support at lift-off, a tool in its fixture). Torch: the collision module's
``RobotSceneCollision.score_torch`` (or a ``collision_score(points, radii)`` stand-in over the
objective's collision points); numpy: ``score_and_gradients`` from the Drake cost's FK pass.

``grasp_clearance``: at the grasp (waypoint 0) the smooth minimum (temperature
:data:`ROBOT_CLEARANCE_TAU_M`) of the robot spheres' scene clearance >= ``grasp_clearance_min_m``;
the soft S_C alone let fingers into the table at the grasp.

``scene_clearance`` (optional, ``ProblemCfg.clearance_constraint``): per waypoint, the smooth
minimum clearance of every active sphere and object point >= its floor (``clearance_min_m``, or
``margin + offset`` where the collision module expects contact); the carried object is left out
during the lift-off window. The grasp enters detached, so the Jacobian is block-diagonal.
"""
from __future__ import annotations

import numpy as np
import torch

from .base import Q0Constraint, Term
from .kinematics import smooth_min

#: m: temperature of the robot's smooth-minimum clearance at the grasp (at most tau log(n near-contact
#: spheres), ~1.5 mm, below the minimum)
ROBOT_CLEARANCE_TAU_M = 0.0005


class CollisionScore(Term):
    """S_C from ``term(q, X_OG)`` (the collision module's) or ``score(points, radii)`` (a stand-in);
    ``rsc`` the ``RobotSceneCollision`` for the numpy form (None: torch only)."""

    key = "S_C"

    def __init__(self, term=None, score=None, rsc=None) -> None:
        self.term, self.score, self.rsc = term, score, rsc
        self.has_numpy = term is not None and rsc is not None and hasattr(rsc, "score_and_gradients")

    def weight(self, cfg) -> float:
        return -cfg.gamma

    def torch(self, k) -> torch.Tensor:
        if self.term is not None:
            return self.term(k.q, k.X_OG)
        pts, radii = k.objective.collision_points(k.q, k.X_WO)
        return self.score(pts, radii)

    def numpy(self, k):
        S_C, dq, dxi = self.rsc.score_and_gradients(k.q, k.X_OG, kinematics=k.links)
        return float(S_C), dq, dxi


def robot_clearance_torch(rsc, field, tau: float = ROBOT_CLEARANCE_TAU_M):
    """``q0 (B, 6) -> (B,)``: the smooth minimum of the robot spheres' scene clearance at one configuration."""

    def clearance(q0: torch.Tensor) -> torch.Tensor:
        pts, radii, _ = rsc.points_W(q0[:, None], None) if rsc.object_points_O is None else \
            rsc.points_W(q0[:, None], torch.eye(4, dtype=q0.dtype).expand(q0.shape[0], 4, 4))
        d = field.distance_torch(pts[:, 0, :rsc.n_spheres]) - radii[:rsc.n_spheres]
        return -tau * torch.logsumexp(-d / tau, dim=-1)

    return clearance


class GraspClearance(Q0Constraint):
    """``clearance(q_0) >= min_m`` for the collision module's ``rsc`` and the scene ``field``."""

    name = "grasp_clearance"

    def __init__(self, fk, rsc, field, min_m: float, tau: float = ROBOT_CLEARANCE_TAU_M) -> None:
        self.fk, self.rsc, self.field, self.tau = fk, rsc, field, float(tau)
        self.clearance = robot_clearance_torch(rsc, field, tau)
        self.lo, self.hi = np.array([float(min_m)]), np.array([np.inf])

    def torch(self, X_OG, q0):
        return self.clearance(q0)[:, None]

    def numpy(self, q0_grasp):
        fk, rsc, field = self.fk, self.rsc, self.field
        if not (hasattr(fk, "link_poses_and_joint_axes") and hasattr(rsc, "sphere_link_index")
                and hasattr(field, "distance_and_gradient")):
            return None
        link = np.asarray(rsc.sphere_link_index, dtype=np.int64)
        c_L = np.asarray(rsc.sphere_centers_L, float)
        radii = np.asarray(rsc.sphere_radii.detach().cpu().numpy() if torch.is_tensor(rsc.sphere_radii)
                           else rsc.sphere_radii, float)
        moves = fk.joint_moves_link()[:, link].T[:, :, None]            # (S, 6, 1)
        opening, tau = float(rsc.opening), self.tau

        # a sphere centre c on link L moves with dc/dq_j = w_j x (c - p_j) for the arm joints j that
        # move L; the field gives grad d(c)
        def value_and_jac(q0: np.ndarray):
            with torch.no_grad():
                X, w, p_J = fk.link_poses_and_joint_axes(torch.as_tensor(np.asarray(q0, float).reshape(1, 6)),
                                                         opening)
            X, w, p_J = X[0].numpy(), w[0].numpy(), p_J[0].numpy()
            c = np.einsum("sij,sj->si", X[link, :3, :3], c_L) + X[link, :3, 3]
            d, g = field.distance_and_gradient(c)
            value, wts = smooth_min(d - radii, tau)
            dc_dq = np.cross(w[None], c[:, None, :] - p_J[None]) * moves
            return np.array([value]), np.einsum("s,sk,sjk->j", wts, g, dc_dq)[None]

        return value_and_jac


def scene_clearance_value_and_jac(rsc, field, grasp_of, T1: int, n_j: int, clearance_min_m: float,
                                  tau: float, n_lift: int):
    """``x (T1 n_j,) -> (c (T1,), J (T1, T1 n_j))``: per waypoint, the smooth minimum of every active
    sphere's and object point's clearance minus its floor. ``grasp_of(q (1, 1, n_j) tensor) -> X_OG``."""
    margin = float(rsc.cfg.margin)
    with_offsets = hasattr(rsc, "points_and_offsets_W")
    n = T1 * n_j

    def value_and_jac(x: np.ndarray):
        q = torch.tensor(x.reshape(1, T1, n_j), requires_grad=True)
        with torch.enable_grad():
            X_OG = grasp_of(q[:, :1]).detach()
            if with_offsets:
                pts, radii, active, off = rsc.points_and_offsets_W(q, X_OG)
            else:
                (pts, radii, active), off = rsc.points_W(q, X_OG), None
            d = field.distance_torch(pts) - radii
            floor = torch.full_like(d, clearance_min_m)
            if off is not None:
                floor = torch.where(off < 0, margin + off, floor)
            m = torch.where(active, d - floor, torch.full_like(d, 1.0))
            m[:, :n_lift, rsc.n_spheres:] = 1.0   # the carried object during lift-off: the cost's floors
            c = -tau * torch.logsumexp(-m / tau, dim=-1)[0]
            (g,) = torch.autograd.grad(c.sum(), q)
        g = g[0].numpy()
        J = np.zeros((T1, n))
        for t in range(T1):
            J[t, t * n_j:(t + 1) * n_j] = g[t]
        return c.detach().numpy(), J

    return value_and_jac
