"""``jfto data check``: can the Piper do this task? Answered in seconds, before any training.

:func:`check_task` reads a demonstration set and reports, as a list of :class:`Finding`:

- **units**: object size, path length and durations against what metres and seconds give
  (millimetres and milliseconds show up as objects metres wide or minutes-long demonstrations);
- **frames**: the object cloud around O's origin (not in W), the object resting on the scene at
  t = 0 with W z-up, the human grasp frames H near the object at t = 0;
- **reach**: per demonstration and phase, whether some gripper pose G = X_WO X_OG with a human or
  GPG grasp X_OG can be reached, and if not why: ``reach`` (the grasp point is beyond the arm's
  reach from the shoulder), ``wrist`` (the position is reached, the orientation is not),
  ``collision`` (reached, but the arm or gripper is inside the scene cloud);
- **follow**: per demonstration, the share of phases one grasp follows continuously (the planner's
  initial guesses are made this way);
- **size**: the object's extents against the gripper's opening and the task's width limits;
- **contacts**: put-down and contact phases (:func:`detect_scene_contacts`: the object's points
  within a few mm of the scene cloud while it moves) against the declared ``extra.contact_phases``.

``plannable`` is False when some phase is unreachable for every demonstration with every grasp
(so no plan near the demonstrations exists), or the object cannot be grasped at all. The cheap
mode (``cheap=True``, about a second) decides it from the reach sphere alone, which no grasp can
beat, so ``jfto plan`` runs it first and stops on it; the full check (``jfto data check``) adds the
IK, the planner's own batched damped least squares (:func:`jfto_drake.planning.starts.batched_ik`)
on the torch forward kinematics, a few seconds more.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: status codes of a (demonstration, phase): what blocks every grasp tried there
OK, REACH, WRIST, COLLISION = 0, 1, 2, 3
STATUS_NAMES = {OK: "ok", REACH: "reach", WRIST: "wrist", COLLISION: "collision"}
STATUS_MEANING = {
    REACH: "the gripper would have to be farther from the shoulder than the arm reaches",
    WRIST: "the position is reachable but no gripper orientation of the grasps tried is (wrist/joint limits)",
    COLLISION: "the pose is reachable only with the arm or gripper inside the scene cloud",
}
POS_TOL, ROT_TOL = 5e-3, 0.05   # the planner's initial-guess IK tolerances (m, rad)
GRASP_OUTSIDE_M = 0.02          # how far a grasp frame's origin may lie outside the object's points (m)


@dataclass
class Finding:
    level: str      # "error" (cannot plan), "warning" (likely wrong), "info"
    topic: str      # units, frames, reach, follow, size, contacts
    message: str

    def line(self) -> str:
        return f"[{self.level}] {self.topic}: {self.message}"


@dataclass
class CheckReport:
    """The result of :func:`check_task`. ``status`` (n_demos, n_phases) holds the codes above."""

    task: str
    findings: list[Finding]
    phases: np.ndarray
    status: np.ndarray
    follow_fraction: np.ndarray          # (n_demos,) share of phases one grasp follows
    reach_m: float
    shoulder_W: np.ndarray
    n_grasps: dict = field(default_factory=dict)
    timing_s: dict = field(default_factory=dict)
    X_WO: np.ndarray | None = None       # (n_demos, n_phases, 4, 4), for the figure
    contacts: list = field(default_factory=list)   # detect_scene_contacts' rows
    cheap: bool = False

    @property
    def plannable(self) -> bool:
        return not any(f.level == "error" for f in self.findings)

    def failing_phases(self, code: int | None = None) -> dict[str, list[float]]:
        """Reason name -> sorted phases at which *every* demonstration fails (for that reason in at least one)."""
        all_bad = (self.status != OK).all(axis=0)
        out: dict[str, list[float]] = {}
        for c in (REACH, WRIST, COLLISION):
            if code is not None and c != code:
                continue
            m = all_bad & (self.status == c).any(axis=0)
            if m.any():
                out[STATUS_NAMES[c]] = [round(float(s), 3) for s in self.phases[m]]
        return out

    def lines(self) -> list[str]:
        ok = "can be planned" if self.plannable else "CANNOT be planned"
        mode = "geometric check (reach sphere, no IK)" if self.cheap else "full check"
        out = [f"task {self.task}: {ok} ({sum(f.level == 'error' for f in self.findings)} error(s), "
               f"{sum(f.level == 'warning' for f in self.findings)} warning(s); {mode} in "
               f"{self.timing_s.get('total_s', float('nan')):.1f} s)"]
        out += ["  " + f.line() for f in self.findings]
        return out

    def to_dict(self) -> dict:
        return {"task": self.task, "plannable": self.plannable,
                "findings": [f.__dict__ for f in self.findings], "phases": self.phases.tolist(),
                "status": self.status.tolist(), "status_names": STATUS_NAMES,
                "follow_fraction": self.follow_fraction.tolist(), "reach_m": self.reach_m,
                "shoulder_W": self.shoulder_W.tolist(), "n_grasps": self.n_grasps,
                "failing_phases": self.failing_phases(), "contacts": self.contacts, "cheap": self.cheap,
                "timing_s": self.timing_s}


def _ranges(phases: np.ndarray, mask: np.ndarray) -> str:
    """'0.25-0.50, 0.88' for the runs of True in ``mask`` over the phase grid."""
    return ", ".join(f"{phases[i]:.2f}" if i == j else f"{phases[i]:.2f}-{phases[j]:.2f}" for i, j in _runs(mask))


_REACH_CACHE: dict = {}


def arm_reach(piper, fk, n: int = 20000, seed: int = 0) -> tuple[np.ndarray, float]:
    """(shoulder point in W, the largest distance of G from it over ``n`` random in-limit joint angles):
    the radius beyond which no grasp frame can be put (0.745 m for the Piper)."""
    import torch

    key = (tuple(np.round(piper.X_WB.ravel(), 9)), n, seed)
    if key not in _REACH_CACHE:
        shoulder = piper.link_poses(np.zeros(6))["link2"][:3, 3]
        q = np.random.default_rng(seed).uniform(piper.q_lower, piper.q_upper, (n, 6))
        with torch.no_grad():
            p = fk.X_WG(torch.as_tensor(q)).numpy()[:, :3, 3]
        _REACH_CACHE[key] = (shoulder, float(np.linalg.norm(p - shoulder, axis=1).max()))
    return _REACH_CACHE[key]


# ---------------------------------------------------------------- units and frames
def _units_and_frames(demos, X: np.ndarray, findings: list[Finding]) -> None:
    P = np.asarray(demos.object_points_O, float)
    ext = P.max(0) - P.min(0)
    size = float(ext.max())
    if size > 0.5:
        findings.append(Finding("warning", "units", f"the object cloud is {size:.2f} m across: units must be metres "
                                "(centimetres? divide by 100)"))
    elif size < 0.01:
        findings.append(Finding("warning", "units", f"the object cloud is only {size * 1000:.1f} mm across: units must be "
                                "metres (a scale factor wrong?)"))
    for d in demos:
        dur = float(d.t[-1] - d.t[0])
        path = float(np.linalg.norm(np.diff(d.X_WO[:, :3, 3], axis=0), axis=1).sum())
        if dur > 300:
            findings.append(Finding("warning", "units", f"demonstration {d.name!r} lasts {dur:.0f} s: timestamps must be "
                                    "seconds (milliseconds? divide by 1000)"))
        if path > 5.0:
            findings.append(Finding("warning", "units", f"demonstration {d.name!r}'s object travels {path:.1f} m: "
                                    "positions must be metres"))
    # O: the object cloud lies around O's origin, not at its place in W
    c, r = P.mean(0), 0.5 * float(np.linalg.norm(ext))
    p0 = X[:, 0, :3, 3]
    if np.linalg.norm(c) > max(2 * r, 0.05):
        where = " (it lies where the object is at t = 0: the cloud looks like it is in W, not O)" \
            if np.min(np.linalg.norm(p0 - c, axis=1)) < max(r, 0.03) else ""
        findings.append(Finding("warning", "frames", f"the object cloud's centre is {np.linalg.norm(c):.3f} m from O's "
                                f"origin, the object is {2 * r:.3f} m across{where}; object_points.ply must be in O"))
    # W z-up, object resting on the scene at t = 0
    S = np.asarray(demos.scene_points_W, float)
    gaps = []
    for k, d in enumerate(demos):
        Pw = P @ X[k, 0, :3, :3].T + X[k, 0, :3, 3]
        lo = Pw[np.argmin(Pw[:, 2])]
        col = S[np.linalg.norm(S[:, :2] - Pw[:, :2].mean(0), axis=1) < max(r, 0.02)]
        below = col[col[:, 2] <= Pw[:, 2].max()]
        gaps.append(np.nan if len(below) == 0 else float(lo[2] - below[:, 2].max()))
    gaps = np.asarray(gaps)
    if np.all(np.isnan(gaps)):
        findings.append(Finding("warning", "frames", "no scene point lies under the object at t = 0 in any "
                                "demonstration: W must be z-up (the robot base frame), and the scene cloud must "
                                "include the surface the object starts on"))
    else:
        g = np.nanmedian(gaps)
        if g < -0.02:
            findings.append(Finding("warning", "frames", f"at t = 0 the object's lowest point is {-g * 100:.1f} cm inside "
                                    "the scene below it (median over demonstrations): O and the object cloud disagree, "
                                    "or W is not z-up"))
        elif g > 0.05:
            findings.append(Finding("warning", "frames", f"at t = 0 the object's lowest point is {g * 100:.1f} cm above "
                                    "the scene below it (median): the planner expects the object to start at rest on "
                                    "the scene; is W z-up?"))
        else:
            findings.append(Finding("info", "frames", f"the object starts on the scene (lowest point {g * 1000:+.0f} mm "
                                    "from the surface below it, median over demonstrations)"))
    for k, d in enumerate(demos):
        if d.X_WH is None:
            continue
        Pw = P @ X[k, 0, :3, :3].T + X[k, 0, :3, 3]
        dist = float(np.min(np.linalg.norm(Pw - d.X_WH[:3, 3], axis=1)))
        if dist > 0.05:
            alt = X[k, 0] @ d.X_WH
            hint = " (as X_OH it would be on the object: X_WH must be in W)" \
                if np.min(np.linalg.norm(Pw - alt[:3, 3], axis=1)) < 0.03 else ""
            findings.append(Finding("warning", "frames", f"demonstration {d.name!r}: the human grasp frame H is "
                                    f"{dist:.3f} m from the object at t[0]{hint}"))
    if not np.allclose(demos.metadata.X_WB, np.eye(4)):
        findings.append(Finding("info", "frames", "X_WB is not the identity: W is taken as the robot base frame "
                                "and X_WB is not used by the reach check"))


def _size(demos, piper, n_gpg: int | None, findings: list[Finding]) -> None:
    P = np.asarray(demos.object_points_O, float)
    c = P - P.mean(0)
    axes = np.linalg.svd(c, full_matrices=False)[2]
    w = np.sort(np.ptp(c @ axes.T, axis=0))
    lo, hi = demos.metadata.object_width_limits
    opening = float(piper.max_opening)
    msg = (f"object extents {w[0] * 100:.1f} x {w[1] * 100:.1f} x {w[2] * 100:.1f} cm (principal axes); the gripper "
           f"opens {opening * 100:.1f} cm, the task allows widths {lo * 100:.1f}-{hi * 100:.1f} cm")
    if w[0] > opening:
        msg += "; the whole object is wider than the opening in every direction: only a thinner part can be held"
    if n_gpg is not None:
        msg += f"; GPG found {n_gpg} antipodal grasps within the opening"
    level = "error" if (n_gpg == 0 and w[0] > opening) else "warning" if w[0] > opening else "info"
    if level == "error":
        msg += " and none fits: the gripper cannot hold this object"
    findings.append(Finding(level, "size", msg))


#: an object point this near a scene point touches it (m): the benchmark scene clouds have ~3 mm
#: point spacing, and the verification tests the object against a 1 cm heightmap of the cloud
CONTACT_DIST_M = 0.01
MOVING_M = 0.002         # the object moves when its points move more than this between frames (m)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[(first, last)] index of every run of True in ``mask``."""
    out, k, n = [], 0, len(mask)
    while k < n:
        if mask[k]:
            j = k
            while j + 1 < n and mask[j + 1]:
                j += 1
            out.append((k, j))
            k = j + 1
        else:
            k += 1
    return out


def detect_scene_contacts(demos, dist_m: float = CONTACT_DIST_M, moving_m: float = MOVING_M,
                          max_points: int = 400, rest_frames: int = 3) -> list[dict]:
    """Contacts of the carried object with the scene cloud, from the demonstrations alone.

    Per demonstration and frame: the smallest distance of the object's points (moved by X_WO)
    to the scene cloud. A frame touches when it is under ``dist_m``; the run of touching frames
    from frame 0 is the rest before lift-off and is skipped. A later run touching while the
    object moves (its points move more than ``moving_m`` over the run) is a ``contact``; one
    that lasts to the last frame, the object moving less than ``moving_m`` over its last
    ``rest_frames`` frames, is a ``put_down``. Returns ``[{"demo", "kind", "start", "end",
    "min_dist_m"}]`` in phase.
    """
    from scipy.spatial import cKDTree

    P = np.asarray(demos.object_points_O, float)
    P = P[:: max(1, len(P) // max_points)]
    tree = cKDTree(np.asarray(demos.scene_points_W, float))
    out = []
    for k, d in enumerate(demos):
        X = np.asarray(d.X_WO, float)
        Q = np.einsum("tij,nj->tni", X[:, :3, :3], P) + X[:, None, :3, 3]               # (T, N, 3)
        dist = tree.query(Q.reshape(-1, 3), distance_upper_bound=4 * dist_m)[0].reshape(len(X), -1).min(1)
        for a, b in _runs(dist < dist_m):
            if a == 0:
                continue
            moved = float(np.abs(Q[min(b + 1, len(X) - 1)] - Q[max(a - 1, 0)]).max()) if len(X) > 1 else 0.0
            # a put-down: touching to the last frame with the object at rest over its last frames
            rest = float(np.abs(Q[-1] - Q[max(b - rest_frames, a)]).max())
            put_down = b == len(X) - 1 and rest < moving_m
            if not put_down and moved < moving_m:
                continue
            out.append({"demo": k, "kind": "put_down" if put_down else "contact", "start": float(d.phase[a]),
                        "end": float(d.phase[b]), "min_dist_m": float(dist[a:b + 1].min())})
    return out


def _contacts(demos, findings: list[Finding]) -> list[dict]:
    """Findings on the detected put-downs and contacts against the declared ``extra.contact_phases``."""
    from jfto_drake.data.phases import contact_phases

    found = detect_scene_contacts(demos)
    try:
        declared = contact_phases(demos)
    except ValueError as exc:
        findings.append(Finding("error", "contacts", str(exc)))
        declared = []
    D = len(demos)
    for kind, what in (("put_down", "put down on the scene at the end"), ("contact", "touching the scene while it moves")):
        rows = [c for c in found if c["kind"] == kind]
        if not rows:
            continue
        lo, hi = min(c["start"] for c in rows), max(c["end"] for c in rows)
        covered = [c for c in rows if any(w["start"] - 0.02 <= c["start"] and c["end"] <= w["end"] + 0.02
                                          for w in declared)]
        msg = (f"the object is {what} in {len({c['demo'] for c in rows})} of {D} demonstrations (object points "
               f"within {CONTACT_DIST_M * 1000:.0f} mm of the scene cloud) at phases {lo:.2f}-{hi:.2f}")
        if len(covered) == len(rows):
            findings.append(Finding("info", "contacts", msg + "; declared in extra.contact_phases"))
        else:
            findings.append(Finding("warning", "contacts", msg + f"; {len(rows) - len(covered)} of them not declared "
                                    "in extra.contact_phases: declare them ({\"fixture\": NAME, \"start\": PHASE, "
                                    "\"end\": PHASE}) so the planner plans that contact instead of keeping the object "
                                    "clear of the scene"))
    if not found:
        findings.append(Finding("info", "contacts", "no put-down or contact with the scene detected after lift-off "
                                f"(object points never within {CONTACT_DIST_M * 1000:.0f} mm of the scene cloud)"))
    return found


# ---------------------------------------------------------------- reach and follow
def _grasps(demos, piper, use_gpg: bool, cache_dir, seed: int) -> tuple[np.ndarray, list[str], int | None]:
    from jfto_drake.task_models import (X_FLIP_Z, _gpg_grasps_cached, grasp_gripper, human_grasps_gripper_O,
                                            object_normals_O)

    X_h = human_grasps_gripper_O(demos)
    X, src = [X_h], ["human"] * len(X_h)
    n_gpg = None
    if use_gpg:
        P_O, N_O = object_normals_O(demos)
        X_g = _gpg_grasps_cached(P_O, N_O, grasp_gripper(piper), seed, cache_dir)
        n_gpg = len(X_g)
        if len(X_g):
            from jfto_drake.planning.starts import rank_grasps_near_human

            order = rank_grasps_near_human(X_g, X_h)
            near = list(order[:6])
            rest = [i for i in order[6:]]
            rng = np.random.default_rng(seed)
            spread = list(rng.choice(rest, size=min(6, len(rest)), replace=False)) if rest else []
            for i in near + spread:
                X += [X_g[int(i)][None], (X_g[int(i)] @ X_FLIP_Z)[None]]
                src += ["gpg", "gpg"]
    X = np.concatenate([x.reshape(-1, 4, 4) for x in X]) if src else np.zeros((0, 4, 4))
    return X, src, n_gpg


def _carry_opening(demos, piper) -> float:
    """The fingers' opening for the collision test (m): the object's thinnest principal extent plus
    5 mm, capped at the gripper's opening (from the object's points alone)."""
    P = np.asarray(demos.object_points_O, float)
    c = P - P.mean(0)
    w = float(np.ptp(c @ np.linalg.svd(c, full_matrices=False)[2].T, axis=0).min())
    return float(min(piper.max_opening, w + 0.005))


def _clearance(fk, tree, radii_mask, radii, q: np.ndarray, opening: float) -> np.ndarray:
    """(N,) smallest sphere clearance (m) from the scene cloud for joint angles q (N, 6), capped at
    ``cap`` m: the kd-tree search stops at radius + cap (an unbounded nearest-point search above a
    dense table cloud took 25 s for 5000 poses, the bounded one a fraction of a second)."""
    import torch

    cap = 0.05
    with torch.no_grad():
        C = fk.sphere_centers_W(torch.as_tensor(q), opening).numpy()[:, radii_mask]   # (N, S, 3)
    d = tree.query(C.reshape(-1, 3), distance_upper_bound=float(radii.max()) + cap)[0]
    d = np.minimum(d.reshape(C.shape[:2]) - radii[None], cap)
    return d.min(1)


def check_task(task, cheap: bool = False, n_phases: int = 17, use_gpg: bool = True, cache_dir=None, seed: int = 0,
               piper=None, collision_tol_m: float = 0.01, grasps_per_demo: int = 24) -> CheckReport:
    """Check a demonstration set (a DemoSet, a directory or a benchmark name); see the module docstring.

    ``cheap=True`` keeps the geometric part (units, frames, size, the reach sphere, contacts):
    about a second; its only errors are certain ones (a phase whose object lies beyond the
    arm's reach in every demonstration), so ``jfto plan`` can stop on them. The full check adds
    the IK of human and GPG grasps along every demonstration (a few seconds more), where a
    phase no grasp tried reaches in any demonstration is an error too. ``collision_tol_m``: a
    sphere of the robot's (bloated) collision model may reach this far into the scene cloud
    before the pose counts as a collision. ``grasps_per_demo``: grasps followed along each
    demonstration. ``cache_dir``: where GPG's grasps are kept (default the model cache's
    ``check/``; False: not kept).
    """
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.robot import Piper, PiperTorchFK

    t0 = time.perf_counter()
    if isinstance(task, DemoSet):
        demos, name = task, task.metadata.name
    else:
        from jfto_drake.cli._common import load_task

        d, demos = load_task(task)
        name = Path(d).name
    piper = piper or Piper()
    fk = PiperTorchFK(piper)
    X = np.asarray(demos.resample(n_phases), float)                 # (D, n, 4, 4)
    phases = np.asarray(demos.phase_grid(n_phases), float)
    findings: list[Finding] = []
    timing = {"setup_s": time.perf_counter() - t0}
    _units_and_frames(demos, X, findings)
    shoulder, R = arm_reach(piper, fk)

    # the reach sphere: the object's nearest point farther than the reach (plus the most a grasp
    # frame lies outside the object) -> no grasp on the object can be reached there
    P = np.asarray(demos.object_points_O, float)
    P = P[:: max(1, len(P) // 2000)]
    Pw = np.einsum("dnij,pj->dnpi", X[..., :3, :3], P) + X[..., None, :3, 3]     # (D, n, N, 3)
    near = np.linalg.norm(Pw - shoulder, axis=-1).min(-1)                          # (D, n)
    status = np.where(near > R + GRASP_OUTSIDE_M, REACH, OK).astype(np.int64)
    follow = np.where((status == OK).all(1), 1.0, np.nan)
    n_grasps: dict = {}
    cache = None
    if cache_dir is not False:
        from jfto_drake.task_models import default_cache_dir

        import hashlib

        # GPG's cache file is keyed by the grasp code and seed only: one folder per object cloud
        h = hashlib.sha256(np.ascontiguousarray(demos.object_points_O, dtype=np.float64).tobytes()).hexdigest()[:12]
        cache = (Path(cache_dir) if cache_dir is not None else default_cache_dir() / "check") / f"object_{h}"
    if not cheap:
        t1 = time.perf_counter()
        X_OG, src, n_gpg = _grasps(demos, piper, use_gpg, cache, seed)
        timing["grasps_s"] = time.perf_counter() - t1
        n_grasps = {"human": src.count("human"), "gpg": src.count("gpg"), "gpg_found": n_gpg}
        _size(demos, piper, n_gpg, findings)
        if len(X_OG) == 0:
            findings.append(Finding("error", "reach", "no grasp to try: the task has no human grasps (X_WH or hand "
                                    "keypoints) and GPG found none on the object"))
        else:
            t1 = time.perf_counter()
            status, follow = _ik_status(piper, fk, demos, X, X_OG, shoulder, R, status, collision_tol_m,
                                        grasps_per_demo, seed)
            timing["ik_s"] = time.perf_counter() - t1
    else:
        _size(demos, piper, None, findings)
    _reach_findings(demos, phases, status, follow, R, near, findings, not cheap)
    t1 = time.perf_counter()
    contacts = _contacts(demos, findings)
    timing["contacts_s"] = time.perf_counter() - t1
    timing["total_s"] = time.perf_counter() - t0
    return CheckReport(name, findings, phases, status, np.nan_to_num(follow, nan=-1.0), R, shoulder, n_grasps,
                       timing, X, contacts, cheap)


def _ik_status(piper, fk, demos, X, X_OG, shoulder, R, status, tol, per_demo, seed):
    """Per (demonstration, phase) status from batched IK; per demonstration the best share of phases one
    grasp follows. Follow pass: each (demo, grasp) pair solved at phase 0 from q_home and a random seed,
    then warm-started along the phases. Diagnosis pass, at the (demo, phase) the follow pass missed:
    independent solves from fresh seeds, with and without the orientation, for the grasps nearest the
    shoulder."""
    from scipy.spatial import cKDTree

    from jfto_drake.planning.starts import batched_ik

    D, n = X.shape[:2]
    K = len(X_OG)
    lo, hi, home = piper.q_lower, piper.q_upper, piper.q_home
    rng = np.random.default_rng(seed)
    # grasps per demonstration: the human ones and GPG ones cycled, nearest the shoulder at phase 0 first
    G0 = np.einsum("dij,kjl->dkil", X[:, 0], X_OG)[..., :3, 3]                  # (D, K, 3)
    order = np.argsort(np.linalg.norm(G0 - shoulder, axis=-1), axis=1)[:, :per_demo]
    k_of = order.reshape(-1)
    d_of = np.repeat(np.arange(D), order.shape[1])
    Pn = len(k_of)
    T = X[d_of] @ X_OG[k_of][:, None]                                            # (Pn, n, 4, 4)
    seeds = np.concatenate([np.tile(home, (Pn, 1)), rng.uniform(lo, hi, (Pn, 6))])
    q0, p0, r0 = batched_ik(fk, np.concatenate([T[:, 0], T[:, 0]]), seeds, lo, hi, iters=30)
    e = (p0 / POS_TOL + r0 / ROT_TOL).reshape(2, Pn)
    b = np.argmin(e, 0)
    q = np.zeros((Pn, n, 6))
    reached = np.zeros((Pn, n), bool)
    q[:, 0] = q0.reshape(2, Pn, 6)[b, np.arange(Pn)]
    reached[:, 0] = (p0.reshape(2, Pn)[b, np.arange(Pn)] <= POS_TOL) & (r0.reshape(2, Pn)[b, np.arange(Pn)] <= ROT_TOL)
    for t in range(1, n):
        qt, pt, rt = batched_ik(fk, T[:, t], q[:, t - 1], lo, hi, iters=10)
        q[:, t], reached[:, t] = qt, (pt <= POS_TOL) & (rt <= ROT_TOL)
    # collisions of the reached poses with the scene (the base is bolted to the table: not checked)
    ss = piper.sphere_set
    mask = np.array([ln not in ("base_link", "link1") for ln in ss.link_names])
    tree = cKDTree(np.asarray(demos.scene_points_W, float))
    opening = _carry_opening(demos, piper)
    clr = _clearance(fk, tree, mask, ss.radii[mask], q.reshape(-1, 6), opening).reshape(Pn, n)
    clear = clr >= -tol
    good = reached & clear
    follow = np.zeros(D)
    for k in range(D):
        rows = d_of == k
        # continuous following: the share of phases up to the first miss, best grasp
        run = np.cumprod(good[rows], axis=1).sum(1) / n
        follow[k] = run.max() if rows.any() else 0.0
    st = status.copy()
    any_good = np.zeros((D, n), bool)
    any_reached = np.zeros((D, n), bool)
    np.logical_or.at(any_good, (d_of[:, None].repeat(n, 1), np.tile(np.arange(n), (Pn, 1))), good)
    np.logical_or.at(any_reached, (d_of[:, None].repeat(n, 1), np.tile(np.arange(n), (Pn, 1))), reached)
    # diagnosis of the misses (not already out of the reach sphere)
    miss = np.argwhere((~any_good) & (st == OK))
    if len(miss):
        Gt = np.einsum("mij,kjl->mkil", X[miss[:, 0], miss[:, 1]], X_OG)              # (M, K, 4, 4)
        dist = np.linalg.norm(Gt[..., :3, 3] - shoulder, axis=-1)
        kk = np.argsort(dist, axis=1)[:, :6]                                          # (M, 6) nearest grasps
        M, J = kk.shape
        tg = Gt[np.arange(M)[:, None], kk].reshape(-1, 4, 4)
        ns = 3
        sd = np.concatenate([np.tile(home, (M * J, 1))] + [rng.uniform(lo, hi, (M * J, 6)) for _ in range(ns - 1)])
        tg3 = np.tile(tg, (ns, 1, 1))
        qa, pa, ra = batched_ik(fk, tg3, sd, lo, hi, iters=40)
        qp, pp, _ = batched_ik(fk, tg3, sd, lo, hi, iters=40, rot_weight=1e-3)
        full_ok = ((pa <= POS_TOL) & (ra <= ROT_TOL)).reshape(ns, M, J)
        ca = _clearance(fk, tree, mask, ss.radii[mask], qa, opening).reshape(ns, M, J) >= -tol
        pos_ok = (pp <= POS_TOL).reshape(ns, M, J)
        for m, (k, t) in enumerate(miss):
            if (full_ok[:, m] & ca[:, m]).any():
                continue                                  # reachable alone: a following miss, not a blocked phase
            if full_ok[:, m].any() or any_reached[k, t]:
                st[k, t] = COLLISION
            elif pos_ok[:, m].any():
                st[k, t] = WRIST
            else:
                st[k, t] = REACH
    return st, follow


def _reach_findings(demos, phases, status, follow, R, near, findings, ik: bool) -> None:
    D, n = status.shape
    names = [d.name for d in demos]
    all_bad = (status != OK).all(0)
    if all_bad.any():
        why = []
        for c in (REACH, WRIST, COLLISION):
            m = all_bad & (status == c).any(0)
            if m.any():
                why.append(f"{STATUS_NAMES[c]} at phases {_ranges(phases, m)} ({STATUS_MEANING[c]})")
        extra = ""
        if (status == REACH).all():
            extra = (f"; the object stays {near.min():.2f}-{near.max():.2f} m from the shoulder, the arm reaches "
                     f"{R:.3f} m: out of reach")
        findings.append(Finding("error", "reach", f"no demonstration can be followed by any grasp at "
                                f"{int(all_bad.sum())} of {n} phases: " + "; ".join(why) + extra))
    groups: dict[str, list[int]] = {}    # demonstrations failing the same way share one line
    for k in range(D):
        if (status[k] != OK).any():
            parts = [f"{STATUS_NAMES[c]} at {_ranges(phases, status[k] == c)}" for c in (REACH, WRIST, COLLISION)
                     if (status[k] == c).any()]
            groups.setdefault("; ".join(parts), []).append(k)
    for why, ks in groups.items():
        who = (f"demonstration {ks[0]} ({names[ks[0]]!r})" if len(ks) == 1 else
               f"demonstrations {', '.join(str(k) for k in ks)}" if len(ks) < D else f"all {D} demonstrations")
        findings.append(Finding("warning", "reach", f"{who} fail{'s' if len(ks) == 1 else ''} at phases: {why}"))
    if ik:
        good = np.flatnonzero(follow >= 1.0)
        msg = (f"{len(good)} of {D} demonstrations are followed start to end by one grasp" +
               (f" ({', '.join(str(i) for i in good[:10])}{'...' if len(good) > 10 else ''})" if len(good) else ""))
        worst = [f"{k}: {100 * follow[k]:.0f}%" for k in range(D) if follow[k] < 1.0][:10]
        if worst:
            msg += "; the others up to their first miss: " + ", ".join(worst)
        findings.append(Finding("info" if len(good) else "warning", "follow", msg))
    else:
        findings.append(Finding("info", "reach", f"the object stays within the arm's reach sphere ({R:.3f} m from the "
                                "shoulder)" if not (status == REACH).any() else
                                f"reach sphere only ({R:.3f} m from the shoulder); orientations not checked"))


# ---------------------------------------------------------------- figure
def write_check_figure(chk: CheckReport, demos, out_png) -> Path:
    """Top and side views of the scene, the reach sphere and the object paths (red where no grasp
    reaches), and the per-phase status of each demonstration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    S = np.asarray(demos.scene_points_W, float)
    if len(S) > 5000:
        S = S[np.random.default_rng(0).choice(len(S), 5000, replace=False)]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    sh, R = chk.shoulder_W, chk.reach_m
    colors = {OK: "tab:green", REACH: "tab:red", WRIST: "tab:orange", COLLISION: "tab:purple"}
    for a, (i, j, lab) in zip(ax[:2], ((0, 1, ("x_W (m)", "y_W (m)")), (0, 2, ("x_W (m)", "z_W (m)")))):
        a.scatter(S[:, i], S[:, j], s=0.5, c="0.75", rasterized=True)
        a.add_patch(plt.Circle((sh[i], sh[j]), R, fill=False, ls="--", color="k"))
        a.plot([0], [0], "ks", ms=7)
        for k in range(chk.status.shape[0]):
            p = chk.X_WO[k, :, :3, 3]
            a.plot(p[:, i], p[:, j], "-", c="0.4", lw=0.7)
            for c, col in colors.items():
                m = chk.status[k] == c
                if m.any():
                    a.scatter(p[m, i], p[m, j], s=10, c=col, zorder=3)
        a.set_xlabel(lab[0]); a.set_ylabel(lab[1]); a.set_aspect("equal")
    ax[0].set_title("top view: arm's reach (dashed, at shoulder height), base (square)", fontsize=9)
    ax[1].set_title("side view")
    cmap = ListedColormap([colors[c] for c in (OK, REACH, WRIST, COLLISION)])
    ax[2].imshow(chk.status, aspect="auto", cmap=cmap, vmin=-0.5, vmax=3.5, interpolation="nearest",
                 extent=(chk.phases[0], chk.phases[-1], chk.status.shape[0] - 0.5, -0.5))
    for c in chk.contacts:   # detected contacts (thin) and put-downs (thick) over each demonstration's row
        ax[2].plot([c["start"], c["end"]], [c["demo"] - 0.3] * 2, "-", c="k", lw=3 if c["kind"] == "put_down" else 1.5)
    ax[2].set_xlabel("phase (black bars: object touching the scene; thick: put-down)")
    ax[2].set_ylabel("demonstration")
    ax[2].set_title("per phase: green ok, red reach, orange wrist,\npurple collision" +
                    (" (reach sphere only: no IK)" if chk.cheap else ""), fontsize=9)
    fig.suptitle(f"{chk.task}: {'can be planned' if chk.plannable else 'cannot be planned'}")
    fig.tight_layout()
    fig.savefig(out_png, dpi=80)
    plt.close(fig)
    return out_png
