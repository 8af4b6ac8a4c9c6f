"""Stable rest poses of rigid objects on a horizontal support (numpy + scipy only).

An object at rest on a plane touches it with a facet of its convex hull: the facet's
outward normal points straight down, and the object is stable when its centre of mass
(uniform density) projects inside that facet's polygon. ``stable_facets`` lists them;
``rest_pose`` places the object on one, turned by a yaw about the vertical, with its
lowest points exactly at a given support height.

``check_rest(V, X_WO, support_z, footprint_W)`` is the independent check used by the
tests: the lowest points within ``tol`` of the support, at least three non-collinear
contact points over the support's footprint, and the centre of mass above their
polygon (with a margin).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def center_of_mass(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(3,) centre of mass (m) of the solid bounded by mesh (V (n, 3), F (m, 3)), uniform density.

    Signed tetrahedra from the origin (divergence theorem); the benchmark meshes are
    unions of closed parts, so overlapping parts count twice (slightly denser joints).
    """
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    tot = float(vol.sum())
    if not abs(tot) > 1e-12:
        raise ValueError("mesh encloses no volume; cannot compute a centre of mass")
    return (vol[:, None] * (a + b + c) / 4.0).sum(0) / tot


def _polygon_margin(P2: np.ndarray, q: np.ndarray) -> float:
    """Signed distance (m) of 2-D point q inside the convex hull of P2 (k, 2) (negative: outside)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(P2)
    except (QhullError, ValueError):
        return -np.inf  # fewer than 3 non-collinear points: no polygon
    # hull.equations: n . x + d <= 0 inside, with |n| = 1
    return float(-(hull.equations[:, :2] @ q + hull.equations[:, 2]).max())


@dataclass(frozen=True)
class Facet:
    """A hull facet in O: outward unit normal ``n_O`` (3,), vertices on it ``P_O`` (k, 3), and
    the centre of mass's distance inside its polygon ``margin_m`` (negative: unstable)."""

    n_O: np.ndarray
    P_O: np.ndarray
    margin_m: float


def _down_rotation(n_O: np.ndarray) -> np.ndarray:
    """R_WO (3, 3) turning the unit vector n_O to -z_W (minimal rotation)."""
    n = np.asarray(n_O, float) / np.linalg.norm(n_O)
    t = np.array([0.0, 0.0, -1.0])
    v = np.cross(n, t)
    c = float(n @ t)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def stable_facets(V: np.ndarray, F: np.ndarray, tol: float = 1e-6, hull_points_O: np.ndarray | None = None) -> list[Facet]:
    """Facets of the convex hull of V (or of ``hull_points_O`` (k, 3): the part of the object over
    a support) merged when coplanar, most stable first; the centre of mass is the whole mesh's."""
    from scipy.spatial import ConvexHull

    P_all = np.asarray(V if hull_points_O is None else hull_points_O, float)
    hull = ConvexHull(P_all)
    com = center_of_mass(V, F)
    eq = np.round(hull.equations, 6)
    out = []
    for key in np.unique(eq, axis=0):
        n = key[:3] / np.linalg.norm(key[:3])
        on = np.abs(P_all @ n - float(np.max(P_all @ n))) < 1e-5 + tol
        P = P_all[on]
        R = _down_rotation(n)
        P2 = (P @ R.T)[:, :2]
        c2 = (R @ com)[:2]
        out.append(Facet(n, P, _polygon_margin(P2, c2)))
    out.sort(key=lambda f: -f.margin_m)
    return out


def rest_rotation(V: np.ndarray, F: np.ndarray, down_O, hull_points_O: np.ndarray | None = None,
                  min_margin_m: float = 0.003) -> np.ndarray:
    """R_W'O (3, 3) of the object resting on its stable hull facet whose outward normal is closest
    to ``down_O`` (3,) (yaw 0). Raises ``ValueError`` when no facet with a centre-of-mass margin of
    ``min_margin_m`` lies within 30 deg of ``down_O``."""
    d = np.asarray(down_O, float) / np.linalg.norm(down_O)
    cands = [f for f in stable_facets(V, F, hull_points_O=hull_points_O)
             if f.margin_m >= min_margin_m and f.n_O @ d > np.cos(np.deg2rad(30))]
    if not cands:
        raise ValueError(f"no stable rest facet within 30 deg of down_O={d.round(3).tolist()} "
                         f"(centre-of-mass margin >= {min_margin_m} m); choose another down direction")
    return _down_rotation(max(cands, key=lambda f: f.n_O @ d).n_O)


def rest_pose(V: np.ndarray, F: np.ndarray, down_O, yaw: float, p_xy, support_z: float = 0.0,
              min_margin_m: float = 0.003, hull_points_O: np.ndarray | None = None) -> np.ndarray:
    """X_WO (4, 4): the object resting on its stable hull facet whose normal is closest to
    ``down_O`` (3,), turned by ``yaw`` (rad) about +z_W, its centre of mass over ``p_xy`` (m),
    lowest points (of ``hull_points_O`` when given: the part over the support) at ``support_z`` (m).
    """
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ rest_rotation(V, F, down_O, hull_points_O, min_margin_m)
    com_W = R @ center_of_mass(V, F)
    P = np.asarray(V if hull_points_O is None else hull_points_O, float)
    X = np.eye(4)
    X[:3, :3] = R
    X[0, 3], X[1, 3] = p_xy[0] - com_W[0], p_xy[1] - com_W[1]
    X[2, 3] = support_z - float((P @ R.T)[:, 2].min())
    return X


def _in_polygon(P2: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(n,) bool: points P2 (n, 2) inside the convex polygon ``poly`` (k, 2) (any vertex order)."""
    from scipy.spatial import ConvexHull

    h = ConvexHull(np.asarray(poly, float))
    return np.all(P2 @ h.equations[:, :2].T + h.equations[:, 2] <= 1e-9, axis=1)


@dataclass(frozen=True)
class RestCheck:
    lowest_z: float          # lowest object point (m, W)
    n_contacts: int          # vertices within tol of the support, over its footprint
    com_margin_m: float      # centre of mass inside the contact polygon (negative: outside)
    ok: bool
    why: str


def check_rest(V: np.ndarray, F: np.ndarray, X_WO: np.ndarray, support_z: float, footprint_W=None,
               tol: float = 0.002, min_margin_m: float = 0.001, points_O: np.ndarray | None = None) -> RestCheck:
    """Is the object (mesh in O) at X_WO resting stably on a horizontal support at ``support_z``?

    ``footprint_W``: (k, 2) corners of the support top's convex outline in W (None: unbounded,
    the table). ``points_O`` (n, 3): surface points tested for contact (default the mesh
    vertices; pass dense surface samples where the object touches the support's edge).
    Points over the footprint must not be below the support (-tol); contacts are the points
    over the footprint within ``tol`` of it; the centre of mass (uniform density) must project
    at least ``min_margin_m`` inside their convex hull.
    """
    Q = np.asarray(V if points_O is None else points_O, float)
    P = Q @ X_WO[:3, :3].T + X_WO[:3, 3]
    over = np.ones(len(P), bool) if footprint_W is None else _in_polygon(P[:, :2], footprint_W)
    low = float(P[over, 2].min()) if over.any() else np.inf
    contact = over & (np.abs(P[:, 2] - support_z) <= tol)
    com = X_WO[:3, :3] @ center_of_mass(V, F) + X_WO[:3, 3]
    margin = _polygon_margin(P[contact, :2], com[:2]) if contact.sum() >= 3 else -np.inf
    why = ""
    if low < support_z - tol:
        why = f"object penetrates the support by {1e3 * (support_z - low):.1f} mm"
    elif contact.sum() < 3 or not np.isfinite(margin):
        why = f"only {int(contact.sum())} contact points (or all collinear)"
    elif margin < min_margin_m:
        why = f"centre of mass {1e3 * -margin:.1f} mm outside the support polygon"
    return RestCheck(low, int(contact.sum()), float(margin), not why, why)
