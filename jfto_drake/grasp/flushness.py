"""Hard flushness measures of a parallel-gripper grasp (numpy; reported by the verification).

Independent of the optimizer's smooth values (``grasp_geometry.GraspGeometry.flush_bands``):
plain sets and a discrete search, on the object cloud moved into G (``p_G = inv(X_OG) p_O``).

- ``seat_rotation_deg``: closing two parallel pads on a free rigid object turns it towards a
  local minimum of its width along the closing axis y_G (the pads do work until the width
  cannot shrink). Measured by steepest descent of the hard width ``max y - min y`` of the
  points inside the closing region, over rotations of the object about x_G and z_G through
  G's origin (steps 1, 0.5, 0.25 deg, at most ``max_deg``): the angle of the local minimum
  reached from the planned grasp. 0 for pads flush on parallel faces; the face tilt for a
  tilted box; it is what the simulated closing turned the object by on metertape (plan 4.4 deg,
  simulation 3.9 deg) and metertape_multimodal (1.35 vs 1.74 deg). An object resting on a
  support turns less than this (cup 1.4 vs 0.3 deg).
- ``tilt_pos_deg``, ``tilt_neg_deg``: angle between the closing axis and the mean outward
  normal of each side's first-contact band (points of the region within ``band_m`` of that
  side's extreme whose normals lie in the friction cone).
- ``contact_offset_m``: distance in the pad plane (x_G, z_G) between the two bands' centroids.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Flushness:
    """Hard flushness of one grasp; see the module docstring (degrees, metres)."""

    seat_rotation_deg: float
    tilt_pos_deg: float
    tilt_neg_deg: float
    contact_offset_m: float

    def flush(self, tol_deg: float = 2.0) -> bool:
        """Closing turns the object by at most ``tol_deg`` (the seat rotation)."""
        return bool(self.seat_rotation_deg <= tol_deg)


def rot_xz(ax, az) -> np.ndarray:
    """R = Rz(az) Rx(ax): (3, 3) for scalars, (..., 3, 3) for arrays of angles (rad)."""
    from jfto_drake import geometry as G

    ax, az = np.broadcast_arrays(np.asarray(ax, float), np.asarray(az, float))
    e = np.eye(3)
    return G.so3_exp(az[..., None] * e[2]) @ G.so3_exp(ax[..., None] * e[0])


def _width(Q: np.ndarray, lo: np.ndarray, hi: np.ndarray, R: np.ndarray) -> float:
    """Width along y of the points Q (P, 3) turned by R inside the box [lo, hi]; inf when empty."""
    Qr = Q @ R.T
    y = Qr[np.all((Qr >= lo) & (Qr <= hi), axis=-1), 1]
    return float(y.max() - y.min()) if len(y) else float("inf")


def seat_rotation_deg(Q_G: np.ndarray, closing_box: np.ndarray, max_deg: float = 20.0,
                      min_slope_m: float = 0.002) -> float:
    """Angle (deg) of the local width minimum reached by steepest descent from the grasp; see the
    module docstring. Q_G (P, 3) object points in G, m; closing_box (2, 3) [lo, hi] in G.
    A step is taken only where the width falls by at least ``min_slope_m`` per radian (the
    width's slope is the distance between the contacts, the lever of the closing torque: a
    disc held across its rim falls 0.1 mm over 3 deg, which friction at the pads holds)."""
    lo, hi = np.asarray(closing_box, float)
    r = np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))) + 1e-3
    Q = np.asarray(Q_G, float)
    Q = Q[np.linalg.norm(Q, axis=1) <= r]            # points that any turn keeps out of the region are dropped
    a = np.zeros(2)
    w = _width(Q, lo, hi, np.eye(3))
    if not np.isfinite(w):
        return float("nan")
    steps = [(dx, dz) for dx in (-1, 0, 1) for dz in (-1, 0, 1) if dx or dz]
    lim = np.deg2rad(max_deg)
    for step in np.deg2rad([1.0, 0.5, 0.25]):
        for _ in range(int(2 * max_deg / np.rad2deg(step)) + 1):
            cand = [a + step * np.array(d) for d in steps]
            cand = [b for b in cand if np.all(np.abs(b) <= lim)]
            # the best step by the width fall per radian (diagonal steps are sqrt 2 longer)
            fall = [(w - _width(Q, lo, hi, rot_xz(*b))) / np.linalg.norm(b - a) for b in cand]
            k = int(np.argmax(fall)) if fall else -1
            if k < 0 or not fall[k] > max(min_slope_m, 1e-7 / step):
                break
            a = cand[k]
            w = _width(Q, lo, hi, rot_xz(*a))
    return float(np.rad2deg(np.linalg.norm(a)))


def flushness(X_OG: np.ndarray, points_O: np.ndarray, normals_O: np.ndarray | None, closing_box: np.ndarray,
              cos_cone: float, band_m: float = 0.001) -> Flushness:
    """:class:`Flushness` of grasp ``X_OG`` (4, 4) on ``points_O`` (P, 3) with outward ``normals_O``
    (P, 3) (None: the tilts and offset are NaN) for the region ``closing_box`` (2, 3) in G and the
    friction cone ``cos_cone`` (cos atan(mu))."""
    X = np.asarray(X_OG, float).reshape(4, 4)
    R, p = X[:3, :3], X[:3, 3]
    Q = (np.asarray(points_O, float) - p) @ R
    seat = seat_rotation_deg(Q, closing_box)
    nan = float("nan")
    if normals_O is None:
        return Flushness(seat, nan, nan, nan)
    NG = np.asarray(normals_O, float) @ R
    lo, hi = np.asarray(closing_box, float)
    region = np.all((Q >= lo) & (Q <= hi), axis=-1)
    if not region.any():
        return Flushness(seat, nan, nan, nan)
    tilts, cents = [], []
    for sign in (1.0, -1.0):
        y = sign * Q[:, 1]
        band = region & (y >= y[region].max() - band_m) & (sign * NG[:, 1] >= cos_cone)
        if not band.any():
            tilts.append(90.0)
            cents.append(np.full(2, nan))
            continue
        m = sign * NG[band].mean(0)
        tilts.append(float(np.rad2deg(np.arctan2(np.hypot(m[0], m[2]), m[1]))))
        cents.append(Q[band][:, [0, 2]].mean(0))
    return Flushness(seat, tilts[0], tilts[1], float(np.linalg.norm(cents[0] - cents[1])))
