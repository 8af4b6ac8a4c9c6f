"""Independent validity check of parallel-gripper grasps X_OG against an object cloud.

Written apart from the sampler: it never uses the sampler's neighbourhoods, frames or
depth sweep. For each pose it moves the *whole* cloud into G and tests the criteria of
:mod:`jfto_drake.grasp.criteria` directly, and in addition rejects a gripper whose
fingers or palm lie inside the solid: a grid of points on each open finger and on the
palm is tested against the cloud's tangent planes: a probe q is inside when
``(q - p) . n < -inside_tol`` for *each* of its ``inside_k`` nearest cloud points p
with outward normals n (one plane alone misjudges probes near edges).
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .cloud import outward_normals, padded_index_lists, validate_points
from .criteria import GraspCriteria
from .gripper import GripperDims, gripper_dims

REASONS = ("valid", "finger_or_palm_hits_cloud", "too_few_points", "too_wide_or_thin",
           "off_centre", "not_antipodal", "inside_solid")


@dataclass
class CheckResult:
    """valid (N,) bool; reason (N,) index into REASONS of the first failed test;
    failed (N, 6) bool, column k - 1 for test REASONS[k] (every test is run)."""

    valid: np.ndarray
    reason: np.ndarray
    failed: np.ndarray

    def counts(self) -> dict:
        return {REASONS[k]: int(np.sum(self.reason == k)) for k in range(len(REASONS))}


def _grid_in_box(lo: np.ndarray, hi: np.ndarray, n: tuple[int, int, int]) -> np.ndarray:
    axes = [np.linspace(lo[i], hi[i], n[i]) for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def _gripper_probe_points_G(d: GripperDims) -> np.ndarray:
    """(Q, 3) points in G filling the open fingers and the palm."""
    return np.concatenate([_grid_in_box(lo, hi, (3, 3, 5)) for lo, hi in d.obstacle_boxes()])


def check_grasp(
    X_OG: np.ndarray,
    object_points_O: np.ndarray,
    gripper=None,
    criteria: GraspCriteria | None = None,
    normals_O: np.ndarray | None = None,
    inside_tol: float = 0.002,
    inside_k: int = 6,
    chunk: int = 64,
    threads: int | None = None,
    every_test: bool = True,
) -> CheckResult:
    """Test grasps X_OG (N, 4, 4) (or one (4, 4)) on the cloud (M, 3) in the object frame.

    ``normals_O`` (M, 3) outward unit normals (estimated with open3d when None).
    ``threads``: chunks of ``chunk`` grasps tested at once (None: min(2, cores)); every
    grasp is tested on its own, so the result does not depend on it. A chunk's arrays hold
    its grasps x the cloud points in reach (a cup's whole cloud): 64 grasps of a 3300-point
    cloud take ~30 MB a thread, 256 ~110 MB, at the same speed.
    ``every_test`` False runs the inside-the-solid test (the probes' nearest-neighbour
    queries, most of the cost) only for grasps that pass the five others: ``valid`` and
    ``reason`` are the same (that test is the last, so it decides only there), while
    ``failed``'s last column is False where it was skipped. The training labels use it.
    """
    crit = criteria or GraspCriteria()
    d = gripper_dims(gripper)
    P = validate_points(object_points_O)
    X = np.asarray(X_OG, dtype=float)
    if X.shape == (4, 4):
        X = X[None]
    if X.ndim != 3 or X.shape[1:] != (4, 4):
        raise ValueError(f"X_OG must have shape (N, 4, 4) or (4, 4), got {X.shape}")
    N = outward_normals(P) if normals_O is None else np.asarray(normals_O, dtype=float)
    if N.shape != P.shape:
        raise ValueError(f"normals_O shape {N.shape} does not match object_points_O {P.shape}")
    tree = cKDTree(P)
    probes = _gripper_probe_points_G(d)
    reason = np.zeros(len(X), dtype=int)
    failed = np.zeros((len(X), len(REASONS) - 1), dtype=bool)
    obstacles = d.obstacle_boxes()
    c_lo, c_hi = d.closing_box()
    # only points within r of G's origin can lie in a box (r: the farthest corner of the
    # gripper's boxes and of the closing region), so each grasp tests just those: the same
    # answers as testing the whole cloud, far fewer points
    r_near = max(d.reach, float(np.linalg.norm(np.maximum(np.abs(c_lo), np.abs(c_hi))))) * (1 + 1e-9) + 1e-12

    def one(s: int) -> tuple[np.ndarray, np.ndarray]:
        Xc = X[s : s + chunk]
        R, p = Xc[:, :3, :3], Xc[:, :3, 3]
        idx, there = padded_index_lists(tree.query_ball_point(p, r_near))   # (K, M), there: slot holds a point
        Q = (P[idx] - p[:, None]) @ R                                # near points in G, (K,M,3)
        Ny = (N[idx] @ R[:, :, 1:2])[..., 0]                         # normal . y_G, (K,M)
        qx, qy, qz = Q[..., 0], Q[..., 1], Q[..., 2]

        def in_box(lo, hi):
            return there & (qx >= lo[0]) & (qx <= hi[0]) & (qy >= lo[1]) & (qy <= hi[1]) & (qz >= lo[2]) & (qz <= hi[2])

        hits = np.zeros(Q.shape[:2], dtype=bool)
        for lo, hi in obstacles:
            hits |= in_box(lo, hi)
        region = in_box(c_lo, c_hi)
        cnt = region.sum(-1)
        y = qy
        ymax = np.where(region, y, -np.inf).max(-1)
        ymin = np.where(region, y, np.inf).min(-1)
        empty = cnt == 0
        ymax, ymin = np.where(empty, 0.0, ymax), np.where(empty, 0.0, ymin)
        width = ymax - ymin
        antip = np.ones(len(Xc), dtype=bool)
        for sign, ext in ((1.0, ymax), (-1.0, ymin)):
            patch = region & (np.abs(y - ext[:, None]) <= crit.contact_tol)
            good = patch & (sign * Ny >= crit.cos_cone)
            ng = good.sum(-1)
            antip &= (ng >= crit.min_contact_points) & (2 * ng >= patch.sum(-1))
        tests = [
            hits.any(-1),
            cnt < crit.min_points,
            ~((width >= crit.min_width) & (width <= d.max_opening - 2 * crit.clearance)),
            ~(np.abs(0.5 * (ymax + ymin)) <= crit.center_tol),
            ~antip,
        ]
        todo = np.arange(len(Xc)) if every_test else np.flatnonzero(~np.any(tests, axis=0))
        # probes of the open gripper, into O, against the tangent planes of the cloud
        inside = np.zeros(len(Xc), dtype=bool)
        if len(todo):
            probes_O = probes @ R[todo].transpose(0, 2, 1) + p[todo, None]
            q = probes_O.reshape(-1, 1, 3)
            _, nn = tree.query(q[:, 0], k=inside_k)
            signed = np.einsum("qkj,qkj->qk", q - P[nn], N[nn])                 # (K*Q, k)
            inside[todo] = np.all(signed < -inside_tol, axis=1).reshape(len(todo), -1).any(-1)
        tests.append(inside)
        r = np.zeros(len(Xc), dtype=int)
        for k in range(len(tests) - 1, -1, -1):  # first failed test wins
            r[tests[k]] = k + 1
        return r, np.stack(tests, axis=1)

    if threads is None:
        threads = min(2, os.cpu_count() or 1)
    if not (isinstance(threads, int) and threads >= 1):
        raise ValueError(f"threads must be an integer >= 1 (1: no threads), got {threads!r}")
    starts = range(0, len(X), chunk)
    if threads > 1 and len(starts) > 1:
        with ThreadPoolExecutor(min(threads, len(starts))) as pool:
            parts = list(pool.map(one, starts))
    else:
        parts = [one(s) for s in starts]
    for s, (r, f) in zip(starts, parts):
        reason[s : s + chunk] = r
        failed[s : s + chunk] = f
    return CheckResult(valid=reason == 0, reason=reason, failed=failed)
