"""Phase metadata of a demonstration set: when the object leaves its support, and when the
demonstrations mean the tool to touch a fixture.

``liftoff_phase(demoset)`` is computed from the demonstrations alone (object points moved
by X_WO), so any demonstration set gets it; ``contact_phases(demoset)`` reads the
intended tool-fixture contacts from the metadata (``extra.contact_phases``, written by
the benchmark generator), which cannot be inferred from poses alone.

Contract (``task.json``): ``extra.liftoff_phase`` is a float in [0, 1];
``extra.contact_phases`` is a list of ``{"fixture": NAME, "start": PHASE, "end": PHASE}``.
"""
from __future__ import annotations

import numpy as np


def _lowest_z(P_O: np.ndarray, X_WO: np.ndarray) -> np.ndarray:
    """(T,) lowest height (m, W) of the points P_O (N, 3) carried by poses X_WO (T, 4, 4)."""
    z = np.einsum("tj,nj->tn", X_WO[:, 2, :3], P_O) + X_WO[:, 2, 3][:, None]
    return z.min(axis=1)


def first_rise_phase(P_O: np.ndarray, X_WO: np.ndarray, phase: np.ndarray, rise_m: float = 0.005) -> float:
    """First phase at which the lowest object point is more than ``rise_m`` above its t = 0 height
    (1.0 when it never is). P_O (N, 3) in O; X_WO (T, 4, 4); phase (T,) in [0, 1]."""
    z = _lowest_z(np.asarray(P_O, float), np.asarray(X_WO, float))
    up = np.nonzero(z > z[0] + rise_m)[0]
    return float(phase[up[0]]) if len(up) else 1.0


def liftoff_phase(demoset, rise_m: float = 0.005) -> float:
    """Max over demonstrations of the first phase at which the object's lowest point is more
    than ``rise_m`` (m) above its t = 0 height; 1.0 for a demonstration that never rises.

    Uses ``demoset.object_points_O`` (N, 3) moved by each demonstration's X_WO (T, 4, 4) and
    its phase (T,). Raises ``ValueError`` for a non-positive ``rise_m`` or an empty set.
    """
    if not rise_m > 0:
        raise ValueError(f"rise_m must be positive (metres), got {rise_m}")
    if len(demoset) == 0:
        raise ValueError("liftoff_phase needs at least one demonstration")
    P_O = np.asarray(demoset.object_points_O, float)
    return max(first_rise_phase(P_O, d.X_WO, d.phase, rise_m) for d in demoset)


def contact_phases(demoset) -> list[dict]:
    """The intended tool-fixture contacts ``[{"fixture", "start", "end"}, ...]`` from
    ``metadata.extra["contact_phases"]`` (empty list when absent).

    Raises ``ValueError`` naming the entry when an entry is malformed (missing keys,
    phases outside [0, 1], start > end).
    """
    meta = getattr(demoset, "metadata", None)
    raw = (getattr(meta, "extra", None) or {}).get("contact_phases", [])
    out = []
    for k, e in enumerate(raw or []):
        try:
            f, s, t = str(e["fixture"]), float(e["start"]), float(e["end"])
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"extra.contact_phases[{k}] must be {{'fixture': NAME, 'start': PHASE, 'end': PHASE}}, "
                             f"got {e!r}") from err
        if not (0.0 <= s <= t <= 1.0):
            raise ValueError(f"extra.contact_phases[{k}] ({f}): need 0 <= start <= end <= 1, got {s}, {t}")
        out.append({"fixture": f, "start": s, "end": t})
    return out


__all__ = ["liftoff_phase", "contact_phases", "first_rise_phase"]
