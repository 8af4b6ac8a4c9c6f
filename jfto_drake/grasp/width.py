"""The object's width between the pads of a grasp: how far the gripper closes on it.

For a grasp X_OG the object points are moved into G; those inside the closing region
(x in ``pad_x``, |y| <= ``max_opening`` / 2, z in ``pad_z``: the volume the pads sweep
when they close, :meth:`GripperDims.closing_box`) are what the pads close on, and their
span along the closing axis y_G, ``max y - min y``, is the width the pads stop at. The
carrying opening follows from it (``jfto_drake.task_models.carry_opening``) instead
of from a width the task declares.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .gripper import gripper_dims


def grasp_width(X_OG: np.ndarray, points_O: np.ndarray, gripper: Any = None) -> np.ndarray:
    """Width (m) of the object between the pads of each grasp: the span along y_G of the
    object points inside the closing region; NaN for a grasp with no point there.

    Args:
        X_OG: (4, 4) or (K, 4, 4) grasp poses in the object frame O.
        points_O: (N, 3) object points in O (m).
        gripper: ``GripperDims``, the robot's ``GripperGeometry`` or None (the Piper's).

    Returns:
        (K,) widths in metres (a 0-d array for one (4, 4) pose).
    """
    d = gripper_dims(gripper)
    X = np.asarray(X_OG, dtype=float)
    one = X.shape == (4, 4)
    X = X.reshape(-1, 4, 4)
    if X.shape[1:] != (4, 4):
        raise ValueError(f"X_OG must be (4, 4) or (K, 4, 4), got {np.shape(X_OG)}")
    P = np.asarray(points_O, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
        raise ValueError(f"points_O must be a non-empty (N, 3) array of object points, got {P.shape}")
    lo, hi = d.closing_box()
    out = np.full(len(X), np.nan)
    for k, Xk in enumerate(X):
        Q = (P - Xk[:3, 3]) @ Xk[:3, :3]                          # points in G
        inside = np.all((Q >= lo) & (Q <= hi), axis=1)
        if inside.any():
            y = Q[inside, 1]
            out[k] = float(y.max() - y.min())
    return out[0] if one else out


__all__ = ["grasp_width"]
