"""The reference the controller tracks: pre-grasp, approach, close, execute, hold.

Times in seconds from the start of the simulation; joint angles in rad; finger
positions are the opening (m, both fingers together).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jfto_drake.geometry import lie as G
from jfto_drake.sim.timing import TimedPath, time_parameterize


def _numeric_body_jacobian(piper, q: np.ndarray, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """X_WG(q) and the (6, 6) Jacobian of se3_log(inv(X_WG(q)) X_WG(q + dq)) (twist in G, rho first)."""
    X = np.asarray(piper.X_WG(q), dtype=float)
    X_inv = G.se3_inverse(X)
    J = np.zeros((6, len(q)))
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = eps
        J[:, i] = G.se3_log(X_inv @ np.asarray(piper.X_WG(q + dq), dtype=float)) / eps
    return X, J


def ik_dls(piper, X_WG_target: np.ndarray, q_init: np.ndarray, iters: int = 100,
           damping: float = 1e-4, tol: float = 1e-7) -> tuple[np.ndarray, float]:
    """Joint angles putting G at ``X_WG_target`` (4, 4), by damped least squares from q_init.

    Clipped to the joint limits each step. Returns (q (6,), residual twist norm of
    se3_log(inv(X_WG(q)) X_WG_target)).
    """
    q = np.asarray(q_init, dtype=float).copy()
    lo, hi = np.asarray(piper.q_lower, float), np.asarray(piper.q_upper, float)
    err = np.inf
    for _ in range(iters):
        X, J = _numeric_body_jacobian(piper, q)
        xi = G.se3_log(G.se3_inverse(X) @ X_target_check(X_WG_target))
        err = float(np.linalg.norm(xi))
        if err < tol:
            break
        dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), xi)
        step = np.linalg.norm(dq)
        if step > 0.3:
            dq *= 0.3 / step
        q = np.clip(q + dq, lo, hi)
    return q, err


def X_target_check(X: np.ndarray) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.shape != (4, 4):
        from jfto_drake.errors import JftoError

        raise JftoError(f"target pose must be (4, 4), got {X.shape}")
    return X


def pregrasp_configuration(piper, q0: np.ndarray, distance_m: float) -> tuple[np.ndarray, float]:
    """Joint angles with G backed off ``distance_m`` along its -z (approach axis) from X_WG(q0).

    Damped least squares from q0 (so the approach is a short, continuous motion).
    Returns (q_pre (6,), residual pose error norm).
    """
    q0 = np.asarray(q0, dtype=float)
    X_target = np.asarray(piper.X_WG(q0), dtype=float) @ G.make_pose(np.eye(3), np.array([0.0, 0.0, -distance_m]))
    return ik_dls(piper, X_target, q0, iters=30)


def clear_backoff(X_OG: np.ndarray, hull_equations_O, open_width: float, candidates_m,
                  finger_length_m: float = 0.06, margin_m: float = 0.005) -> float:
    """Smallest back-off along -z_G (from ``candidates_m``) at which the open fingers are
    outside the object's convex hull, so the pre-grasp pose does not start inside the object.

    Fingers are sampled as segments at y_G = +-open_width/2, from z_G = 0.01 (past the
    pads) back to z_G = -finger_length_m. ``hull_equations_O``: (F, 4) rows (n, c) with
    n . p + c <= 0 inside (scipy ConvexHull.equations), in O, or a list of such arrays
    (one per convex piece; outside means outside every piece). Returns the last candidate
    when none clears.
    """
    z = np.linspace(0.01, -finger_length_m, 8)
    y = np.array([-open_width / 2.0, open_width / 2.0])
    pts_G = np.array([[0.0, yi, zi] for yi in y for zi in z])
    cands = list(candidates_m)
    pieces = [np.asarray(hull_equations_O, float)] if not isinstance(hull_equations_O, (list, tuple)) \
        else [np.asarray(e, float) for e in hull_equations_O]
    for d in cands:
        p_G = pts_G - np.array([0.0, 0.0, d])
        p_O = p_G @ X_OG[:3, :3].T + X_OG[:3, 3]
        inside = False
        for eq in pieces:
            signed = p_O @ eq[:, :3].T + eq[:, 3]   # (P, F)
            inside = inside or bool(np.any(np.all(signed < margin_m, axis=1)))
        if not inside:
            return float(d)
    return float(cands[-1])


@dataclass
class Reference:
    """Piecewise reference: hold q_pre, approach q_pre -> q0, close, execute the plan, hold.

    ``t_exec0`` is when the plan's first waypoint is commanded; the plan's waypoint k is
    commanded at ``t_exec0 + plan_path.breaks[k]``.
    """

    q_pre: np.ndarray
    q0: np.ndarray
    approach: TimedPath
    plan_path: TimedPath
    open_width: float
    t_approach0: float
    t_close0: float
    t_exec0: float
    t_end: float
    close_speed: float = np.inf

    def opening_rate(self, t: float) -> float:
        """d(opening)/dt commanded at time t (m/s): the closing ramp, else 0."""
        if self.t_close0 <= t < self.t_exec0 and self.open_width - self.close_speed * (t - self.t_close0) > 0.0:
            return -float(self.close_speed)
        return 0.0

    @property
    def t_waypoints(self) -> np.ndarray:
        return self.t_exec0 + self.plan_path.breaks

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(q_d (6,), v_d (6,), a_d (6,), opening_d) at time t."""
        z = np.zeros(6)
        if t < self.t_approach0:
            return self.q_pre, z, z, self.open_width
        if t < self.t_close0:
            path, tt = self.approach, min(t - self.t_approach0, self.approach.duration)
            return (np.asarray(path.traj.value(tt)).ravel(), np.asarray(path.traj.EvalDerivative(tt, 1)).ravel(),
                    np.asarray(path.traj.EvalDerivative(tt, 2)).ravel(), self.open_width)
        if t < self.t_exec0:
            return self.q0, z, z, max(0.0, self.open_width - self.close_speed * (t - self.t_close0))
        tt = t - self.t_exec0
        path = self.plan_path
        if tt >= path.duration:
            return np.asarray(path.traj.value(path.duration)).ravel(), z, z, 0.0
        return (np.asarray(path.traj.value(tt)).ravel(), np.asarray(path.traj.EvalDerivative(tt, 1)).ravel(),
                np.asarray(path.traj.EvalDerivative(tt, 2)).ravel(), 0.0)


def make_reference(piper, q_plan: np.ndarray, t_plan: np.ndarray | None, open_width: float, cfg,
                   backoff_m: float | None = None) -> Reference:
    """Build the schedule for plan waypoints q_plan (T+1, 6) from the settings ``cfg`` (SimCfg).

    ``backoff_m``: pre-grasp distance along -z_G (default ``cfg.pregrasp_distance_m``)."""
    v_max = np.asarray(piper.v_max, dtype=float) * cfg.v_scale
    a_max = np.asarray(cfg.a_max, dtype=float)
    q0 = np.asarray(q_plan[0], dtype=float)
    q_pre, _ = pregrasp_configuration(piper, q0, cfg.pregrasp_distance_m if backoff_m is None else backoff_m)
    approach = time_parameterize(np.stack([q_pre, q0]), v_max, a_max,
                                 t_nominal=np.array([0.0, cfg.approach_s]))
    plan_path = time_parameterize(q_plan, v_max, a_max, t_nominal=t_plan)
    t_app = cfg.settle_s
    t_close = t_app + approach.duration
    speed = float(cfg.close_speed_mps)
    if not speed > 0:
        from jfto_drake.errors import JftoError

        raise JftoError(f"close_speed_mps must be positive, got {speed}")
    t_exec = t_close + max(cfg.close_s, float(open_width) / speed + cfg.close_settle_s)
    return Reference(q_pre, q0, approach, plan_path, float(open_width), t_app, t_close, t_exec,
                     t_exec + plan_path.duration + cfg.hold_s, speed)
