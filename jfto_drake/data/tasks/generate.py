"""Build a benchmark task's :class:`DemoSet` from its spec, deterministically from a seed.

Per demonstration: the spec's keyframes become object poses in task space (``object_keyframes``:
the rest pose, the lift off a tool rest, then ``X_WG_key X_GG inv(X_OG_ref)`` per keyframe), the
human grasp is drawn from the spec's family (``_human_grasp``: the first draw with which a
person's wrist can perform the motion and that the Piper reaches at rest), and a person's
motion through the keyframes is generated with that grasp by
:func:`jfto_drake.data.tasks.human_motion.human_demo`: the hand carries the object, with a
smooth time warp, a path perturbation scaled by each keyframe's freedom, and the reach and
wrist limits of a person standing across the table (``ARM``). The object rests exactly at the
spec's stable rest pose for ``HOLD_S`` before the pick-up. Tracking noise is added last. The
Piper is not used for the motion: whether some robot grasp can follow it is measured
afterwards (``extra.grasp_conflicts.measured`` for the human grasps, ``jfto data check`` for
any grasp). Fixtures are placed where the nominal keyframe path of demonstration 0 uses them
(the nail under the hammer's face, the bowl under the cup's rim, ...), recorded as
``scene_anchors``, and ``extra.liftoff_phase`` and ``extra.contact_phases`` are measured from
the noise-free motion.

Every random draw comes from ``numpy.random.default_rng([seed, task_index, stream, i])``,
so a task's content does not depend on which other tasks are generated. IK (the rest-pose
check of the human grasps) runs from fixed initial guesses, so results are reproducible on
one platform (the shipped-copy test compares at 1e-6).
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from jfto_drake.data.clearance import MIN_CLEARANCE_M
from jfto_drake.data.demoset import DemoSet, Demonstration, TaskMetadata
from jfto_drake.data.objects import GRASP_WIDTHS, make_object, object_points
from jfto_drake.data.registry import TASK_NAMES, TASKS
from jfto_drake.data.scenes import INFERENCE_OBSTACLES, make_scene, scene_cloud, stereo_cameras
from jfto_drake.data.tasks import human_motion as H
from jfto_drake.data.tasks.conflicts import GRASP_CONFLICTS
from jfto_drake.data.phases import liftoff_phase
from jfto_drake.data.tasks.hand_model import hand_keypoints_W
from jfto_drake.data.tasks.reach import SceneClearance, follow_demo
from jfto_drake import geometry as G
from jfto_drake.data.tasks.specs import SPECS, DemoSpec
from jfto_drake.data.tasks.trajectory import add_tracking_noise
from jfto_drake.errors import JftoError

GENERATOR_VERSION = 5
N_DEMOS = 12
N_OBJECT_POINTS = 4000
HOLD_S = 0.3  # the object rests this long before the pick-up (frames at t <= HOLD_S are static)
HUMAN_TRIES = 80  # human grasp candidates tried by IK per demonstration before giving up (a spec bug)
HUMAN_MARGIN_RAD = 0.10  # joint-limit margin a human grasp needs at rest (tests check 0.05: noise headroom)
HUMAN_DRAWS = 2000  # draws from the spec's family (most are dropped by the cheap approach and wrist tests)
LIFT_S = 0.5  # seconds the straight lift off a tool rest takes
# The demonstrator stands across the table, shoulder 0.75 m in front of the robot's base. The hand's
# rotation range is the whole arm's (elbow and shoulder turn the hand too), wider in deviation and
# roll than ``HumanArm``'s wrist-only default, which admits no solder or saw grasp of the families.
ARM = H.HumanArm(wrist_lo=(-0.8, -1.3, -1.8), wrist_hi=(0.8, 1.3, 1.8))
VARIABILITY = H.Variability(time_warp=0.04, duration_std=0.0, path_std_m=0.010, rot_std_rad=0.04)
# (the spec's keyframe durations are already drawn per person: no second duration spread)
CONFLICT_STRIDE = 2  # frames between IK checks of the human grasp along the motion
CONTACT_DIST_M = MIN_CLEARANCE_M + 0.01  # within this of a contact fixture mesh = in a contact window (+1 cm: the
# scene field is of the 1 cm heightmap solid, up to a cell wider than the mesh)
LIFTOFF_RISE_M = MIN_CLEARANCE_M + 0.003  # the lift-off window ends when the object has risen this far (+3 mm:
# the scene cloud's depth noise and the tracking noise, so the window's last frame keeps the clearance too)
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


def object_keyframes(spec: DemoSpec) -> tuple[list[H.Keyframe], float]:
    """The spec's motion as object keyframes in task space and its duration (s) after the rest:
    the rest pose (phase 0), the lift off a tool rest (``spec.lift_m``), then each gripper
    keyframe's object pose ``X_WG_key X_GG inv(X_OG_ref)`` with its freedom."""
    inv_ref = np.linalg.inv(spec.X_OG_ref)
    items = [(0.0, spec.X_WO0, 0.0)]
    if spec.lift_m > 0:
        X_up = spec.X_WO0.copy()
        X_up[2, 3] += spec.lift_m
        items.append((LIFT_S, X_up, 0.1))
    items += [(k.duration, k.X_WG() @ spec.X_GG @ inv_ref, k.free) for k in spec.keys]
    t = np.cumsum([d for d, _, _ in items])
    return [H.Keyframe(float(tk / t[-1]), X[:3, 3].copy(), X[:3, :3].copy(), float(f))
            for tk, (_, X, f) in zip(t, items)], float(t[-1])


def nominal_path(keyframes: list[H.Keyframe], n: int = 200) -> np.ndarray:
    """(n, 4, 4) the object through ``keyframes`` without a person's variability: cubic splines of
    the position and of the rotation's log about the first keyframe (clamped at the ends). Used to
    place the fixtures, which sit at keyframes every demonstration passes through."""
    s_k = np.array([k.s for k in keyframes])
    R0 = keyframes[0].R_W
    w_k = G.so3_log(np.einsum("ji,tjk->tik", R0, np.array([k.R_W for k in keyframes])))
    clamp = ((1, np.zeros(3)), (1, np.zeros(3)))
    s = np.linspace(0.0, 1.0, n)
    p = CubicSpline(s_k, np.array([k.p_W for k in keyframes]), bc_type=clamp)(s)
    w = CubicSpline(s_k, w_k, bc_type=clamp)(s)
    return G.make_pose(R0 @ G.so3_exp(w), p)


def person_motion(spec: DemoSpec, keyframes, duration: float, X_OH: np.ndarray, R_n: np.ndarray,
                  P_O: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, dict]:
    """One person's noise-free motion: (t (T,), X_WO (T, 4, 4), frames the arm's limits moved).
    The object rests at ``spec.X_WO0`` for ``HOLD_S``, then ``human_demo`` carries it through
    ``keyframes`` in ``duration`` s, recorded at the rate ``_frames`` draws."""
    n = _frames(HOLD_S + duration, rng)
    dt = (HOLD_S + duration) / (n - 1)
    n_hold = int(round(HOLD_S / dt))
    d = H.human_demo(keyframes, X_OH, ARM, rng, (n - 1 - n_hold) * dt, VARIABILITY, object_points_O=P_O,
                     floor_z=0.0, R_WH_neutral=R_n, tracking_noise=False, fps=1.0 / dt)
    t = np.concatenate([dt * np.arange(n_hold), n_hold * dt + d.t])
    # at rest exactly where it was put down, up to and including the motion's first frame
    X_WO = np.concatenate([np.repeat(spec.X_WO0[None], n_hold + 1, 0), d.X_WO[1:]])
    return t, X_WO, d.clipped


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
    drawn, refs = [], []
    for i in range(n_demos):
        rng = np.random.default_rng([seed, ti, 1, i])
        spec = build(rng, i, n_demos)
        for k in spec.keys:  # people take their own time over each part of the motion
            k.duration *= float(rng.uniform(0.85, 1.15))
        kf, duration = object_keyframes(spec)
        drawn.append((spec, kf, duration, rng))
        refs.append(np.round(spec.X_OG_ref, 12).tolist())
    anchors = _anchors(name, nominal_path(drawn[0][1]))
    if drawn[0][0].support is not None:
        anchors["support"] = drawn[0][0].support
    scene = make_scene(name, anchors)
    P_W = scene_cloud(scene, np.random.default_rng([seed, ti, 2]))
    mesh = make_object(obj)
    P_O = object_points(obj, N_OBJECT_POINTS, seed=int(np.random.default_rng([seed, ti, 3]).integers(2**31)))
    clearance = SceneClearance(piper, P_W)
    demos, infos, conflicts, motions = [], [], [], []
    for i, (spec, kf, duration, rng) in enumerate(drawn):
        X_OH, q_h, tries, clr0, R_n = _human_grasp(piper, clearance, spec, kf, np.random.default_rng([seed, ti, 4, i]),
                                                   f"{name} demo {i}")
        t, X_WO, clipped = person_motion(spec, kf, duration, X_OH, R_n, P_O, np.random.default_rng([seed, ti, 5, i]))
        motions.append(X_WO)
        X_WO_obs = add_tracking_noise(X_WO, rng)
        X_WO_obs[0] = X_WO[0]  # the first frame is the grasp anchor: the object at rest, observed longest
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
                      "human_grasp_tries": tries, "human_grasp_clearance_m": clr0,
                      "arm_limits_active_frames": clipped, **spec.info})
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
        "contact_phases": contact_phases_from_motion(scene, motions, [d.phase for d in demos],
                                                     P_O, CONTACT_FIXTURES.get(name, ())),
        "inference_obstacles": INFERENCE_OBSTACLES.get(name, []),
    }
    meta = TaskMetadata(name=name, description=TASKS[ti].description, extra=extra)
    return DemoSet(demos, P_O, P_W, object_mesh=mesh, metadata=meta)


def _human_grasp(piper, clearance, spec: DemoSpec, keyframes, rng: np.random.Generator, name: str):
    """The first human grasp X_OH from the spec's family with which the person's wrist can carry the
    object through ``keyframes`` (``human_motion.wrist_neutral``) and that the Piper reaches at rest:
    IK within joint limits (margin ``HUMAN_MARGIN_RAD``) and the gripper (fingers at the human's opening)
    >= 3 mm from the scene cloud. Returns (X_OH, q at rest, candidates tried, gripper clearance m, the
    wrist's neutral rotation). When no reachable candidate is clear of the scene, the reachable one with
    the largest clearance (negative) is returned."""
    X_WO0 = spec.X_WO0
    opening = min(spec.opening + 0.004, piper.max_opening)
    radial = X_WO0[:2, 3] / np.linalg.norm(X_WO0[:2, 3])
    best, tries, why = None, 0, {"wrist": 0, "no IK": 0, "joint-limit margin": 0, "gripper collision": 0}
    for k in range(HUMAN_DRAWS):
        X_OH = spec.human(rng)
        z_W = X_WO0[:3, :3] @ X_OH[:3, 2]
        if z_W[:2] @ radial < 0.0 or -z_W[2] < np.sin(np.deg2rad(10)):
            continue  # the hand reaches from beyond the object or from below: the Piper cannot
        R_n = H.wrist_neutral(keyframes, X_OH, ARM)
        if R_n is None:
            why["wrist"] += 1
            continue  # a person's wrist cannot turn this grasp through the motion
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
            return X_OH, q, tries, round(c, 4), R_n
        why["gripper collision"] += 1
        if best is None or c > best[3]:
            best = (X_OH, q, tries, round(c, 4), R_n)
    if best is not None:  # reachable, but the gripper touches the scene (the tilted rests: see README_tasks)
        return best
    raise GenerationError(f"{name}: no human grasp of the spec's family can be carried through the motion and is "
                          f"reachable at rest in {min(tries, HUMAN_TRIES)} IK tries ({why}); widen the spec's human "
                          "family")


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
