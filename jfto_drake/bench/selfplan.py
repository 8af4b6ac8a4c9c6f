"""A plan made without the planner: IK of a simple object path with a top grasp.

For developing and testing the simulation (and for the notebooks) independently of
the JFTO planner: an upright box on the table, grasped from above, lifted, carried
sideways and turned about the vertical. Not a JFTO plan: no density, no grasp model.
"""
from __future__ import annotations

import numpy as np

from jfto_drake.errors import JftoError
from jfto_drake.geometry import lie as G
from jfto_drake.sim.plan_io import PlanData
from jfto_drake.sim.reference import ik_dls


def box_points_O(size: tuple[float, float, float] = (0.04, 0.04, 0.10), n: int = 600, seed: int = 0) -> np.ndarray:
    """(n, 3) points on the surface of a box centred at O (metres)."""
    rng = np.random.default_rng(seed)
    h = np.asarray(size, dtype=float) / 2.0
    p = rng.uniform(-h, h, size=(n, 3))
    axis = rng.integers(0, 3, size=n)
    p[np.arange(n), axis] = np.where(rng.random(n) < 0.5, -h[axis], h[axis])
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    return np.vstack([corners, p])


def top_grasp_X_OG(height_above_centre: float = 0.025, tilt_rad: float = 0.75 * np.pi) -> np.ndarray:
    """G on O's axis ``height_above_centre`` above its centre, approaching forward and down.

    z_G (approach) is z_O turned by ``tilt_rad`` about y_O (0.75 pi: 45 degrees below
    the horizontal, along +x_O), then G is turned by pi about z_G so the wrist stays
    near the middle of joint 6's range; the fingers close along y_O.
    """
    R_OG = G.so3_exp(np.array([0.0, tilt_rad, 0.0])) @ G.so3_exp(np.array([0.0, 0.0, np.pi]))
    return G.make_pose(R_OG, np.array([0.0, 0.0, height_above_centre]))


def simple_box_plan(piper, p_WO0=(0.28, 0.0, 0.05), lift_m: float = 0.10, shift_y_m: float = 0.10,
                    turn_rad: float = 0.4, n_waypoints: int = 25, q_seed: np.ndarray | None = None,
                    X_OG: np.ndarray | None = None) -> PlanData:
    """Object path: lift ``lift_m``, then carry ``shift_y_m`` along y while turning ``turn_rad`` about z.

    The waypoints are IK solutions (damped least squares, each seeded with the previous one);
    raises if any waypoint misses its pose by more than 1 mm / 1 mrad.
    """
    X_OG = top_grasp_X_OG() if X_OG is None else np.asarray(X_OG, dtype=float)
    s = np.linspace(0.0, 1.0, n_waypoints)
    lift = np.clip(s / 0.4, 0.0, 1.0)
    carry = np.clip((s - 0.4) / 0.6, 0.0, 1.0)
    smooth = lambda x: 3 * x**2 - 2 * x**3  # noqa: E731
    X_WO = np.stack([G.make_pose(G.so3_exp(np.array([0.0, 0.0, turn_rad * smooth(c)])),
                                 np.asarray(p_WO0, float) + np.array([0.0, shift_y_m * smooth(c), lift_m * smooth(l)]))
                     for l, c in zip(lift, carry)])
    q = np.asarray(piper.q_home if q_seed is None else q_seed, dtype=float)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(piper.q_lower, float), np.asarray(piper.q_upper, float)
    qs = []
    for k, X in enumerate(X_WO):
        seeds = [q] + ([] if k else list(rng.uniform(lo, hi, size=(30, 6))))
        best = None
        for q_try in seeds:
            if hasattr(piper, "ik"):  # the robot module's Drake InverseKinematics
                q_ik, _ = piper.ik(X @ X_OG, q_init=q_try, pos_tol=1e-4, rot_tol=1e-3)
                q_try = q_ik
            cand = ik_dls(piper, X @ X_OG, q_try, iters=200)
            if best is None or cand[1] < best[1]:
                best = cand
            if best[1] < 1e-6:
                break
        q, err = best
        if err > 1e-3:
            raise JftoError(f"simple_box_plan: waypoint {k} unreachable (IK residual {err:.3g}); "
                            "move the box closer or change the grasp")
        qs.append(q)
    q = np.stack(qs)
    X_WO_exec = np.stack([np.asarray(piper.X_WG(qi)) for qi in q]) @ G.se3_inverse(X_OG)
    return PlanData(q=q, X_OG=X_OG, X_WO=X_WO_exec, phase=s, opening=0.07, task="simple_box")
