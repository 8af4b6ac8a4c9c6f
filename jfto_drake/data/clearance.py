"""Clearance of the demonstrated object from the scene outside the intended-contact windows.

A human carrying a tool does not scrape it along fixtures: away from the rest contact
(phases up to ``extra.liftoff_phase``) and the declared tool-fixture contacts
(``extra.contact_phases``), every demonstration's object should clear the scene. This
module measures it with the project's exact signed scene field
(:class:`jfto_drake.collision.fields.ExactDistanceField` on the scene cloud): per
demonstration, per frame, the minimum signed distance (m) of the object's points moved
by X_WO; negative = inside the scene solid.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jfto_drake.data.phases import contact_phases

MIN_CLEARANCE_M = 0.015  # what a demonstration must keep outside the windows


@dataclass
class ClearanceReport:
    """Per-frame clearance of one demonstration set.

    Attributes:
        per_demo: list of (T_i,) arrays, signed min distance (m) of the object to the scene per frame.
        outside: list of (T_i,) bool arrays, True where the frame lies outside every window.
        names: demonstration names.
    """

    per_demo: list
    outside: list
    names: list

    def min_outside(self) -> tuple[float, str | None, float | None]:
        """(min clearance m outside the windows, demo name, phase index) -- (inf, None, None) if no frame."""
        best = (np.inf, None, None)
        for d, m, n in zip(self.per_demo, self.outside, self.names):
            if m.any():
                k = int(np.argmin(np.where(m, d, np.inf)))
                if d[k] < best[0]:
                    best = (float(d[k]), n, k)
        return best


def outside_windows(phase: np.ndarray, liftoff: float, contacts: list[dict]) -> np.ndarray:
    """(T,) bool: phases strictly after ``liftoff`` and outside every ``{"start", "end"}`` contact window."""
    s = np.asarray(phase, float)
    m = s > float(liftoff)
    for c in contacts:
        m &= ~((s >= float(c["start"])) & (s <= float(c["end"])))
    return m


def object_scene_clearance(demoset, field=None, point_stride: int = 1) -> ClearanceReport:
    """Signed clearance (m) of the demonstrated object from the scene, per demonstration and frame.

    Args:
        demoset: a DemoSet with ``object_points_O`` (N, 3, O, m), ``scene_points_W`` (M, 3, W, m) and
            ``metadata.extra["liftoff_phase"]`` (0 when absent) and ``contact_phases``.
        field: a distance field of the scene (default: ``ExactDistanceField(scene_points_W)``).
        point_stride: use every ``point_stride``-th object point (1 = all; larger is faster and can
            only over-estimate the clearance, by at most the point spacing).

    Raises ``ValueError`` for a ``point_stride`` below 1.
    """
    if int(point_stride) < 1:
        raise ValueError(f"point_stride must be >= 1, got {point_stride}")
    if field is None:
        from jfto_drake.collision.fields import ExactDistanceField

        field = ExactDistanceField(np.asarray(demoset.scene_points_W, float))
    P_O = np.asarray(demoset.object_points_O, float)[:: int(point_stride)]
    extra = (getattr(getattr(demoset, "metadata", None), "extra", None) or {})
    lo = float(extra.get("liftoff_phase", 0.0))
    cps = contact_phases(demoset)
    per, outs, names = [], [], []
    for d in demoset:
        X = np.asarray(d.X_WO, float)
        Q = np.einsum("tij,nj->tni", X[:, :3, :3], P_O) + X[:, None, :3, 3]
        per.append(np.asarray(field.distance(Q.reshape(-1, 3))).reshape(len(X), -1).min(axis=1))
        outs.append(outside_windows(d.phase, lo, cps))
        names.append(d.name)
    return ClearanceReport(per, outs, names)


__all__ = ["MIN_CLEARANCE_M", "ClearanceReport", "outside_windows", "object_scene_clearance"]
