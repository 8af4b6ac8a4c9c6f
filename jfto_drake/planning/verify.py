"""Verification of a plan, independent of the optimisation costs, and the paper's metrics.

Checks (all must pass for ``success``):

- joint limits: ``max(q_lower - q, q - q_upper, 0)`` <= ``joint_tol_rad``;
- velocity limits: ``|q_{t+1} - q_t| / dt <= v_max (1 + velocity_tol)``;
- dense-path collision: a path checker (by default the collision module's
  ``verify_trajectory`` on Drake SceneGraph geometry, contract 5) finds clearance
  ``>= min_clearance_m`` and no self-collision;
- grasp feasibility: the grasp classifier accepts ``X_OG`` (``>= feasibility_threshold``);
- grasp geometry: the grasp module's independent check (``jfto_drake.grasp.check_grasp`` on
  the object cloud and its normals) accepts ``X_OG``. The classifier alone is no grasp
  check: it extrapolates far from its training neighbourhood (a cup plan passed with G
  0.68 m from the cup). ``grasp_to_object_m`` (distance from G's origin to the nearest
  object point) is reported beside it, and so is flushness (reported, not checked:
  ``jfto_drake.grasp.flushness``): ``grasp_seat_rotation_deg``, the rotation closing the pads
  would give a free object (metertape's plan: 4.4 deg, simulated 3.9 deg), the tilt of the
  contact bands' normals and the distance between the two contacts in the pad plane.

Metrics (paper Sec. V-B): the executed object trajectory comes from FK and the fixed
grasp, ``X_WO_exec[t] = X_WG(q_t) inv(X_OG)``; against the closest demonstration
(smallest mean position error plus mean rotation error on the same phase grid):
``avg_dist_diff_m``, ``avg_rot_diff_rad``; ``avg_log_density`` under the exact density.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from jfto_drake import geometry as G


@dataclass
class VerifyCfg:
    """Tolerances of the checks. ``follow_tube_m``: the tube (max position deviation from
    the closest demonstration, m) inside which a plan 'follows' that demonstration (reported,
    not a check). ``reach_tol_m``: at every phase the carried object must come within this
    distance (m) of some demonstration's object position at that phase, else the plan did not
    do the demonstrated task (a grasp that cannot follow the motion, an unreachable task) and
    fails; None switches the check off. 0.10 m is twice the follow tube; the joint plans of the
    eight benchmark tasks (and of Table I's three seeds) come within 0.021 m of some
    demonstration at every phase, the sequential baseline's fixed grasp left hammer's and
    solder's plans 0.14-1.02 m away."""

    joint_tol_rad: float = 1e-6
    velocity_tol: float = 1e-3
    min_clearance_m: float = 0.0
    feasibility_threshold: float = 0.5
    follow_tube_m: float = 0.05
    reach_tol_m: float | None = 0.10


@dataclass
class PathCheck:
    """What a dense-path collision checker reports."""

    min_clearance_m: float
    in_collision: bool
    self_collision: bool = False
    where: str = ""          # e.g. "t=12.4 link5 vs scene"
    details: dict = field(default_factory=dict)


@dataclass
class GraspCheck:
    """What a geometric grasp checker reports for one ``X_OG``."""

    valid: bool
    failed_tests: list = field(default_factory=list)  # names of the failed tests (REASONS)
    grasp_to_object_m: float = float("nan")            # G's origin to the nearest object point
    seat_rotation_deg: float = float("nan")            # flushness (reported only), flushness.py
    flush_tilt_deg: float = float("nan")               # the larger of the two bands' normal tilts
    contact_offset_m: float = float("nan")             # the two contacts apart in the pad plane


def geometric_grasp_checker(object_points_O: np.ndarray, normals_O: np.ndarray | None, gripper
                            ) -> Callable[[np.ndarray], GraspCheck]:
    """``X_OG (4, 4) -> GraspCheck`` with ``jfto_drake.grasp.check_grasp`` on the cloud
    ``object_points_O`` (M, 3) m in O with outward ``normals_O`` (M, 3) (None: estimated),
    for ``gripper`` (``GripperDims`` or the robot's ``GripperGeometry``)."""
    from scipy.spatial import cKDTree

    from jfto_drake.grasp import check_grasp, gripper_dims
    from jfto_drake.grasp.check import REASONS
    from jfto_drake.grasp.criteria import GraspCriteria

    from jfto_drake.grasp.flushness import flushness

    P = np.asarray(object_points_O, float)
    tree = cKDTree(P)
    box, cos_cone = gripper_dims(gripper).closing_box(), GraspCriteria().cos_cone

    def check(X_OG: np.ndarray) -> GraspCheck:
        X = np.asarray(X_OG, float).reshape(4, 4)
        d = float(tree.query(X[:3, 3])[0])
        r = check_grasp(X[None], P, gripper, normals_O=normals_O)
        failed = [REASONS[k + 1] for k in np.flatnonzero(r.failed[0])]
        f = flushness(X, P, normals_O, box, cos_cone)
        return GraspCheck(valid=bool(r.valid[0]), failed_tests=failed, grasp_to_object_m=d,
                          seat_rotation_deg=f.seat_rotation_deg, flush_tilt_deg=max(f.tilt_pos_deg, f.tilt_neg_deg),
                          contact_offset_m=f.contact_offset_m)

    return check


@dataclass
class Verification:
    """The verdict and every number behind it."""

    success: bool
    joint_limit_violation_rad: float
    max_velocity_ratio: float
    min_clearance_m: float
    in_collision: bool
    self_collision: bool
    collision_where: str
    grasp_feasibility: float
    failures: list = field(default_factory=list)
    grasp_valid: bool = False                          # the geometric check accepts X_OG
    grasp_failed_tests: list = field(default_factory=list)
    grasp_to_object_m: float = float("nan")
    grasp_seat_rotation_deg: float = float("nan")      # flushness, reported only (GraspCheck)
    grasp_flush_tilt_deg: float = float("nan")
    grasp_contact_offset_m: float = float("nan")
    # phases (of the plan's grid) where the object is farther than VerifyCfg.reach_tol_m from
    # every demonstration, and the largest such nearest-demonstration distance over all phases
    unreached_phases: list = field(default_factory=list)
    max_phase_dist_m: float = float("nan")
    # what the path checker said beside its verdict (PathCheck.details: where the least
    # clearance is, the clearance without the object's resting contact, ...)
    path_details: dict = field(default_factory=dict)
    #: the user's constraints (``jfto_drake.constraints.verify_constraints``): name, satisfied, worst
    #: violation, where (phases)
    user_constraints: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def joint_limit_violation(q: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray) -> float:
    """Largest excursion (rad) of ``q`` (T+1, n) outside ``[q_lower, q_upper]``; 0 inside."""
    q = np.asarray(q, float)
    return float(max(0.0, np.max(q_lower - q), np.max(q - q_upper)))


def max_velocity_ratio(q: np.ndarray, v_max: np.ndarray, dt: float) -> float:
    """max_t,j |q_{t+1,j} - q_{t,j}| / (dt v_max_j); <= 1 within the limits."""
    dq = np.abs(np.diff(np.asarray(q, float), axis=0))
    return float(np.max(dq / (dt * np.asarray(v_max, float)))) if dq.size else 0.0


def verify_plan(q: np.ndarray, X_OG: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray, v_max: np.ndarray,
                dt: float, path_checker: Callable[[np.ndarray, np.ndarray], PathCheck],
                grasp_feasibility: Callable[[np.ndarray], float], cfg: VerifyCfg | None = None,
                grasp_check: Callable[[np.ndarray], GraspCheck] | None = None,
                X_WO_exec: np.ndarray | None = None, X_WO_demos: np.ndarray | None = None,
                phase: np.ndarray | None = None) -> Verification:
    """Run every check on plan ``q`` (T+1, n) rad with grasp ``X_OG`` (4, 4).

    ``path_checker(q, X_OG) -> PathCheck`` checks the densely interpolated path;
    ``grasp_feasibility(X_OG) -> float`` in [0, 1]; ``grasp_check(X_OG) -> GraspCheck`` the
    geometric grasp check (e.g. :func:`geometric_grasp_checker`). Without a ``grasp_check``
    the grasp is unverified and the plan fails (``success`` needs the geometric check).
    With ``X_WO_exec`` (T+1, 4, 4), the executed object poses, and ``X_WO_demos``
    (n_demos, T+1, 4, 4) on the same phase grid ``phase`` (T+1,), the object must also reach
    the demonstrated motion at every phase (:func:`unreached_phases`, ``cfg.reach_tol_m``).
    """
    cfg = cfg or VerifyCfg()
    q = np.asarray(q, float)
    failures = []
    if not np.all(np.isfinite(q)):
        return Verification(False, np.inf, np.inf, -np.inf, True, False, "non-finite joints", 0.0,
                            ["plan contains non-finite joint values"])
    jl = joint_limit_violation(q, q_lower, q_upper)
    if jl > cfg.joint_tol_rad:
        failures.append(f"joint limits violated by {jl:.4g} rad")
    vr = max_velocity_ratio(q, v_max, dt)
    if vr > 1.0 + cfg.velocity_tol:
        failures.append(f"velocity limit exceeded: {vr:.3g} x v_max")
    pc = path_checker(q, X_OG)
    if pc.in_collision or pc.min_clearance_m < cfg.min_clearance_m:
        failures.append(f"collision: min clearance {pc.min_clearance_m:.4g} m at {pc.where}")
    if pc.self_collision:
        failures.append(f"self-collision at {pc.where}")
    gf = float(grasp_feasibility(X_OG))
    if not gf >= cfg.feasibility_threshold:
        failures.append(f"grasp rejected by the classifier ({gf:.3f} < {cfg.feasibility_threshold})")
    if grasp_check is None:
        gc = GraspCheck(valid=False, failed_tests=["not_checked"])
        failures.append("grasp not checked geometrically (no grasp_check given)")
    else:
        gc = grasp_check(X_OG)
        if not gc.valid:
            failures.append(f"grasp rejected by the geometric check: failed {', '.join(gc.failed_tests)} "
                            f"(G {gc.grasp_to_object_m:.4f} m from the nearest object point)")
    unreached, max_phase_dist = [], float("nan")
    if X_WO_exec is not None and X_WO_demos is not None:
        unreached, max_phase_dist = unreached_phases(X_WO_exec, X_WO_demos, phase, cfg.reach_tol_m)
        if unreached:
            failures.append(f"the object does not follow the demonstrations: at {len(unreached)} phases it is "
                            f"farther than {cfg.reach_tol_m} m from every demonstration (first "
                            f"{[round(p, 4) for p in unreached[:5]]}, up to {max_phase_dist:.3f} m); the grasp "
                            f"cannot carry it along the demonstrated motion or the task is out of reach")
    return Verification(success=not failures, joint_limit_violation_rad=jl, max_velocity_ratio=vr,
                        min_clearance_m=float(pc.min_clearance_m), in_collision=bool(pc.in_collision),
                        self_collision=bool(pc.self_collision), collision_where=pc.where,
                        grasp_feasibility=gf, failures=failures, grasp_valid=bool(gc.valid),
                        grasp_failed_tests=list(gc.failed_tests), grasp_to_object_m=float(gc.grasp_to_object_m),
                        grasp_seat_rotation_deg=float(getattr(gc, "seat_rotation_deg", np.nan)),
                        grasp_flush_tilt_deg=float(getattr(gc, "flush_tilt_deg", np.nan)),
                        grasp_contact_offset_m=float(getattr(gc, "contact_offset_m", np.nan)),
                        unreached_phases=unreached, max_phase_dist_m=max_phase_dist,
                        path_details=dict(pc.details))


def unreached_phases(X_WO_exec: np.ndarray, X_WO_demos: np.ndarray, phase: np.ndarray | None,
                     tol_m: float | None) -> tuple[list, float]:
    """Phases where the object position of ``X_WO_exec`` (T+1, 4, 4) is farther than ``tol_m``
    from that of every demonstration in ``X_WO_demos`` (n, T+1, 4, 4) at the same index, and
    the largest nearest-demonstration distance (m) over the phases. ``phase`` (T+1,) names the
    phases (None: the indices / T); ``tol_m`` None: no phase is reported."""
    X = np.asarray(X_WO_exec, float)
    D = np.asarray(X_WO_demos, float)
    if D.ndim != 4 or X.ndim != 3 or D.shape[1:] != X.shape:
        raise ValueError(f"X_WO_demos {D.shape} must be (n_demos, T+1, 4, 4) on the grid of X_WO_exec {X.shape}")
    d = np.linalg.norm(D[:, :, :3, 3] - X[None, :, :3, 3], axis=-1).min(axis=0)   # (T+1,)
    ph = np.linspace(0.0, 1.0, len(d)) if phase is None else np.asarray(phase, float).reshape(-1)
    if ph.shape != d.shape:
        raise ValueError(f"phase {ph.shape} must have one entry per waypoint ({len(d)})")
    far = [] if tol_m is None else [float(ph[t]) for t in np.flatnonzero(d > tol_m)]
    return far, float(d.max()) if d.size else float("nan")


def executed_object_trajectory(X_WG: np.ndarray, X_WO_ref0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """From gripper poses ``X_WG`` (T+1, 4, 4): grasp ``X_OG`` and object poses ``X_WO`` (T+1, 4, 4)."""
    X_OG = G.se3_inverse(X_WO_ref0) @ X_WG[0]
    return X_OG, X_WG @ G.se3_inverse(X_OG)


def trajectory_errors(X_WO_exec: np.ndarray, X_WO_demos: np.ndarray) -> dict:
    """Paper metrics against each demo (n, T+1, 4, 4) and the closest one.

    Returns ``avg_dist_diff_m``, ``avg_rot_diff_rad``, ``closest_demonstration``,
    ``max_dist_diff_m`` (to the closest), and per-demo arrays.
    """
    dp = np.linalg.norm(X_WO_exec[None, :, :3, 3] - X_WO_demos[:, :, :3, 3], axis=-1)  # (n, T+1)
    R_exec = np.broadcast_to(X_WO_exec[None, :, :3, :3], X_WO_demos[..., :3, :3].shape)
    ang = G.rotation_angle(R_exec, X_WO_demos[..., :3, :3])                              # (n, T+1)
    per_dist, per_rot = dp.mean(1), ang.mean(1)
    k = int(np.argmin(per_dist + per_rot))
    return {"avg_dist_diff_m": float(per_dist[k]), "avg_rot_diff_rad": float(per_rot[k]),
            "closest_demonstration": k, "max_dist_diff_m": float(dp[k].max()),
            "per_demo_dist_m": per_dist.tolist(), "per_demo_rot_rad": per_rot.tolist()}
