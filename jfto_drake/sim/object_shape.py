"""The object's contact shape in simulation: convex pieces that follow its real surface.

A single convex hull is fatter than the object wherever it is not convex (a hammer's
hull fills the space between handle and head; a bowl's fills the bowl, so a finger
pinching the rim starts inside it). ``convex_pieces`` therefore splits the mesh:

1. into its connected components (the procedural objects of ``jfto_drake.data.objects``
   are merged primitives: boxes, cylinders, surfaces of revolution, each a component);
2. a component whose enclosed volume is at least ``convex_ratio`` of its hull's volume
   (a box, a cylinder: ratio ~1) is one piece, its hull;
3. a concave component (a thin-walled cup or bowl shell: ratio ~0.2) is cut into
   patches of about ``piece_size_m`` by k-means on dense surface samples, one hull per
   patch. A patch of a thin shell holds both of its faces, so its hull is a chunk of the
   wall; its surface lies within the chord sagitta (``piece_size^2 / 8R``, < 1 mm for
   2.5 cm patches on a 7.5 cm radius) of the real surface.

Without faces (a point cloud only), the object is its convex hull as before.
"""
from __future__ import annotations

import numpy as np

from jfto_drake.errors import JftoError


class ObjectShapeError(JftoError):
    """The object's points or mesh cannot make a collision shape."""


def convex_hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull (V (n, 3), F (m, 3) outward-oriented triangles) of points (N, 3)."""
    from scipy.spatial import ConvexHull

    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 4:
        raise ObjectShapeError(f"a hull needs at least 4 points (N, 3), got {p.shape}")
    hull = ConvexHull(p)
    V = p[hull.vertices]
    remap = {int(v): i for i, v in enumerate(hull.vertices)}
    F = np.array([[remap[int(i)] for i in s] for s in hull.simplices])
    c = V.mean(0)
    for k, (a, b, d) in enumerate(F):  # orient outwards
        n = np.cross(V[b] - V[a], V[d] - V[a])
        if np.dot(n, V[a] - c) < 0:
            F[k] = [a, d, b]
    return V, F


def mesh_volume(V: np.ndarray, F: np.ndarray) -> float:
    """Signed volume (m^3) enclosed by a closed, outward-oriented triangle mesh."""
    V = np.asarray(V, dtype=float)
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6.0)


def mesh_components(V: np.ndarray, F: np.ndarray) -> list[np.ndarray]:
    """Face indices of each connected component of the mesh (faces sharing a vertex)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    F = np.asarray(F, dtype=np.int64)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    A = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(V), len(V)))
    _, label = connected_components(A, directed=False)
    face_label = label[F[:, 0]]
    return [np.flatnonzero(face_label == c) for c in np.unique(face_label)]


def _sample(V: np.ndarray, F: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    idx = rng.choice(len(F), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    return (1 - s)[:, None] * a[idx] + (s * (1 - r2))[:, None] * b[idx] + (s * r2)[:, None] * c[idx]


def convex_pieces(V: np.ndarray, F: np.ndarray | None = None, piece_size_m: float = 0.025,
                  convex_ratio: float = 0.7, min_volume_m3: float = 1e-9, seed: int = 0) -> list[np.ndarray]:
    """Point sets (each (n_i, 3), in O) whose convex hulls together cover the object.

    Args:
        V: (n, 3) mesh vertices (or a point cloud when ``F`` is None) in O, metres.
        F: (m, 3) outward-oriented triangles, or None (then one piece: the hull of V).
        piece_size_m: patch edge for concave components.
        convex_ratio: a component is one piece when its volume / hull volume >= this.
    Returns:
        the vertex sets of the pieces (each with a hull volume >= ``min_volume_m3``).
    """
    from scipy.cluster.vq import kmeans2

    V = np.asarray(V, dtype=float)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) < 4:
        raise ObjectShapeError(f"object vertices must be (n >= 4, 3), got {V.shape}")
    if F is None:
        return [V]
    F = np.asarray(F, dtype=np.int64)
    if F.ndim != 2 or F.shape[1] != 3 or F.min() < 0 or F.max() >= len(V):
        raise ObjectShapeError(f"object faces must be (m, 3) indices into {len(V)} vertices, got {F.shape}")
    rng = np.random.default_rng(seed)
    pieces: list[np.ndarray] = []
    for faces in mesh_components(V, F):
        Fc = F[faces]
        used = np.unique(Fc)
        if len(used) < 4:
            continue
        Vh, Fh = convex_hull(V[used])
        v_hull = mesh_volume(Vh, Fh)
        if v_hull < min_volume_m3:
            continue
        ratio = mesh_volume(V, Fc) / v_hull
        if convex_ratio <= ratio <= 1.05:
            pieces.append(V[used])
            continue
        # concave (or open) component: patches of about piece_size_m
        a, b, c = V[Fc[:, 0]], V[Fc[:, 1]], V[Fc[:, 2]]
        area = float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())
        k = int(np.clip(np.ceil(0.5 * area / piece_size_m**2), 2, 200))
        pts = np.vstack([_sample(V, Fc, 60 * k, rng), V[used]])
        _, lab = kmeans2(pts, k, minit="++", seed=int(rng.integers(2**31)))
        for j in range(k):
            pj = pts[lab == j]
            if len(pj) < 4:
                continue
            try:
                Vj, Fj = convex_hull(pj)
            except Exception:  # noqa: BLE001 - a flat patch (coplanar points) has no hull
                continue
            if mesh_volume(Vj, Fj) >= min_volume_m3:
                pieces.append(Vj)
    if not pieces:
        return [V]
    return pieces
