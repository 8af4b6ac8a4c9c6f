"""Checks on demonstration-set arrays, with errors that name the file, demonstration and field.

Every check raises :class:`~jfto_drake.errors.DemoFormatError`; the message says where
(``file ..., demonstration 3 ('demo_003'), field 'X_WO'``), what was found, and how to
fix it. Used both when a :class:`~jfto_drake.data.demoset.DemoSet` is built in code and
when one is loaded from disk. numpy only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jfto_drake.errors import DemoFormatError

#: max |R^T R - I| + |det R - 1| accepted for a rotation block (dimensionless).
ROTATION_TOL = 1e-4
#: max |last row - [0, 0, 0, 1]| accepted for a homogeneous pose.
LAST_ROW_TOL = 1e-9
#: a position farther than this from the robot base (m) "looks like millimetres".
MAX_WORLD_POSITION_M = 5.0
#: an object cloud larger than this along an axis, or farther from O (m), "looks like millimetres".
MAX_OBJECT_EXTENT_M = 2.0
#: fewest frames a demonstration may have (two are needed to interpolate).
MIN_FRAMES = 2
#: hand keypoints per hand (HaMeR / OpenPose order, see data/README.md).
N_HAND_KEYPOINTS = 21

_MM_HINT = "looks like millimetres, divide by 1000 (the format is in metres)"


@dataclass(frozen=True)
class Where:
    """Where an array came from, for error messages (all parts optional)."""

    file: str | None = None
    demo: int | None = None
    demo_name: str | None = None

    def error(self, field: str, text: str) -> DemoFormatError:
        parts = []
        if self.file is not None:
            parts.append(f"file {self.file}")
        if self.demo is not None or self.demo_name is not None:
            d = "demonstration"
            if self.demo is not None:
                d += f" {self.demo}"
            if self.demo_name is not None:
                d += f" ({self.demo_name!r})" if self.demo is not None else f" {self.demo_name!r}"
            parts.append(d)
        parts.append(f"field '{field}'")
        return DemoFormatError(", ".join(parts) + ": " + text)


def as_array(value, field: str, where: Where, shape: tuple, *, integer: bool = False) -> np.ndarray:
    """Convert to a float64 (or int64) array of ``shape`` (None = any size) and check finiteness."""
    try:
        arr = np.asarray(value)
    except Exception as err:  # noqa: BLE001 - ragged lists etc.
        raise where.error(field, f"cannot be read as an array ({err})") from None
    if not np.issubdtype(arr.dtype, np.number):
        raise where.error(field, f"must be a numeric array, got dtype {arr.dtype}")
    want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        raise where.error(field, f"has shape {arr.shape}, expected {want}")
    if integer:
        if np.issubdtype(arr.dtype, np.floating):
            if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
                raise where.error(field, "must hold integer indices")
        return arr.astype(np.int64)
    if np.iscomplexobj(arr):
        raise where.error(field, "must be real, got a complex array")
    arr = arr.astype(np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        kind = "NaN" if np.isnan(arr[idx]) else "Inf"
        raise where.error(field, f"contains {int(bad.sum())} non-finite value(s), first {kind} at index {list(idx)}")
    return arr


def check_poses(value, field: str, where: Where, *, n: int | None = None, single: bool = False) -> np.ndarray:
    """Homogeneous poses (n, 4, 4) (or one (4, 4) with ``single``) in the robot base frame W."""
    X = as_array(value, field, where, (4, 4) if single else (n, 4, 4))
    Xb = X[None] if single else X
    frame = (lambda i: "") if single else (lambda i: f" at frame {i}")
    dev = np.abs(Xb[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1)
    if (dev > LAST_ROW_TOL).any():
        i = int(np.argmax(dev > LAST_ROW_TOL))
        raise where.error(field, f"last row is {Xb[i, 3].tolist()}{frame(i)}, expected [0, 0, 0, 1]")
    R = Xb[:, :3, :3]
    E = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2)) + np.abs(np.linalg.det(R) - 1.0)
    if (E > ROTATION_TOL).any():
        i = int(np.argmax(E))
        raise where.error(
            field,
            f"rotation is not orthonormal{frame(i)}: max|R^T R - I| + |det R - 1| = {E[i]:.3g} > tolerance "
            f"{ROTATION_TOL:g} ({int((E > ROTATION_TOL).sum())} bad frame(s)); re-orthonormalise it, e.g. with "
            "jfto_drake.geometry.project_to_so3, or check that it is a rotation matrix (not transposed, not a reflection)",
        )
    norm = np.linalg.norm(Xb[:, :3, 3], axis=-1)
    if (norm > MAX_WORLD_POSITION_M).any():
        i = int(np.argmax(norm))
        raise where.error(
            field,
            f"position |p| = {norm[i]:.4g} m{frame(i)} is farther than {MAX_WORLD_POSITION_M:g} m from the robot "
            f"base: {_MM_HINT}",
        )
    return X


def check_timestamps(value, where: Where, n_frames: int) -> np.ndarray:
    """Timestamps (T,) in seconds, strictly increasing, T = number of pose frames >= MIN_FRAMES."""
    t = as_array(value, "t", where, (None,))
    if len(t) != n_frames:
        raise where.error("t", f"has {len(t)} timestamps but X_WO has {n_frames} poses; they must match")
    if len(t) < MIN_FRAMES:
        raise where.error("t", f"has {len(t)} frame(s); a demonstration needs at least {MIN_FRAMES}")
    dt = np.diff(t)
    if (dt <= 0).any():
        i = int(np.argmax(dt <= 0))
        raise where.error(
            "t",
            f"timestamps must increase strictly: t[{i}] = {float(t[i])!r} then t[{i + 1}] = {float(t[i + 1])!r}; "
            "drop repeated frames or sort them",
        )
    return t


def check_points(value, field: str, where: Where, *, frame: str) -> np.ndarray:
    """A non-empty point cloud (N, 3) in metres; ``frame`` is 'object' (O) or 'world' (W)."""
    P = as_array(value, field, where, (None, 3))
    if len(P) == 0:
        raise where.error(field, "is empty (0 points); give at least one point")
    if frame == "object":
        extent = float((P.max(axis=0) - P.min(axis=0)).max())
        if extent > MAX_OBJECT_EXTENT_M:
            raise where.error(field, f"object cloud extent {extent:.4g} m > {MAX_OBJECT_EXTENT_M:g} m: {_MM_HINT}")
        far = float(np.linalg.norm(P, axis=-1).max())
        if far > MAX_OBJECT_EXTENT_M:
            raise where.error(
                field,
                f"a point lies {far:.4g} m from the object frame origin (> {MAX_OBJECT_EXTENT_M:g} m): {_MM_HINT}, "
                "or the cloud is not expressed in the object frame O",
            )
    else:
        far = float(np.linalg.norm(P, axis=-1).max())
        if far > MAX_WORLD_POSITION_M:
            i = int(np.argmax(np.linalg.norm(P, axis=-1)))
            raise where.error(
                field,
                f"point {i} lies {far:.4g} m from the robot base (> {MAX_WORLD_POSITION_M:g} m): {_MM_HINT}, "
                "or crop the cloud to the workspace",
            )
    return P


def check_mesh(value, where: Where) -> tuple[np.ndarray, np.ndarray]:
    """An object mesh ``(V (n,3), F (m,3))`` in the object frame: vertices checked like object points."""
    try:
        V, F = value
    except (TypeError, ValueError):
        raise where.error("object_mesh", "must be a pair (vertices (V,3), faces (F,3)) or None") from None
    V = check_points(V, "object_mesh.vertices", where, frame="object")
    F = as_array(F, "object_mesh.faces", where, (None, 3), integer=True)
    if len(F) == 0:
        raise where.error("object_mesh.faces", "is empty; a mesh needs at least one triangle (or pass object_mesh=None)")
    if F.min() < 0 or F.max() >= len(V):
        raise where.error(
            "object_mesh.faces", f"indices span [{F.min()}, {F.max()}] but there are {len(V)} vertices (0-based)"
        )
    return V, F


def check_keypoints(value, where: Where) -> np.ndarray:
    """21 hand keypoints (21, 3) in W, metres (HaMeR / OpenPose order)."""
    K = as_array(value, "hand_keypoints_W", where, (N_HAND_KEYPOINTS, 3))
    norm = np.linalg.norm(K, axis=-1)
    if (norm > MAX_WORLD_POSITION_M).any():
        raise where.error(
            "hand_keypoints_W",
            f"keypoint {int(np.argmax(norm))} lies {norm.max():.4g} m from the robot base "
            f"(> {MAX_WORLD_POSITION_M:g} m): {_MM_HINT}",
        )
    return K


def check_width_limits(value, where: Where) -> tuple[float, float]:
    """Object width limits (min, max) in metres, 0 <= min <= max."""
    w = as_array(value, "object_width_limits", where, (2,))
    lo, hi = float(w[0]), float(w[1])
    if not (0.0 <= lo <= hi):
        raise where.error("object_width_limits", f"must satisfy 0 <= min <= max, got ({lo}, {hi})")
    if hi > MAX_OBJECT_EXTENT_M:
        raise where.error("object_width_limits", f"max width {hi:g} m > {MAX_OBJECT_EXTENT_M:g} m: {_MM_HINT}")
    return lo, hi


def check_object_physics(mass_kg, inertia_kg_m2, friction, where: Where) -> tuple:
    """The object's optional mass (kg, > 0), rotational inertia about its centre of mass in
    O's axes (3x3 kg m^2: symmetric, positive definite, principal moments obeying the
    triangle inequality) and pad-object friction coefficient (> 0); None stays None."""
    m = I = mu = None
    if mass_kg is not None:
        m = float(as_array(mass_kg, "object_mass_kg", where, ()))
        if not m > 0:
            raise where.error("object_mass_kg", f"must be a positive mass in kg, got {m:g}")
        if m > 100.0:
            raise where.error("object_mass_kg", f"{m:g} kg is far beyond any object a gripper carries: "
                                                "give the mass in kg (a 500 g bottle is 0.5)")
    if inertia_kg_m2 is not None:
        I = as_array(inertia_kg_m2, "object_inertia_kg_m2", where, (3, 3))
        if m is None:
            raise where.error("object_inertia_kg_m2", "needs object_mass_kg too (the inertia is the mass's)")
        if not np.allclose(I, I.T, atol=1e-12 + 1e-9 * np.abs(I).max()):
            raise where.error("object_inertia_kg_m2", "must be symmetric (row-major 3x3 about the centre of mass)")
        ev = np.linalg.eigvalsh(0.5 * (I + I.T))
        if not ev[0] > 0:
            raise where.error("object_inertia_kg_m2", f"must be positive definite, principal moments {ev.tolist()}")
        if ev[0] + ev[1] < ev[2] * (1 - 1e-9):
            raise where.error("object_inertia_kg_m2", f"principal moments {ev.tolist()} break the triangle "
                                                      "inequality (no rigid body has them)")
    if friction is not None:
        mu = float(as_array(friction, "object_friction", where, ()))
        if not mu > 0:
            raise where.error("object_friction", f"must be a positive friction coefficient, got {mu:g}")
    return m, I, mu
