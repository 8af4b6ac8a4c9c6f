"""Where along a task the carried object may touch the scene: lift-off and contact phases.

One definition, used by the cost (:class:`jfto_drake.collision.RobotSceneCollision`) and
the verification (:func:`jfto_drake.collision.verify_trajectory`):

* **Lift-off window**: the first ``liftoff_waypoints(liftoff_phase, T+1)`` waypoints
  (``ceil(liftoff_phase * (T+1))``; the verifier's dense configurations with path
  coordinate s < that number). The object leaves its support there; it may stay in the
  contact it had at t = 0 but not go deeper (cost: each point's own t = 0 distance is its
  floor; verifier: the object's t = 0 depth + ``support_tolerance``).
* **Contact phases** (:class:`ContactPhase`, e.g. the drill bit in the foam, the hammer
  on the nail): inside ``start <= phase <= end`` (waypoint t has phase t / T) the object
  may penetrate the scene up to the depth the demonstrations reach there (+2 mm), but
  only *near the demonstrated contact*: the rule, as stored scene clouds carry no
  fixture labels, is that an object point (cost) or the object's witness point of a
  contact (verifier) is within ``radius_m`` (3 cm) of where that same point of the
  object is in at least one demonstration at that phase. Anything else (another part
  of the object, another place in the scene, outside the interval) is a collision.

Where the numbers come from (:func:`task_windows`): ``task.json`` ``extra.liftoff_phase``
when the task has it, else ``jfto_drake.data.phases.liftoff_phase(demos)`` computed from
the demonstrations, else the fixed :data:`LIFTOFF_FRACTION`; contact phases from
``jfto_drake.data.phases.contact_phases(demos)`` or ``extra.contact_phases``
(``[{"fixture", "start", "end"}, ...]``), else none.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from jfto_drake.collision.solid import SceneCloudError

#: Lift-off window used when a task gives none, as a fraction of the waypoints from t = 0.
LIFTOFF_FRACTION = 0.1
#: An object point is "at the demonstrated contact" within this distance of its demonstrated position, m.
CONTACT_RADIUS_M = 0.03
#: Depth tolerated beyond the deepest demonstrated penetration (and beyond the t = 0 depth at lift-off), m.
CONTACT_TOLERANCE_M = 0.002


def liftoff_waypoints(fraction: float, n_waypoints: int) -> int:
    """Number of waypoints from t = 0 in the lift-off window: ``ceil(fraction * n_waypoints)``.

    The cost treats waypoints ``0 .. n-1`` as lift-off; the verification tolerates the
    start contact at dense configurations strictly before waypoint ``n`` (path coordinate
    ``s < n``). Returns 0 when ``fraction <= 0``; never more than ``n_waypoints``.
    """
    if not (0.0 <= float(fraction) <= 1.0):
        raise SceneCloudError(f"liftoff_fraction must be in [0, 1], got {fraction}")
    if fraction <= 0 or n_waypoints <= 0:
        return 0
    return min(int(n_waypoints), math.ceil(float(fraction) * int(n_waypoints)))


@dataclass
class ContactPhase:
    """A phase interval in which the demonstrations make the object touch a fixture.

    Attributes:
        fixture: the fixture's name (for reports; the scene cloud has no labels).
        start, end: the interval, phase in [0, 1].
        phases: (K,) phases in [start, end] at which ``X_WO_demos`` is sampled.
        X_WO_demos: (n_demos, K, 4, 4) the demonstrated object poses there.
        radius_m: "near the demonstrated contact" radius, m.
        tolerance_m: depth tolerated beyond the deepest demonstrated one, m.
    """

    fixture: str
    start: float
    end: float
    phases: np.ndarray
    X_WO_demos: np.ndarray
    radius_m: float = CONTACT_RADIUS_M
    tolerance_m: float = CONTACT_TOLERANCE_M

    def contains(self, phase: np.ndarray) -> np.ndarray:
        """(...,) bool: the phases lie in [start, end]."""
        s = np.asarray(phase, dtype=np.float64)
        return (s >= self.start - 1e-12) & (s <= self.end + 1e-12)

    def sample_index(self, phase: np.ndarray) -> np.ndarray:
        """(...,) index of the demonstration sample nearest to each phase (...,)."""
        s = np.asarray(phase, dtype=np.float64)
        return np.abs(s[..., None] - self.phases).argmin(axis=-1)

    def demo_points(self, p_O: np.ndarray) -> np.ndarray:
        """(n_demos, K, N, 3) where the demonstrations put the object points p_O (N, 3), m in W."""
        X = self.X_WO_demos
        p = np.asarray(p_O, dtype=np.float64)
        return np.matmul(X[:, :, None, :3, :3], p[:, :, None])[..., 0] + X[:, :, None, :3, 3]

    def within(self, p_demo: np.ndarray, p_W: np.ndarray) -> np.ndarray:
        """(..., N) bool: p_W (..., N, 3) is within ``radius_m`` of the same point in at least
        one demonstration, p_demo (..., n_demos, N, 3)."""
        e = p_demo - np.asarray(p_W, float)[..., None, :, :]
        d2 = e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1] + e[..., 2] * e[..., 2]  # (a size-3 .sum is slow)
        return d2.min(axis=-2) <= self.radius_m ** 2

    def near_demo(self, p_O: np.ndarray, p_W: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """(..., N) bool: object points p_O (N, 3) in O, placed at p_W (..., N, 3) in W at
        phases (...,), lie within ``radius_m`` of where at least one demonstration puts
        the same points at that phase (the demonstration sample nearest to the phase)."""
        X = np.moveaxis(self.X_WO_demos[:, self.sample_index(phase)], 0, -3)          # (..., D, 4, 4)
        p_demo = np.matmul(X[..., None, :3, :3], np.asarray(p_O, float)[:, :, None])[..., 0] + X[..., None, :3, 3]
        return self.within(p_demo, p_W)

    def to_dict(self) -> dict:
        return {"fixture": self.fixture, "start": float(self.start), "end": float(self.end),
                "radius_m": float(self.radius_m), "tolerance_m": float(self.tolerance_m)}


@dataclass
class CollisionWindows:
    """The task's lift-off window and contact phases (see the module docstring).

    Attributes:
        liftoff_phase: lift-off window as a fraction of the waypoints from t = 0.
        contacts: the contact phases.
        source: where ``liftoff_phase`` came from (for reports).
        contacts_source: where ``contacts`` came from: the task's ``extra.contact_phases`` or,
            when it declares none, what was detected in the demonstrations and why.
    """

    liftoff_phase: float = LIFTOFF_FRACTION
    contacts: tuple[ContactPhase, ...] = field(default_factory=tuple)
    source: str = "default"
    contacts_source: str = "none"

    def __post_init__(self) -> None:
        lp = float(self.liftoff_phase)
        if not (np.isfinite(lp) and 0.0 <= lp <= 1.0):
            raise SceneCloudError(f"liftoff_phase must be in [0, 1] (a fraction of the motion), got {self.liftoff_phase}")
        self.liftoff_phase = lp
        for c in self.contacts:
            if not (0.0 <= c.start <= c.end <= 1.0):
                raise SceneCloudError(f"contact phase {c.fixture!r}: need 0 <= start <= end <= 1, got "
                                      f"[{c.start}, {c.end}]")

    def to_dict(self) -> dict:
        return {"liftoff_phase": self.liftoff_phase, "source": self.source,
                "contacts": [c.to_dict() for c in self.contacts], "contacts_source": self.contacts_source}


def contact_phase_from_demos(demos, fixture: str, start: float, end: float, n_samples: int | None = None,
                             radius_m: float = CONTACT_RADIUS_M,
                             tolerance_m: float = CONTACT_TOLERANCE_M) -> ContactPhase:  # noqa: ANN001
    """A :class:`ContactPhase` with the demonstrated object poses of ``demos`` (a DemoSet)
    sampled every 0.005 of phase (at least 2 samples) in [start, end]."""
    start, end = float(start), float(end)
    if not (0.0 <= start <= end <= 1.0):
        raise SceneCloudError(f"contact phase {fixture!r}: need 0 <= start <= end <= 1, got [{start}, {end}]")
    K = n_samples or max(2, int(np.ceil((end - start) / 0.005)) + 1)
    s = np.linspace(start, end, K)
    X = np.stack([d.pose_at(s) for d in demos.demos])
    return ContactPhase(fixture, start, end, s, X, radius_m, tolerance_m)


def task_windows(demos) -> CollisionWindows:  # noqa: ANN001
    """The :class:`CollisionWindows` of a DemoSet (sources in the module docstring)."""
    extra = getattr(getattr(demos, "metadata", None), "extra", {}) or {}
    try:
        from jfto_drake.data import phases as ph
    except ImportError:  # the data module's phase helpers are optional
        ph = None
    if "liftoff_phase" in extra:
        lp, source = float(extra["liftoff_phase"]), "task.json extra.liftoff_phase"
    elif ph is not None and hasattr(ph, "liftoff_phase"):
        lp, source = float(ph.liftoff_phase(demos)), "jfto_drake.data.phases.liftoff_phase(demos)"
    else:
        lp, source = LIFTOFF_FRACTION, f"default LIFTOFF_FRACTION = {LIFTOFF_FRACTION}"
    if "contact_phases" in extra:
        try:
            spec = ph.contact_phases(demos) if ph is not None else extra["contact_phases"]
        except ValueError as e:  # a malformed entry: the same error type as the checks below
            raise SceneCloudError(str(e)) from e
        contacts_source = f"task.json extra.contact_phases ({len(spec)} declared)"
    else:
        spec, contacts_source = detected_contact_phases(demos)
    contacts = []
    for c in spec or []:
        try:
            contacts.append(contact_phase_from_demos(demos, str(c["fixture"]), float(c["start"]), float(c["end"])))
        except (KeyError, TypeError) as e:
            raise SceneCloudError(f"contact phase {c!r} must be a dict with 'fixture', 'start', 'end': {e}") from e
    return CollisionWindows(lp, tuple(contacts), source, contacts_source)


def detected_contact_phases(demos) -> tuple[list[dict], str]:  # noqa: ANN001
    """Contact phases found in the demonstrations when the task declares none: the phases where the
    carried object's points come within a few mm of the scene cloud while it moves, or where it is
    put down at the end (:func:`jfto_drake.data.check.detect_scene_contacts`), merged over the
    demonstrations into ``{"fixture": "scene", "start", "end"}`` intervals; and a sentence for the
    report saying what was found and why."""
    if getattr(demos, "scene_points_W", None) is None or len(demos.scene_points_W) == 0 or len(demos) == 0:
        return [], "none declared; no scene cloud to detect contacts against"
    from jfto_drake.data.check import CONTACT_DIST_M, detect_scene_contacts

    rows = sorted(detect_scene_contacts(demos), key=lambda r: r["start"])
    merged: list[dict] = []
    for r in rows:
        if merged and r["start"] <= merged[-1]["end"]:
            m = merged[-1]
            m["end"] = max(m["end"], r["end"])
            m["demos"].add(r["demo"])
            m["kinds"].add(r["kind"])
        else:
            merged.append({"start": r["start"], "end": r["end"], "demos": {r["demo"]}, "kinds": {r["kind"]}})
    if not merged:
        return [], (f"none declared; none detected (no demonstration brings the object within "
                    f"{CONTACT_DIST_M * 1000:.0f} mm of the scene after lift-off)")
    words = "; ".join(f"[{m['start']:.3f}, {m['end']:.3f}] ({' and '.join(sorted(k.replace('_', '-') for k in m['kinds']))}"
                      f" in {len(m['demos'])} of {len(demos)} demonstrations)" for m in merged)
    return ([{"fixture": "scene", "start": m["start"], "end": m["end"]} for m in merged],
            f"none declared; detected in the demonstrations (object within {CONTACT_DIST_M * 1000:.0f} mm of the "
            f"scene cloud after lift-off): {words}")
