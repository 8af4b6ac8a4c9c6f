"""Object point clouds for grasping: validation, downsampling, outward normals (open3d + a free-side test)."""
from __future__ import annotations

import numpy as np


def validate_points(points_O: np.ndarray, name: str = "object_points_O") -> np.ndarray:
    """(N, 3) finite float array, N >= 10, else ValueError naming the problem."""
    P = np.asarray(points_O, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {P.shape}")
    if P.shape[0] < 10:
        raise ValueError(f"{name} needs at least 10 points, got {P.shape[0]}")
    if not np.all(np.isfinite(P)):
        raise ValueError(f"{name} holds NaN or inf; remove those points first")
    return P


def padded_index_lists(lists) -> tuple[np.ndarray, np.ndarray]:
    """Index lists (e.g. KD-tree ball queries) -> (B, M) int array padded with 0 and its (B, M)
    validity mask (M >= 1)."""
    lens = np.array([len(v) for v in lists])
    idx = np.zeros((len(lists), max(1, lens.max())), dtype=np.int64)
    ok = np.arange(idx.shape[1])[None] < lens[:, None]
    if lens.sum():
        idx[ok] = np.concatenate([np.asarray(v, dtype=np.int64) for v in lists])
    return idx, ok


def voxel_representatives(points_O: np.ndarray, voxel: float) -> np.ndarray:
    """Sorted indices of one original point per occupied voxel of side ``voxel`` (m).

    Unlike averaging, the kept points stay on the surface (both faces of a wall thinner
    than the voxel survive) and keep their normals. ``voxel`` <= 0 keeps every point.
    """
    P = validate_points(points_O)
    if voxel <= 0:
        return np.arange(len(P))
    keys = np.floor((P - P.min(0)) / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


def outward_normals(points_O: np.ndarray, k: int = 20, cone_tan: float = 1.0, min_offset: float = 0.001,
                    smooth_radius: float = 0.006, smooth_iters: int = 3) -> np.ndarray:
    """Unit normals (N, 3) of an object's surface cloud (metres, frame O), pointing out of it.

    Works from the cloud alone, also on thin shells (a bowl's or a cup's wall, where the
    two faces are a few millimetres apart and propagating one sign over the
    neighbourhood graph mixes them up):

    1. open3d estimates the unoriented normal n_i from the ``k`` nearest neighbours;
    2. *free-side test*: along +n_i and -n_i, the nearest cloud point inside a cone of
       half-angle ``atan(cone_tan)`` about the ray and farther than ``min_offset`` (m)
       gives the free path h+ and h- (inf when none). Material lies on the side that is
       hit first (inside a solid the ray meets the far side, in a shell the other face a
       wall thickness away; outside it escapes or meets another part farther off), so
       the sign is chosen to make h+ > h-; points with no hit either side take the sign
       pointing away from the centroid;
    3. ``smooth_iters`` rounds of a confidence-weighted vote among the neighbours within
       ``smooth_radius`` on the *same* face (offset along n_i under 1.5 mm, normals
       within 45 deg) repair isolated wrong signs. Confidence: log(h_far / h_near),
       capped at 3 (0 when both sides are free).

    Cost: O(N^2) float32 distance tests in chunks, ~0.2 s for 4000 points.
    """
    P = validate_points(points_O)
    from jfto_drake._open3d import o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=int(min(k, P.shape[0] - 1))))
    N = np.asarray(pc.normals, dtype=float)
    N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
    h_plus, h_minus = _free_paths(P, N, cone_tan, min_offset)
    sign = np.where(h_plus >= h_minus, 1.0, -1.0)
    free = ~np.isfinite(h_plus) & ~np.isfinite(h_minus)
    away = np.einsum("ij,ij->i", N, P - P.mean(0)) >= 0
    sign[free] = np.where(away[free], 1.0, -1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        conf = np.log(np.maximum(h_plus, h_minus) / np.minimum(h_plus, h_minus))
    conf = np.where(np.isnan(conf), 0.0, np.minimum(conf, 3.0))
    sign = _smooth_signs(P, N, sign, conf, smooth_radius, smooth_iters)
    return N * sign[:, None]


def _free_paths(P: np.ndarray, N: np.ndarray, cone_tan: float, min_offset: float, chunk: int = 512):
    """(h+, h-) (N,) m: offset of the nearest point in the cone about +n_i and -n_i (inf if none).

    Per chunk of rows i, with the cloud centred (|p| small, so no cancellation worth the
    name in float64): the offsets a_ij = n_i . (p_j - p_i) and the squared distances
    |p_j - p_i|^2 = |p_j|^2 + |p_i|^2 - 2 p_i . p_j come from two (c, 3) x (3, N) products;
    p_j is in the cone when |p_j - p_i|^2 - a_ij^2 <= cone_tan^2 a_ij^2.
    """
    Pc = np.asarray(P, float) - np.mean(P, axis=0)
    Nf = np.asarray(N, float)
    sq = np.einsum("ij,ij->i", Pc, Pc)
    h_plus = np.full(len(P), np.inf)
    h_minus = np.full(len(P), np.inf)
    t1 = 1.0 + cone_tan * cone_tan
    for s in range(0, len(P), chunk):
        Pi, Ni = Pc[s : s + chunk], Nf[s : s + chunk]
        a = Ni @ Pc.T - np.einsum("ij,ij->i", Ni, Pi)[:, None]          # (c, N) offset along n_i
        d2 = sq[None] + sq[s : s + chunk, None] - 2.0 * (Pi @ Pc.T)      # (c, N) squared distance
        in_cone = d2 <= t1 * (a * a)
        h_plus[s : s + chunk] = np.where(in_cone & (a > min_offset), a, np.inf).min(1)
        h_minus[s : s + chunk] = np.where(in_cone & (a < -min_offset), -a, np.inf).min(1)
    return h_plus, h_minus


def _smooth_signs(P, N, sign, conf, radius: float, iters: int) -> np.ndarray:
    """Confidence-weighted majority vote of the normal signs over same-face neighbour pairs."""
    from scipy.spatial import cKDTree

    if iters <= 0 or radius <= 0:
        return sign
    pairs = cKDTree(P).query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return sign
    i, j = np.concatenate([pairs[:, 0], pairs[:, 1]]), np.concatenate([pairs[:, 1], pairs[:, 0]])
    same_face = (np.abs(np.einsum("nj,nj->n", P[j] - P[i], N[i])) < 0.0015)
    nn = np.einsum("nj,nj->n", N[i], N[j])
    same_face &= np.abs(nn) > 0.7
    i, j, rel = i[same_face], j[same_face], np.sign(nn[same_face])
    s = sign.copy()
    for _ in range(iters):
        vote = np.bincount(i, weights=s[j] * rel * conf[j], minlength=len(P))
        s = np.where(vote > 0, 1.0, np.where(vote < 0, -1.0, s))
    return s


def mesh_points_normals(V: np.ndarray, F: np.ndarray, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) points sampled by area on a triangle mesh and their (n, 3) face normals.

    The normals point out of the solid when the mesh is closed and consistently wound;
    a mesh wound inside-out (negative signed volume) gets its normals flipped.
    """
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise ValueError(f"mesh must be V (n, 3) and F (m, 3) with m > 0, got {V.shape} and {F.shape}")
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cr = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cr, axis=1)
    if not area2.sum() > 0:
        raise ValueError("mesh has zero surface area")
    sign = 1.0 if np.einsum("ij,ij->", a, cr) >= 0 else -1.0  # 6 x signed volume
    rng = np.random.default_rng(seed)
    ok = area2 > 0
    idx = rng.choice(np.flatnonzero(ok), size=n, p=area2[ok] / area2[ok].sum())
    u = rng.random((n, 2))
    flip = u.sum(1) > 1
    u[flip] = 1 - u[flip]
    P = a[idx] + u[:, :1] * (b[idx] - a[idx]) + u[:, 1:] * (c[idx] - a[idx])
    return P, sign * cr[idx] / area2[idx, None]
