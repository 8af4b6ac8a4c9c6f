"""Build a benchmark task's :class:`DemoSet` from its spec, deterministically from a seed.

Per demonstration: the spec's gripper keyframes are solved by IK on the Piper
(warm-started keyframe to keyframe, so one continuous arm configuration branch), the
joint keyframes are joined by monotone (PCHIP) splines -- no overshoot past a keyframe,
so the joint limits hold between keyframes too -- and forward kinematics gives the
gripper path X_WG(t); the object follows the reference grasp, X_WO = X_WG inv(X_OG_ref),
and rests exactly at the spec's stable rest pose until the pick-up. Tracking noise is
added last. Fixtures are placed where the nominal motion of demonstration 0 uses them
(the nail under the hammer's face, the bowl under the cup's rim, the tool rest under the
tool, ...), and recorded as ``scene_anchors`` in the metadata.

Then per demonstration the human grasp is drawn from the spec's family until one is
reachable at rest (``_human_grasp``), its conflict with the later motion is measured
(``reach.follow_demo``: ``extra.grasp_conflicts.measured``), and the phase metadata is
written (``extra.liftoff_phase`` from :func:`jfto_drake.data.phases.liftoff_phase`,
``extra.contact_phases`` from the noise-free motion against the task's contact fixtures).

Every random draw comes from ``numpy.random.default_rng([seed, task_index, stream, i])``,
so a task's content does not depend on which other tasks are generated. IK runs from
fixed initial guesses, so results are reproducible on one platform (the shipped-copy
test compares at 1e-6).
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from jfto_drake.data.clearance import MIN_CLEARANCE_M
from jfto_drake.data.demoset import DemoSet, Demonstration, TaskMetadata
from jfto_drake.data.objects import GRASP_WIDTHS, make_object, object_points
from jfto_drake.data.registry import TASK_NAMES, TASKS
from jfto_drake.data.scenes import INFERENCE_OBSTACLES, make_scene, scene_cloud, stereo_cameras
from jfto_drake.data.tasks.conflicts import GRASP_CONFLICTS
from jfto_drake.data.phases import liftoff_phase
from jfto_drake.data.tasks.hand_model import hand_keypoints_W
from jfto_drake.data.tasks.reach import SceneClearance, follow_demo
from jfto_drake.data.tasks.specs import SPECS, DemoSpec
from jfto_drake.data.tasks.trajectory import add_tracking_noise
from jfto_drake.errors import JftoError

GENERATOR_VERSION = 4
N_DEMOS = 12
N_OBJECT_POINTS = 4000
HOLD_S = 0.3  # the object rests this long before the pick-up (frames at t <= HOLD_S are static)
HUMAN_TRIES = 80  # human grasp candidates tried by IK per demonstration before giving up (a spec bug)
HUMAN_MARGIN_RAD = 0.10  # joint-limit margin a human grasp needs at rest (tests check 0.05: noise headroom)
HUMAN_DRAWS = 2000  # draws from the spec's family (most are dropped by a cheap approach-direction test)
CONFLICT_STRIDE = 2  # frames between IK checks of the human grasp along the motion
CONTACT_DIST_M = MIN_CLEARANCE_M + 0.01  # within this of a contact fixture mesh = in a contact window (+1 cm: the
# scene field is of the 1 cm heightmap solid, up to a cell wider than the mesh)
LIFTOFF_RISE_M = MIN_CLEARANCE_M  # the lift-off window ends when the object has risen this far
# fixtures the demonstrations mean the tool to touch or enter (not the supports it rests on)
CONTACT_FIXTURES: dict[str, tuple[str, ...]] = {
    "hammer": ("nail", "nail_block"), "saw": ("wood_block",), "drill": ("foam_block",),
    "solder": ("iron_holder", "solder_station"), "cup": ("target_bowl",),
    "metertape": ("table",), "metertape_multimodal": ("table",),  # the tape is put down at the end
}


class GenerationError(JftoError):
    """A task spec asks for a gripper pose the Piper cannot reach (a bug in the spec)."""


_PIPER = None


def _piper():
    global _PIPER
    if _PIPER is None:
        from jfto_drake.robot.piper import Piper

        _PIPER = Piper()
    return _PIPER


def _frames(duration: float, rng: np.random.Generator) -> int:
    """Frame count of a recording at a human-chosen rate of 12..18 fps, clipped to [30, 100]."""
    return int(np.clip(round(duration * rng.uniform(12.0, 18.0)), 30, 100))


def joint_path(spec: DemoSpec, n_frames: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """IK at the keyframes, PCHIP in joint space, sampled at ``n_frames`` -> (t (T,), q (T, 6))."""
    piper = _piper()
    X_WG0 = spec.X_WO0 @ spec.X_OG_ref
    q0, ok = piper.ik(X_WG0, pos_tol=5e-4, rot_tol=5e-3, restarts=16)
    if not ok:
        raise GenerationError(f"{name}: the reference grasp at rest is out of the Piper's reach")
    qs, ts, q = [q0, q0], [0.0, HOLD_S], q0
    targets = [(k.duration, k.X_WG() @ spec.X_GG, k) for k in spec.keys]
    if spec.lift_m > 0:
        X_up = X_WG0.copy()
        X_up[2, 3] += spec.lift_m
        targets.insert(0, (0.5, X_up, spec.keys[0]))
    for j, (dur, X_target, k) in enumerate(targets):
        qk, ok = piper.ik(X_target, q_init=q, pos_tol=5e-4, rot_tol=5e-3, restarts=0)
        if not ok or np.max(np.abs(qk - q)) > 2.0:
            qk, ok = piper.ik(X_target, q_init=q, pos_tol=5e-4, rot_tol=5e-3, restarts=16)
        if not ok:
            raise GenerationError(f"{name}: keyframe {j} (p={np.round(k.p, 3).tolist()}, el={k.el:.0f}, "
                                  f"roll={k.roll:.0f}) is out of the Piper's reach")
        qs.append(qk)
        ts.append(ts[-1] + dur)
        q = qk
    t = np.linspace(0.0, ts[-1], n_frames)
    return t, PchipInterpolator(np.asarray(ts), np.asarray(qs), axis=0)(t)


def _anchors(name: str, X_WO: np.ndarray) -> dict:
    """Where the fixtures go, from the nominal motion X_WO (T, 4, 4) of demonstration 0."""
    def pts(p_O):
        return X_WO[:, :3, :3] @ np.asarray(p_O, float) + X_WO[:, :3, 3]

    if name == "hammer":
        face = pts([0.16, 0.0, -0.085])
        k = int(np.argmin(face[:, 2] + 10.0 * (np.arange(len(face)) < 0.6 * len(face))))  # lowest in the strikes
        return {"nail_top_W": face[k].tolist()}
    if name == "cup":
        rim = np.stack([pts([0.035 * np.cos(a), 0.035 * np.sin(a), 0.095]) for a in np.linspace(0, 2 * np.pi, 24, endpoint=False)], 1)
        k = int(np.argmax(-X_WO[:, 2, 2]))  # most tilted frame
        low = rim[k][np.argmin(rim[k][:, 2])]
        return {"pour_W": low.tolist()}
    if name == "saw":
        teeth = pts([0.19, 0.0, -0.055])
        k = int(np.argmin(teeth[:, 2] + 10.0 * (np.arange(len(teeth)) < 0.5 * len(teeth))))
        blade = X_WO[k, :3, 0]
        return {"cut_W": teeth[k].tolist(), "blade_dir_W": blade.tolist()}
    if name == "drill":
        tip = pts([0.215, 0.0, 0.035])
        k = int(np.argmax(tip[:, 0]))
        return {"bit_deepest_W": tip[k].tolist(), "bit_dir_W": X_WO[k, :3, 0].tolist()}
    if name == "solder":
        X = X_WO[-1]
        return {"holder_center_W": (X[:3, :3] @ [0.06, 0, 0] + X[:3, 3]).tolist(), "holder_axis_W": X[:3, 0].tolist()}
    return {}


def generate_task(name: str, seed: int = 0, n_demos: int = N_DEMOS) -> DemoSet:
    """The benchmark task ``name`` as a DemoSet (W = Piper base frame; see ``specs``).

    Raises ``KeyError`` for an unknown task and ``ValueError`` for ``n_demos`` outside 2..16.
    """
    if name not in SPECS:
        raise KeyError(f"unknown task {name!r}; known tasks: {', '.join(TASK_NAMES)}")
    if not 2 <= n_demos <= 16:
        raise ValueError(f"n_demos must be in 2..16, got {n_demos}")
    piper = _piper()
    ti = TASK_NAMES.index(name)
    obj, build = SPECS[name]
    motions, refs, anchors = [], [], {}
    for i in range(n_demos):
        rng = np.random.default_rng([seed, ti, 1, i])
        spec = build(rng, i, n_demos)
        for k in spec.keys:  # people take their own time over each part of the motion
            k.duration *= float(rng.uniform(0.85, 1.15))
        duration = HOLD_S + sum(k.duration for k in spec.keys) + (0.5 if spec.lift_m > 0 else 0.0)
        t, q = joint_path(spec, _frames(duration, rng), f"{name} demo {i}")
        X_WO = piper.X_WG_batch(q) @ np.linalg.inv(spec.X_OG_ref)
        X_WO[t <= HOLD_S + 1e-9] = spec.X_WO0  # at rest exactly where it was put down (not IK-rounded)
        if i == 0:
            anchors = _anchors(name, X_WO)
            if spec.support is not None:
                anchors["support"] = spec.support
        X_WO_obs = add_tracking_noise(X_WO, rng)
        X_WO_obs[0] = X_WO[0]  # the first frame is the grasp anchor: the object at rest, observed longest
        motions.append((spec, t, X_WO, X_WO_obs))
        refs.append(np.round(spec.X_OG_ref, 12).tolist())
    scene = make_scene(name, anchors)
    P_W = scene_cloud(scene, np.random.default_rng([seed, ti, 2]))
    mesh = make_object(obj)
    P_O = object_points(obj, N_OBJECT_POINTS, seed=int(np.random.default_rng([seed, ti, 3]).integers(2**31)))
    clearance = SceneClearance(piper, P_W)
    demos, infos, conflicts = [], [], []
    for i, (spec, t, X_WO, X_WO_obs) in enumerate(motions):
        X_OH, q_h, tries, clr0 = _human_grasp(piper, clearance, spec, X_WO[0], np.random.default_rng([seed, ti, 4, i]),
                                        f"{name} demo {i}")
        X_WH = X_WO[0] @ X_OH
        kp = hand_keypoints_W(X_WH, spec.opening + 0.004)
        demos.append(Demonstration(t, X_WO_obs, X_WH, kp, name=f"{name}_{i:03d}"))
        phase = (t - t[0]) / (t[-1] - t[0])
        r = follow_demo(piper, X_WO_obs, X_OH, stride=CONFLICT_STRIDE, clearance=clearance,
                        opening=min(spec.opening + 0.004, piper.max_opening), q_init=q_h, first_restarts=0)
        conflicts.append({"demo": f"{name}_{i:03d}", "follows": bool(r.ok),
                          "first_fail_phase": None if r.ok else round(float(phase[r.first_fail]), 3),
                          "reason": r.reason})
        infos.append({"name": f"{name}_{i:03d}", "frames": len(t), "duration_s": round(float(t[-1]), 4),
                      "human_grasp_tries": tries, "human_grasp_clearance_m": clr0, **spec.info})
    ds = DemoSet(demos, P_O, P_W, object_mesh=mesh)
    extra = {
        "generator": "jfto_drake.data.tasks", "generator_version": GENERATOR_VERSION, "seed": int(seed),
        "object": obj, "object_grasp_width_m": GRASP_WIDTHS[obj],
        "fixtures": [f.name for f in scene.fixtures], "scene_anchors": anchors,
        "cameras": [c.to_dict() for c in stereo_cameras()],
        "human_grasp_frame": "H uses the gripper convention: origin at the pinch point, +y thumb->index "
                             "(closing), +z wrist->pinch (approach)",
        "reference_grasps_O": refs,
        "reference_grasp_note": "X_OG (per demonstration) with which the Piper follows that demonstration "
                                "within joint limits (the motion was designed around it); not a human grasp",
        "demonstrations": infos,
        "grasp_conflicts": {"design": GRASP_CONFLICTS.get(name, ""), "measured": conflicts,
                            "method": f"IK along every {CONFLICT_STRIDE}nd frame of the observed motion with the "
                                      "human grasp (pinch -> G), warm-started from the frame-0 solution; fails on "
                                      "no IK, joint-limit margin < 0.05 rad, a joint jump > 0.6 rad, or the "
                                      "gripper's spheres touching the scene cloud"},
        "liftoff_phase": round(liftoff_phase(ds, rise_m=LIFTOFF_RISE_M), 6),
        "liftoff_rise_m": LIFTOFF_RISE_M,
        "contact_phases": contact_phases_from_motion(scene, [m[2] for m in motions], [d.phase for d in demos],
                                                     P_O, CONTACT_FIXTURES.get(name, ())),
        "inference_obstacles": INFERENCE_OBSTACLES.get(name, []),
    }
    meta = TaskMetadata(name=name, description=TASKS[ti].description, extra=extra)
    return DemoSet(demos, P_O, P_W, object_mesh=mesh, metadata=meta)


def _human_grasp(piper, clearance, spec: DemoSpec, X_WO0: np.ndarray, rng: np.random.Generator, name: str):
    """The first human grasp X_OH from the spec's family that the Piper reaches at rest: IK within
    joint limits (margin ``HUMAN_MARGIN_RAD``) and the gripper (fingers at the human's opening) >= 3 mm from
    the scene cloud. Returns (X_OH, q at rest, candidates tried, gripper clearance m). When no reachable
    candidate is clear of the scene, the reachable one with the largest clearance (negative) is returned."""
    opening = min(spec.opening + 0.004, piper.max_opening)
    radial = X_WO0[:2, 3] / np.linalg.norm(X_WO0[:2, 3])
    best, tries, why = None, 0, {"no IK": 0, "joint-limit margin": 0, "gripper collision": 0}
    for k in range(HUMAN_DRAWS):
        X_OH = spec.human(rng)
        z_W = X_WO0[:3, :3] @ X_OH[:3, 2]
        if z_W[:2] @ radial < 0.0 or -z_W[2] < np.sin(np.deg2rad(10)):
            continue  # the hand reaches from beyond the object or from below: the Piper cannot
        tries += 1
        if tries > HUMAN_TRIES:
            break
        # the same check as reach.follow_demo at frame 0 (what the tests repeat), plus a 3 mm clearance
        r = follow_demo(piper, X_WO0[None], X_OH, margin_rad=HUMAN_MARGIN_RAD, clearance=clearance, opening=opening,
                        min_clearance_m=-np.inf)
        if not r.ok:
            why["no IK" if r.reason.startswith("no IK") else "joint-limit margin"] += 1
            continue
        q = r.q[0]
        c = clearance(q, opening)[0]
        if c >= 0.003:
            return X_OH, q, tries, round(c, 4)
        why["gripper collision"] += 1
        if best is None or c > best[3]:
            best = (X_OH, q, tries, round(c, 4))
    if best is not None:  # reachable, but the gripper touches the scene (the tilted rests: see README_tasks)
        return best
    raise GenerationError(f"{name}: no human grasp of the spec's family is reachable at rest in {min(tries, HUMAN_TRIES)} "
                          f"IK tries ({why}); widen the spec's human family")


def contact_phases_from_motion(scene, X_WOs, phases, P_O: np.ndarray, fixtures, dist_m: float = CONTACT_DIST_M) -> list:
    """Phase intervals in which the (noise-free) demonstrated object comes within ``dist_m`` of each
    named fixture's mesh, merged over demonstrations (gaps under 0.01 in phase closed):
    ``[{"fixture", "start", "end"}, ...]``."""
    from jfto_drake._open3d import o3d

    out = []
    P = P_O[:: max(1, len(P_O) // 400)]
    for f in scene.fixtures:
        if f.name not in fixtures:
            continue
        rs = o3d.t.geometry.RaycastingScene()
        rs.add_triangles(o3d.core.Tensor(f.mesh[0].astype(np.float32)), o3d.core.Tensor(f.mesh[1].astype(np.uint32)))
        ivals = []
        for X_WO, s in zip(X_WOs, phases):
            Q = np.einsum("tij,nj->tni", X_WO[:, :3, :3], P) + X_WO[:, None, :3, 3]
            d = rs.compute_distance(o3d.core.Tensor(Q.reshape(-1, 3).astype(np.float32))).numpy().reshape(len(s), -1).min(1)
            near = d < dist_m
            k = 0
            while k < len(s):
                if near[k]:
                    j = k
                    if k == 0:  # the rest contact at t = 0 is the lift-off window, not a tool contact
                        while j + 1 < len(s) and near[j + 1]:
                            j += 1
                        k = j + 1
                        continue
                    while j + 1 < len(s) and near[j + 1]:
                        j += 1
                    ivals.append((float(s[max(k - 1, 0)]), float(s[min(j + 1, len(s) - 1)])))
                    k = j + 1
                else:
                    k += 1
        ivals.sort()
        merged = []
        for a, b in ivals:
            if merged and a <= merged[-1][1] + 0.01:  # overlapping or within 1% of the phase
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        out += [{"fixture": f.name, "start": round(a, 4), "end": round(b, 4)} for a, b in merged]
    return out


def generate(out_dir, tasks: list[str] | None = None, seed: int = 0, progress=None) -> list[str]:
    """Write tasks (default: all eight) to ``out_dir/<task>/``; returns the written task names."""
    from pathlib import Path

    names = list(TASK_NAMES if tasks is None else tasks)
    for k, name in enumerate(names):
        generate_task(name, seed).save(Path(out_dir) / name)
        if progress is not None:
            progress(k + 1, len(names), {"task": name})
    return names
