"""Reachability of the benchmark demonstrations by the Piper (IK along a demonstration).

``follow_demo(piper, X_WO, X_OG)`` solves IK for the gripper pose X_WG(t) = X_WO(t) X_OG
at every frame, warm-started from the previous frame's solution (so the joint path is
continuous), and reports the first frame that fails (IK within tolerance, joint
limits, a joint jump), and the smallest distance to a joint limit along the way.
With ``scene_points_W`` given, a frame also fails when a gripper sphere (palm link6,
fingers link7/link8, the Piper's bloated collision spheres, fingers at the human's
opening) comes closer than ``min_clearance_m`` to the scene cloud (the arm's other links
and the carried object are the planner's verification's job).

``candidate_grasps_O(object)`` lists robot grasps X_OG on each object's graspable part
(gripper convention: z approach, y closing), used to show that every task has at least
one demonstration the Piper can follow with some grasp.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jfto_drake.data.mesh import rot


def _frame(p, y, z) -> np.ndarray:
    z = np.asarray(z, float) / np.linalg.norm(z)
    y = np.asarray(y, float) - np.dot(y, z) * z
    y /= np.linalg.norm(y)
    X = np.eye(4)
    X[:3, :3] = np.stack([np.cross(y, z), y, z], axis=1)
    X[:3, 3] = p
    return X


def _axis_family(center, u, offsets, angles, ref, tilts=np.deg2rad([0.0, 35.0, -35.0])) -> list[np.ndarray]:
    """Grasps across a part long along ``u``: approach at each angle around u (tilted toward +-u by
    ``tilts``), closing = u x z (across the part)."""
    u = np.asarray(u, float) / np.linalg.norm(u)
    e1 = np.asarray(ref, float) - np.dot(ref, u) * u
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    out = []
    for s in offsets:
        for t in tilts:
            for a in angles:
                z = np.cos(t) * (np.cos(a) * e1 + np.sin(a) * e2) + np.sin(t) * u
                out.append(_frame(np.asarray(center, float) + s * u, np.cross(u, z), z))
    return out


def _pinch_family(center, closing, angles, ref) -> list[np.ndarray]:
    """Grasps closing along ``closing``: approach perpendicular to it at each angle from ``ref``."""
    c = np.asarray(closing, float) / np.linalg.norm(closing)
    e1 = np.asarray(ref, float) - np.dot(ref, c) * c
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c, e1)
    return [_frame(center, c, np.cos(a) * e1 + np.sin(a) * e2) for a in angles]


A8 = np.deg2rad(np.arange(0, 360, 45))
A16 = np.deg2rad(np.arange(0, 360, 22.5))


def candidate_grasps_O(obj: str) -> np.ndarray:
    """(K, 4, 4) robot grasp candidates X_OG on object ``obj`` (see module docstring)."""
    down = [0, 0, -1.0]
    if obj == "hammer":
        g = _axis_family([0, 0, 0], [1, 0, 0], [0.08, 0.04, 0.0, -0.05, -0.10], A8, down)
    elif obj == "cup":
        g = _axis_family([0, 0, 0.05], [0, 0, 1], [0.0, 0.02], A8, [1, 0, 0])
    elif obj == "saw":
        g = _axis_family([0, 0, 0], [1, 0, 0], [0.02, -0.02], A8, down)
    elif obj == "bowl":
        g = []
        for phi in A8:
            r = np.array([np.cos(phi), np.sin(phi), 0.0])
            g += _pinch_family(0.072 * r + [0, 0, 0.055], r, np.deg2rad([-30, 0, 30]), down)
    elif obj == "toy_drill":
        Rg = rot("y", -0.25)
        g = _axis_family(Rg @ [0, 0, -0.05], Rg @ [0, 0, 1.0], [0.0], A8, [1, 0, 0])
        g += _pinch_family([0.02, 0, 0.04], [0, 1.0, 0], A16, down)
    elif obj == "soldering_iron":
        g = _axis_family([0, 0, 0], [1, 0, 0], [0.03, 0.0, -0.03], A8, down)
    elif obj == "measuring_tape":
        g = _pinch_family([0, 0, 0], [0, 1.0, 0], A16, down)
    else:
        raise KeyError(f"no grasp candidates for object {obj!r}")
    return np.asarray(g)


GRIPPER_LINKS = ("link6", "link7", "link8")


class SceneClearance:
    """Clearance (m) of the Piper's gripper spheres from a scene cloud P_W (M, 3):
    min over spheres of (distance from the centre to the nearest point - radius)."""

    def __init__(self, piper, scene_points_W: np.ndarray, links=GRIPPER_LINKS):
        from scipy.spatial import cKDTree

        self.piper = piper
        self.tree = cKDTree(np.asarray(scene_points_W, float))
        ss = piper.sphere_set
        self.mask = np.array([n in links for n in ss.link_names])
        self.links = np.array(ss.link_names)[self.mask]
        self.radii = ss.radii[self.mask]

    def __call__(self, q: np.ndarray, opening: float = 0.0) -> tuple[float, str]:
        """(clearance m, link of the closest sphere) at arm angles q (6,), gripper ``opening`` m."""
        c = self.piper.sphere_set.centers_W(self.piper.link_poses(q, opening))[self.mask]
        d = self.tree.query(c)[0] - self.radii
        k = int(np.argmin(d))
        return float(d[k]), str(self.links[k])


@dataclass
class FollowResult:
    ok: bool
    frames_ok: int               # frames followed before the first failure (T if ok)
    first_fail: int | None       # index of the first failing frame
    reason: str
    min_limit_margin_rad: float  # over the followed frames
    q: np.ndarray                # (frames_ok, 6)


def follow_demo(piper, X_WO: np.ndarray, X_OG: np.ndarray, margin_rad: float = 0.05, pos_tol: float = 2e-3,
                rot_tol: float = 0.02, max_step_rad: float = 0.6, stride: int = 1, q_init=None,
                clearance: SceneClearance | None = None, opening: float = 0.0,
                min_clearance_m: float = 0.0, first_restarts: int = 8) -> FollowResult:
    """IK along X_WO (T, 4, 4) with the gripper at X_WO[t] @ X_OG; frames every ``stride``.

    A frame fails when IK misses the tolerance, when the solution is closer than
    ``margin_rad`` to a joint limit, when a joint moves more than ``max_step_rad``
    from the previous followed frame (a discontinuity a real arm cannot execute), or,
    with ``clearance`` given, when the gripper is closer than ``min_clearance_m`` to the scene.
    """
    idx = list(range(0, len(X_WO), stride))
    if idx[-1] != len(X_WO) - 1:
        idx.append(len(X_WO) - 1)
    qs, q_prev = [], q_init
    min_margin = np.inf
    for n, k in enumerate(idx):
        X_WG = X_WO[k] @ X_OG
        q, ok = piper.ik(X_WG, q_init=q_prev, pos_tol=pos_tol, rot_tol=rot_tol, restarts=first_restarts if n == 0 else 2)
        why = ""
        if not ok:
            why = "no IK solution within tolerance and joint limits"
        else:
            m = float(np.min(np.minimum(q - piper.q_lower, piper.q_upper - q)))
            if m < margin_rad:
                why = f"joint-limit margin {m:.3f} rad < {margin_rad}"
            elif q_prev is not None and n > 0 and np.max(np.abs(q - q_prev)) > max_step_rad:
                why = f"joint jump {np.max(np.abs(q - q_prev)):.2f} rad between frames"
            elif clearance is not None:
                c, link = clearance(q, opening)
                if c < min_clearance_m:
                    why = f"gripper collision: {link} {1e3 * c:.1f} mm from the scene"
        if why:
            return FollowResult(False, k, k, why, min_margin if qs else np.nan, np.asarray(qs).reshape(-1, 6))
        min_margin = min(min_margin, m)
        qs.append(q)
        q_prev = q
    return FollowResult(True, len(X_WO), None, "", float(min_margin), np.asarray(qs))


def human_opening(demo, max_opening: float = 0.076) -> float:
    """The human's pinch opening (m) from the thumb and index tips (keypoints 4, 8), clipped to
    the gripper's range; 0 without keypoints."""
    K = demo.hand_keypoints_W
    return 0.0 if K is None else float(np.clip(np.linalg.norm(K[8] - K[4]), 0.0, max_opening))


def task_reachability(demos, piper, stride: int = 2, demo_indices=None, collision: bool = True) -> dict:
    """Reachability report of a benchmark DemoSet: per demonstration, whether the Piper follows it
    with the task's reference grasp (``metadata.extra['reference_grasps_O']``) and with the human
    grasp (X_OH = the pinch mapped to G; with ``collision``, the gripper, fingers at the human's
    opening, must also stay clear of the scene cloud); for failures, the first failing frame,
    its phase and the reason."""
    refs = demos.metadata.extra.get("reference_grasps_O")
    X_OH = demos.human_grasps_O()
    clr = SceneClearance(piper, demos.scene_points_W) if collision else None
    rows = []
    for i in (range(len(demos)) if demo_indices is None else demo_indices):
        d = demos[i]
        row = {"demo": d.name, "frames": d.n_frames}
        for key, X_OG in (("reference", None if refs is None else np.asarray(refs[i])),
                          ("human", None if d.X_WH is None else np.linalg.inv(d.X_WO[0]) @ d.X_WH)):
            if X_OG is None:
                continue
            kw = dict(clearance=clr, opening=human_opening(d, piper.max_opening)) if key == "human" else {}
            r = follow_demo(piper, d.X_WO, X_OG, stride=stride, **kw)
            row[key] = {"ok": r.ok, "first_fail_frame": r.first_fail,
                        "first_fail_phase": None if r.first_fail is None else round(float(d.phase[r.first_fail]), 3),
                        "reason": r.reason, "min_limit_margin_rad": round(float(r.min_limit_margin_rad), 3)}
        rows.append(row)
    return {"task": demos.metadata.name, "demos": rows}


def main(argv=None) -> int:
    """``python -m jfto_drake.data.tasks.reach [TASK ...]``: print the reachability table (markdown)."""
    import re
    import sys

    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import TASK_NAMES, resolve_task
    from jfto_drake.robot.piper import Piper

    names = (argv if argv is not None else sys.argv[1:]) or list(TASK_NAMES)
    piper = Piper()
    sets = []
    for n in names:
        try:
            sets.append((n, DemoSet.load(resolve_task(n))))
        except (FileNotFoundError, KeyError, ValueError) as err:
            print(f"reach: {n}: {err}", file=sys.stderr)
            return 2
    print("| task | reference grasp: demos followed | min joint-limit margin (rad) | human grasps reachable at "
          "frame 0 | human grasps followed to the end | human grasps failing later: phase range | reasons |")
    print("|---|---|---|---|---|---|---|")
    for n, demos in sets:
        rep = task_reachability(demos, piper)
        # a user's set has no reference grasps (a benchmark generator's field): n/a in that column
        ref = [r["reference"] for r in rep["demos"] if "reference" in r]
        hum = [r["human"] for r in rep["demos"] if "human" in r]
        at0 = sum(1 for h in hum if h["first_fail_frame"] != 0)
        later = [h["first_fail_phase"] for h in hum if not h["ok"] and h["first_fail_frame"] != 0]
        why = sorted({re.sub(r" -?[0-9].*$", "", h["reason"].split(" within")[0].split(":")[0]).rstrip()
                      for h in hum if not h["ok"]})
        margin = min((x["min_limit_margin_rad"] for x in ref if x["ok"]), default=float("nan"))
        rng = f"{len(later)}: {min(later):.2f}-{max(later):.2f}" if later else "0"
        refs = f"{sum(x['ok'] for x in ref)}/{len(ref)}" if ref else "n/a (no reference grasps)"
        print(f"| {n} | {refs} | {margin:.3f} | {at0}/{len(hum)} | "
              f"{sum(h['ok'] for h in hum)}/{len(hum)} | {rng} | {'; '.join(why)} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
