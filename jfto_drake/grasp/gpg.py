"""GPG: antipodal grasp candidates for a parallel gripper from an object point cloud.

After ten Pas et al., *Grasp Pose Detection in Point Clouds* (2017), Sec. IV:

1. downsample the cloud (voxel grid) and estimate outward normals (open3d);
2. draw reference points; at each, build the Darboux frame from the normals of its
   neighbourhood: the eigenvector of ``sum n n^T`` with the largest eigenvalue is the
   surface normal n, the one with the smallest is the minor principal curvature axis a
   (the axis of a cylinder);
3. sweep hand orientations: the approach z is -n rotated about a by each of
   ``n_approach`` angles in [-pi/2, pi/2]; the closing direction y is ``a x z`` (close
   across the curvature) or, for the second hand roll, ``a`` itself;
4. for each orientation sweep the depth from deepest to shallowest, keep the deepest
   one meeting :class:`~jfto_drake.grasp.criteria.GraspCriteria` with the frame
   re-centred between the contacts.

Speed (float32, vectorised): the orientations of ``batch`` reference points are tested
in one pass over a flat, segmented list of their points (``reduceat``, no padding);
orientations are pruned before the depth sweep (too few points that can enter the
closing region, or no normals in one of the two friction cones), and the finger/palm
test runs only for orientations that pass the closing-region tests at some depth.
Reference points are drawn ``n_samples`` at a time until ``target_grasps`` distinct
grasps exist; the batches of ``batch`` reference points run on ``threads`` threads (numpy
releases the GIL inside its array passes) and are collected in order, so the grasps do
not depend on the thread count.

Grasps are returned in the object frame as X_OG (K, 4, 4); every returned grasp has
also passed the independent :func:`jfto_drake.grasp.check.check_grasp`.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .cloud import outward_normals, padded_index_lists, validate_points, voxel_representatives
from .criteria import GraspCriteria
from .gripper import GripperDims, gripper_dims


@dataclass(frozen=True)
class GPGCfg:
    """Sampler settings (metres, radians)."""

    criteria: GraspCriteria = field(default_factory=GraspCriteria)
    voxel: float = 0.003            # downsampling voxel; also the cloud resolution the criteria see
    n_samples: int = 100            # reference points drawn first ...
    max_samples: int = 900          # ... and more, in batches of n_samples, up to this many
    target_grasps: int = 300        # ... while fewer candidates than this were found
    frame_radius: float = 0.012     # neighbourhood of the Darboux frame
    n_approach: int = 9             # approach angles about the curvature axis in [-pi/2, pi/2]
    n_depths: int = 8               # depths swept per orientation
    max_grasps: int = 4000          # stop after this many (before de-duplication)
    dedup_pos: float = 0.003        # grasps closer than this (m) and ...
    dedup_rot: float = np.deg2rad(8.0)  # ... than this (rad) count as one
    batch: int = 16                 # reference points whose orientations are evaluated in one array pass
    threads: int = field(default_factory=lambda: min(2, os.cpu_count() or 1))  # batches evaluated at once
                                    # (the result does not depend on it)


@dataclass
class GPGResult:
    """Output of :func:`sample_gpg`: grasps X_OG (K,4,4), widths (K,) m, and the cloud used."""

    X_OG: np.ndarray
    width: np.ndarray
    points_O: np.ndarray
    normals_O: np.ndarray
    n_candidates: int
    n_rejected_by_check: int


def _darboux_frames(P: np.ndarray, N: np.ndarray, idx: np.ndarray, tree: cKDTree, radius: float):
    """(S,3) normals n and (S,3) curvature axes a at the reference points P[idx]."""
    n_out, a_out = np.empty((len(idx), 3)), np.empty((len(idx), 3))
    for j, i in enumerate(idx):
        nb = tree.query_ball_point(P[i], radius)
        Nn = N[nb]
        w, V = np.linalg.eigh(Nn.T @ Nn)
        n = V[:, 2] * np.sign(V[:, 2] @ N[i] or 1.0)
        n_out[j], a_out[j] = n, V[:, 0]
    return n_out, a_out


def _orientations(n: np.ndarray, a: np.ndarray, n_approach: int) -> np.ndarray:
    """(O, 3, 3) rotations R_OG (columns x, y, z of G in O) for one frame (n, a), O = 2 n_approach."""
    b = np.cross(a, n)
    th = np.linspace(-np.pi / 2, np.pi / 2, n_approach)[:, None]
    z = -(np.cos(th) * n + np.sin(th) * b)          # -n rotated about a, (A,3); z is orthogonal to a
    y1 = np.cross(a, z)                             # close across the curvature
    y2 = np.broadcast_to(a, z.shape)                # close along the curvature axis
    y = np.concatenate([y1, y2])
    z = np.concatenate([z, z])
    y = y / np.linalg.norm(y, axis=1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=2)


def _segments(m: np.ndarray):
    """Rows with a True in m (R, M), their first flat index, the flat (row, col) pairs and
    their flat indices into m (row-major, as ``np.nonzero``)."""
    flat = np.flatnonzero(m)
    r_idx, c_idx = np.divmod(flat, m.shape[1])          # as np.nonzero(m), ~3x faster
    rows, starts = np.unique(r_idx, return_index=True)
    seg = np.searchsorted(rows, r_idx)
    return rows, starts, seg, r_idx, c_idx, flat


def _flat_xyz(C: np.ndarray, flat: np.ndarray):
    """x, y, z (T,) of the points C (R, M, 3) at flat (row, col) indices (one row gather)."""
    Cf = C.reshape(-1, 3)[flat]
    return Cf[:, 0], Cf[:, 1], Cf[:, 2]


def _closing_tests(x, y, z, ny, starts, seg, d: GripperDims, crit: GraspCriteria, depths: np.ndarray):
    """Criteria 2-5 (points, width, centring, antipodal) of every orientation at every depth.

    Flat (segmented) points: x, y, z (T,) in the candidate frame (origin at the reference
    point), ny (T,) the y component of their normals there; orientation r owns the slice
    ``starts[r]:starts[r + 1]`` (``seg`` (T,) maps a point to its slice). depths (D,):
    origin offsets along z. Returns ok (D, R), the y centre yc (D, R) of the frame after
    re-centring between the contacts, and the width (D, R).

    Sparse in depth: only the (depth, point) pairs inside the closing region's x and z
    extent (about half of the D x T) are tested; in row-major order they fall into
    contiguous (depth, orientation) segments, so every per-candidate quantity is one
    ``reduceat`` over them, no row padded. A candidate with no pair keeps the empty
    region's values (extremes -inf / +inf, centre 0, count 0).
    """
    (cx0, _, cz0), (cx1, half_o, cz1) = d.closing_box()
    red_max, red_min, red_sum = np.maximum.reduceat, np.minimum.reduceat, np.add.reduceat
    D, R, ft = len(depths), len(starts), y.dtype
    in_x = (x >= cx0) & (x <= cx1)
    ti, di = [], []
    for k, dk in enumerate(depths):            # 1-D flatnonzero per depth: much faster than 2-D nonzero
        zk = z - dk
        t = np.flatnonzero(in_x & (zk >= cz0) & (zk <= cz1))
        ti.append(t)
        di.append(np.full(len(t), k * R, np.int64))
    ti, key = np.concatenate(ti), np.concatenate(di)
    key += seg[ti]                             # candidate (depth, orientation) of each pair, non-decreasing
    if len(key) == 0:
        return np.zeros((D, R), bool), np.zeros((D, R), ft), np.full((D, R), -np.inf, ft)
    first = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])                  # segment starts
    keys = key[first]
    yv, nyv = y[ti], ny[ti]
    big = np.array(1e30, ft)

    def per_candidate(values, red, fill, dtype):
        out = np.full(D * R, fill, dtype)
        out[keys] = red(values, first)
        return out

    def extremes(v, inside, n_inside):
        """max and min of v over the pairs inside, per candidate (-inf / +inf when none): the
        pairs outside are moved 1e30 away instead of replaced (cheaper than np.where; the
        values inside are unchanged, v - 0 = v)."""
        off = (~inside) * big
        hi = per_candidate(v - off, red_max, -np.inf, ft)
        lo = per_candidate(v + off, red_min, np.inf, ft)
        empty = n_inside == 0
        hi[empty], lo[empty] = -np.inf, np.inf
        return hi, lo

    region0 = np.abs(yv) <= half_o
    ymax, ymin = extremes(yv, region0, per_candidate(region0, red_sum, 0, np.int64))
    yc = np.where(np.isfinite(ymax), 0.5 * (ymax + ymin), 0.0).astype(ft)
    yy = yv - yc[key]
    region = np.abs(yy) <= half_o
    count = per_candidate(region, red_sum, 0, np.int64)
    ymax2, ymin2 = extremes(yy, region, count)
    width = ymax2 - ymin2
    ok = count >= crit.min_points
    ok &= (width >= crit.min_width) & (width <= d.max_opening - 2 * crit.clearance)
    ok &= np.abs(0.5 * (ymax2 + ymin2)) <= crit.center_tol
    for side, ext in ((1.0, ymax2), (-1.0, ymin2)):
        patch = region & (np.abs(yy - ext[key]) <= crit.contact_tol)
        n_patch = per_candidate(patch, red_sum, 0, np.int64)
        cone = nyv >= crit.cos_cone if side > 0 else nyv <= -crit.cos_cone   # -ny >= c is ny <= -c exactly
        n_good = per_candidate(patch & cone, red_sum, 0, np.int64)
        ok &= (n_good >= crit.min_contact_points) & (2 * n_good >= n_patch)
    return ok.reshape(D, R), yc.reshape(D, R), width.reshape(D, R)


def _blocked(x, y, z, starts, seg, yc, d: GripperDims, depths: np.ndarray):
    """(D, R) bool: an open finger or the palm holds a point (criterion 1), for the frame
    re-centred by yc (D, R); flat points as in :func:`_closing_tests`."""
    zz = z[None] - depths[:, None]
    yy = y[None] - yc[:, seg]
    hit = np.zeros(zz.shape, dtype=bool)
    for lo, hi in d.obstacle_boxes():
        hit |= ((x >= lo[0]) & (x <= hi[0]))[None] & (yy >= lo[1]) & (yy <= hi[1]) & (zz >= lo[2]) & (zz <= hi[2])
    return np.maximum.reduceat(hit, starts, axis=1)


def _evaluate_batch(C, Nc, valid, d, crit, depths, bounds, block_points=None):
    """Best depth of many orientations at once, each on the points that can matter to it.

    C, Nc (O, M, 3): neighbour points and normals in each candidate frame, valid (O, M)
    which of the M slots hold a point; depths (D,) deepest first. Pruning, cheapest first:
    (a) the closing-region tests run only on points that can enter the closing region at
    some depth, and only for orientations with ``min_points`` of them, among them at
    least ``min_contact_points`` with normals in each friction cone (+y and -y); (b) the finger and
    palm test runs only for orientations passing (a) at some depth, on the points inside
    ``bounds`` (outside them a point touches no box of the orientation at any depth).
    ``block_points(rows) -> (Cb (A, Mb, 3), valid_b (A, Mb))`` gives those rows' points
    for (b) when C holds only the points near enough for (a) (None: C itself).
    Returns ok (O,), depth index (O,), y centre (O,), width (O,).
    """
    x0, x1, ymax, z0, z1 = bounds
    O = C.shape[0]
    ok, di = np.zeros(O, bool), np.zeros(O, int)
    yc_out, w_out = np.zeros(O, C.dtype), np.zeros(O, C.dtype)
    (cx0, _, cz0), (cx1, half_o, cz1) = d.closing_box()
    X, Y, Z = C[..., 0], C[..., 1], C[..., 2]
    m = valid & (X >= cx0) & (X <= cx1) & (np.abs(Y) <= 2 * half_o)
    m &= (Z >= cz0 + depths.min()) & (Z <= cz1 + depths.max())
    ny = Nc[..., 1]
    enough = m.sum(1) >= crit.min_points
    # the antipodal test needs contacts with normals in each friction cone (-ny >= c is ny <= -c exactly)
    for cone in (ny >= crit.cos_cone, ny <= -crit.cos_cone):
        enough &= (m & cone).sum(1) >= crit.min_contact_points
    m &= enough[:, None]
    if not m.any():
        return ok, di, yc_out, w_out
    rows, starts, seg, _, _, flat = _segments(m)
    with np.errstate(invalid="ignore"):  # inf - inf where a region is empty; masked by count
        good, yc, width = _closing_tests(*_flat_xyz(C, flat), Nc.reshape(-1, 3)[flat, 1],
                                         starts, seg, d, crit, depths)
    alive = good.any(axis=0)
    if not alive.any():
        return ok, di, yc_out, w_out
    rows, good, yc, width = rows[alive], good[:, alive], yc[:, alive], width[:, alive]
    Cb, vb = (C[rows], valid[rows]) if block_points is None else block_points(rows)
    Xb, Yb, Zb = Cb[..., 0], Cb[..., 1], Cb[..., 2]
    mb = vb & (Xb >= x0) & (Xb <= x1) & (np.abs(Yb) <= ymax) & (Zb >= z0) & (Zb <= z1)
    blocked = np.zeros(good.shape, dtype=bool)
    if mb.any():
        sub, starts2, seg2, _, _, flat2 = _segments(mb)
        blocked[:, sub] = _blocked(*_flat_xyz(np.ascontiguousarray(Cb), flat2), starts2, seg2, yc[:, sub], d, depths)
    good &= ~blocked
    first = np.argmax(good, axis=0)                     # deepest valid depth per orientation
    k = np.arange(len(rows))
    ok[rows], di[rows] = good.any(axis=0), first
    yc_out[rows], w_out[rows] = yc[first, k], width[first, k]
    return ok, di, yc_out, w_out


def dedup_grasps(X_OG: np.ndarray, pos_tol: float, rot_tol: float) -> np.ndarray:
    """Indices of a greedy subset of poses pairwise farther than pos_tol (m) or rot_tol (rad)."""
    if len(X_OG) == 0:
        return np.zeros(0, dtype=int)
    tree = cKDTree(X_OG[:, :3, 3])
    keep, taken = [], np.zeros(len(X_OG), dtype=bool)
    cos_tol = np.cos(rot_tol)
    for i in range(len(X_OG)):
        if taken[i]:
            continue
        keep.append(i)
        nb = np.asarray(tree.query_ball_point(X_OG[i, :3, 3], pos_tol), dtype=int)
        nb = nb[nb > i]
        if len(nb):
            tr = np.einsum("ij,nij->n", X_OG[i, :3, :3], X_OG[nb, :3, :3])
            taken[nb[(tr - 1) / 2 >= cos_tol]] = True
    return np.asarray(keep, dtype=int)


def sample_gpg(
    object_points_O: np.ndarray,
    gripper=None,
    config: GPGCfg | None = None,
    seed: int = 0,
    normals_O: np.ndarray | None = None,
) -> GPGResult:
    """Antipodal grasps X_OG of the object cloud (object frame O, metres).

    ``gripper``: a GripperDims or the robot's gripper geometry (None: ``Piper().gripper``).
    ``normals_O`` (N, 3) optional outward normals of ``object_points_O`` (e.g. from the mesh,
    :func:`~jfto_drake.grasp.cloud.mesh_points_normals`); estimated from the cloud when None
    (:func:`~jfto_drake.grasp.cloud.outward_normals`: open3d normals oriented by a free-side
    test that also works on thin shells).
    """
    from .check import check_grasp

    cfg = config or GPGCfg()
    if not (isinstance(cfg.threads, int) and cfg.threads >= 1):
        raise ValueError(f"GPGCfg.threads must be an integer >= 1 (1: no threads), got {cfg.threads!r}")
    dims = gripper_dims(gripper)
    crit = cfg.criteria
    P0 = validate_points(object_points_O)
    keep = voxel_representatives(P0, cfg.voxel)
    P = P0[keep]
    if normals_O is not None:
        N0 = np.asarray(normals_O, float)
        if N0.shape != P0.shape:
            raise ValueError(f"normals_O shape {N0.shape} does not match object_points_O {P0.shape}")
        N = N0[keep] / np.linalg.norm(N0[keep], axis=1, keepdims=True)
    else:
        N = outward_normals(P)
    tree = cKDTree(P)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(P))[: min(cfg.max_samples, len(P))]
    # the reference surface point sweeps from just above the palm to 3/4 up the pads (deepest first)
    depths = -np.linspace(dims.palm_top_z + crit.contact_tol, dims.pad_z[1] - 0.25 * dims.pad_length, cfg.n_depths)
    reach = dims.reach
    boxes = dims.obstacle_boxes()
    half_o = dims.max_opening / 2
    # a point outside these bounds (reference frame, before the y re-centring of at most
    # half_o and the depth offset) can touch no box of any candidate of the orientation
    bounds = (boxes[:, 0, 0].min(), boxes[:, 1, 0].max(), np.abs(boxes[:, :, 1]).max() + half_o,
              boxes[:, 0, 2].min() + depths.min(), boxes[:, 1, 2].max() + depths.max())
    # points farther than r_close from the reference point never enter the closing region
    (cx0, _, cz0), (cx1, _, cz1) = dims.closing_box()
    r_close = float(np.linalg.norm([max(abs(cx0), abs(cx1)), 2 * half_o,
                                    max(abs(cz0 + depths.min()), abs(cz1 + depths.max()))])) + 1e-6
    depths32 = depths.astype(np.float32)
    P32, N32 = P.astype(np.float32), N.astype(np.float32)
    out_X, out_w, n_out = [], [], 0   # blocks of candidates (in the order found) and their widths
    kept = np.zeros((0, 4, 4))          # the distinct ones among the candidates de-duplicated so far
    kept_w = np.zeros(0)
    n_seen = 0                          # blocks of out_X de-duplicated into kept

    def distinct() -> np.ndarray:
        """The greedy de-duplication of all candidates so far, in their order. Incremental:
        the kept poses are pairwise distinct and come first, so greedy on them followed by
        the new candidates keeps them all and decides each new one as greedy on everything."""
        nonlocal kept, kept_w, n_seen
        if n_seen < len(out_X):
            X = np.concatenate([kept] + out_X[n_seen:])
            w = np.concatenate([kept_w] + out_w[n_seen:])
            sel = dedup_grasps(X, cfg.dedup_pos, cfg.dedup_rot)
            kept, kept_w, n_seen = X[sel], w[sel], len(out_X)
        return kept

    pool = ThreadPoolExecutor(cfg.threads) if cfg.threads > 1 else None
    try:
        for start in range(0, len(order), cfg.n_samples):
            if start > 0 and len(distinct()) >= cfg.target_grasps:
                break
            idx = order[start : start + cfg.n_samples]
            n_ax, a_ax = _darboux_frames(P, N, idx, tree, cfg.frame_radius)
            nbs_close = tree.query_ball_point(P[idx], r_close)
            nbs = tree.query_ball_point(P[idx], reach)

            def run_batch(b0, idx=idx, n_ax=n_ax, a_ax=a_ax, nbs_close=nbs_close, nbs=nbs):
                """The reference points idx[b0 : b0 + batch]: their rotations, best depths, centres, widths."""
                sl = slice(b0, min(b0 + cfg.batch, len(idx)))
                ib = idx[sl]
                Rs = np.stack([_orientations(n, a, cfg.n_approach) for n, a in zip(n_ax[sl], a_ax[sl])])  # (B,O,3,3)
                R32 = Rs.astype(np.float32)
                B, O = Rs.shape[:2]
                nb_idx, nb_ok = padded_index_lists(nbs_close[sl])
                C = (P32[nb_idx] - P32[ib][:, None])[:, None] @ R32                   # R^T (p - p_i), (B,O,M,3)
                Nc = N32[nb_idx][:, None] @ R32
                M = C.shape[2]
                valid = np.broadcast_to(nb_ok[:, None], (B, O, M)).reshape(B * O, M)
                far_idx, far_ok = padded_index_lists(nbs[sl])

                def block_points(rows):
                    b, o = np.divmod(rows, O)
                    Cb = (P32[far_idx[b]] - P32[ib[b]][:, None]) @ R32[b, o]          # (A, Mb, 3)
                    return Cb, far_ok[b]

                return ib, Rs, O, _evaluate_batch(C.reshape(B * O, M, 3), Nc.reshape(B * O, M, 3), valid, dims,
                                                  crit, depths32, bounds, block_points)

            b0s = range(0, len(idx), cfg.batch)
            # the batches are independent and numpy releases the GIL in their array passes: with
            # threads > 1 they run concurrently; their results are taken in order, so the grasps
            # (and where max_grasps stops) are the same as with one thread
            for ib, Rs, O, (ok, di, yc, w) in (pool.map(run_batch, b0s) if pool else map(run_batch, b0s)):
                f = np.flatnonzero(ok)
                if len(f) == 0:
                    continue
                R = Rs.reshape(-1, 3, 3)[f]
                v = np.stack([np.zeros(len(f)), yc[f].astype(float), depths[di[f]]], axis=1)
                X = np.broadcast_to(np.eye(4), (len(f), 4, 4)).copy()
                X[:, :3, :3] = R
                X[:, :3, 3] = P[ib[f // O]] + (R @ v[:, :, None])[:, :, 0]   # the contact centre in O
                out_X.append(X)
                out_w.append(w[f].astype(float))
                n_out += len(f)
                if n_out >= cfg.max_grasps:
                    break
            if n_out >= cfg.max_grasps:
                break
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    X_all = distinct()
    w_all = kept_w
    n_cand = len(X_all)
    if n_cand:
        valid = check_grasp(X_all, P, dims, criteria=crit, normals_O=N, every_test=False).valid
        X_all, w_all = X_all[valid], w_all[valid]
    return GPGResult(X_all, w_all, P, N, n_cand, n_cand - len(X_all))


def sample_gpg_grasps(object_points_O: np.ndarray, gripper=None, mu: float = 0.5, seed: int = 0,
                      normals_O: np.ndarray | None = None, **kwargs) -> np.ndarray:
    """Contract 4: (K, 4, 4) grasps X_OG of the cloud ``object_points_O`` (N, 3) m in O.

    ``mu``: friction coefficient of the antipodal test. ``normals_O`` (N, 3): outward
    normals of the points (e.g. the mesh's, :func:`~jfto_drake.grasp.cloud.mesh_points_normals`);
    None estimates them from the cloud (:func:`~jfto_drake.grasp.cloud.outward_normals`,
    which also handles thin shells). ``kwargs`` are :class:`GPGCfg` fields.
    """
    base = GPGCfg(**kwargs)
    crit = GraspCriteria(**{**base.criteria.__dict__, "mu": mu})
    cfg = GPGCfg(**{**base.__dict__, "criteria": crit})
    return sample_gpg(object_points_O, gripper, cfg, seed, normals_O=normals_O).X_OG
