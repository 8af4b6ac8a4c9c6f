"""Reference plans made without the optimizer: IK along a demonstration with its reference grasp.

Every benchmark task's ``task.json`` holds, per demonstration i, a grasp
``extra.reference_grasps_O[i]`` (X_OG): the grasp the task's keyframes were written for. The
person's motion between the keyframes is not the Piper's, so it follows some demonstrations
with it and not others (``data/README_tasks.md``); the plan takes the first it follows, then
candidate grasps. Solving IK for
``X_WG(t) = X_WO_i(t) X_OG`` on the planner's phase grid, warm-started waypoint to
waypoint, gives a joint plan of the same shape as ``jfto plan``'s (``plan.npz``): a
kinematically good plan for checking that the simulator holds the object, independent
of the planner's quality. These are *not* JFTO plans (no density, no grasp model, no
collision cost); the object follows demonstration i exactly by construction.

The reference grasps were chosen for reachability only, and some put a finger into the
rest block under the object (hammer, saw, solder) or the palm into the object (cup's
rim). ``reference_plan(..., clear=True)`` therefore checks the open gripper at the grasp
and along the pre-grasp approach against the scene's fixtures and the object's
surface (``gripper_penetration``); when the reference grasp is not clear it takes the
first clear grasp of ``data.tasks.reach.candidate_grasps_O`` that follows the same
demonstration; when none is clear, the least-blocked reference grasp (``grasp_source``
"reference (not clear)", so the simulation shows what that contact does). The returned
info says which (``grasp_source``, ``gripper_penetration_m``).
"""
from __future__ import annotations

import numpy as np

from jfto_drake.errors import JftoError
from jfto_drake.geometry import lie as G
from jfto_drake.sim.plan_io import PlanData


class ReferencePlanError(JftoError):
    """No demonstration of the task can be followed with its reference grasp."""


def gripper_primitives_G(piper, opening: float) -> list[tuple[object, np.ndarray]]:
    """[(Primitive, X_GL (4, 4))] of the palm (link6) and finger (link7, link8) collision
    primitives, with their link frames L in G at ``opening`` (m)."""
    q = np.asarray(piper.q_home, dtype=float)
    poses = piper.link_poses(q, opening)
    X_GW = G.se3_inverse(np.asarray(piper.X_WG(q), dtype=float))
    return [(prim, X_GW @ poses[prim.link]) for prim in piper.primitives if prim.link in ("link6", "link7", "link8")]


def gripper_penetration(prims_G: list, X_WG: np.ndarray, p_W: np.ndarray,
                        backoffs_m=(0.0, 0.02, 0.04, 0.06)) -> float:
    """Deepest (m) that any point of ``p_W`` (N, 3: samples of the object and fixture
    surfaces, in W) lies inside a gripper primitive (``prims_G`` from
    :func:`gripper_primitives_G`), with G at ``X_WG`` and backed off along -z_G by each of
    ``backoffs_m`` (the approach); 0 when clear."""
    worst = 0.0
    near = p_W[np.linalg.norm(p_W - X_WG[:3, 3], axis=1) < 0.35]
    for d in backoffs_m:
        X = X_WG @ G.make_pose(np.eye(3), np.array([0.0, 0.0, -d]))
        for prim, X_GL in prims_G:
            X_LW = G.se3_inverse(X @ X_GL)
            sd = prim.signed_distance(near @ X_LW[:3, :3].T + X_LW[:3, 3])
            if len(sd):
                worst = max(worst, float(-np.min(sd)))
    return worst


def surface_samples_W(object_V_O: np.ndarray, object_F_O: np.ndarray | None, X_WO0: np.ndarray,
                      fixtures_W: list | None = None, spacing_m: float = 0.003) -> np.ndarray:
    """(N, 3) points every ~``spacing_m`` on the fixtures [(name, V, F) in W] and on the object
    (mesh V, F in O; or its points when F is None) at X_WO0, in W."""
    from jfto_drake.data.mesh import sample_surface, triangle_areas

    rng = np.random.default_rng(0)
    X = np.asarray(X_WO0, dtype=float)
    V_W = np.asarray(object_V_O, float) @ X[:3, :3].T + X[:3, 3]
    meshes = [(np.asarray(V, float), np.asarray(F)) for _, V, F in fixtures_W or []]
    pts = [V_W]
    if object_F_O is not None:
        meshes.append((V_W, np.asarray(object_F_O)))
    pts += [sample_surface(V, F, int(np.clip(triangle_areas(V, F).sum() / spacing_m**2, 200, 2e5)), rng)
            for V, F in meshes]
    return np.vstack(pts)


def _surface_samples_W(demos, X_WO0: np.ndarray) -> np.ndarray:
    from jfto_drake.sim.fixtures import task_fixtures

    if demos.object_mesh is not None:
        V, F = demos.object_mesh
    else:
        V, F = demos.object_points_O, None
    return surface_samples_W(V, F, X_WO0, task_fixtures(demos))


def _quick_reachable(piper, X_WO: np.ndarray, X_OG: np.ndarray) -> bool:
    """IK (one restart) reaches G at the first, middle and last waypoint: a cheap screen."""
    q = None
    for k in (0, len(X_WO) // 2, len(X_WO) - 1):
        q, ok = piper.ik(X_WO[k] @ X_OG, q_init=q, pos_tol=1e-3, rot_tol=0.01, restarts=1)
        if not ok:
            return False
    return True


def _make(piper, d, i, X_OG, r, X_WO, phase, width, duration_s, n_waypoints, demos, source, pen, tried):
    """The PlanData and info of a followed demonstration (see :func:`reference_plan`)."""
    q = np.asarray(r.q, dtype=float)
    X_WG = np.stack([np.asarray(piper.X_WG(qi), dtype=float) for qi in q])
    X_WO_exec = X_WG @ G.se3_inverse(X_OG)
    dp = np.linalg.norm(X_WO_exec[:, :3, 3] - X_WO[:, :3, 3], axis=1)
    dr = G.rotation_angle(X_WO_exec[:, :3, :3], X_WO[:, :3, :3])
    dur = float(d.t[-1] - d.t[0]) if duration_s is None else float(duration_s)
    plan = PlanData(q=q, X_OG=np.asarray(X_OG, float), X_WO=X_WO_exec, t=np.linspace(0.0, dur, n_waypoints),
                    phase=phase, opening=width, task=str(demos.metadata.name))
    info = {"demo_index": i, "demo_name": d.name, "grasp_source": source,
            "gripper_penetration_m": pen, "ik_max_position_error_m": float(dp.max()),
            "ik_max_rotation_error_rad": float(dr.max()), "min_limit_margin_rad": r.min_limit_margin_rad,
            "duration_s": dur, "skipped": tried}
    return plan, info


def reference_plan(piper, demos, demo_index: int | None = None, n_waypoints: int = 33,
                   duration_s: float | None = None, opening_m: float | None = None, clear: bool = True,
                   tolerance_m: float = 0.002, candidate_demos: int = 1,
                   max_candidates: int = 40) -> tuple[PlanData, dict]:
    """IK plan along demonstration ``demo_index`` (default: the first one that is followed).

    Args:
        piper: the robot (``jfto_drake.robot.Piper``).
        demos: a benchmark DemoSet whose ``metadata.extra['reference_grasps_O']`` holds one
            X_OG (4, 4) per demonstration.
        n_waypoints: T + 1 waypoints on the phase grid (the planner's default 33).
        duration_s: execution time; default the demonstration's own duration (as the planner).
        opening_m: opening before closing; default the model's full opening.
        clear: replace a reference grasp whose open gripper reaches more than ``tolerance_m``
            into a fixture or the object (at the grasp or backed off 3 and 6 cm) by the
            first clear candidate grasp that follows the demonstration (reference grasps
            of all demonstrations are tried first, then candidates on the first
            ``candidate_demos`` demonstrations, at most ``max_candidates`` clear ones,
            each screened by IK at the first, middle and last waypoint).
    Returns:
        (PlanData with q (T+1, 6), X_OG, X_WO = X_WG(q) inv(X_OG), t (T+1,) s, phase, opening;
        info dict: demo index, IK residuals, joint-limit margin, demos tried with reasons).
    Raises:
        ReferencePlanError: the task has no reference grasps, or no demonstration is followed.
    """
    from jfto_drake.data.tasks.reach import follow_demo

    refs = (demos.metadata.extra or {}).get("reference_grasps_O") if demos.metadata is not None else None
    if refs is None:
        raise ReferencePlanError("the demonstration set has no extra.reference_grasps_O in task.json: "
                                 "reference plans exist only for the generated benchmark tasks")
    refs = np.asarray(refs, dtype=float)
    if refs.shape != (len(demos), 4, 4):
        raise ReferencePlanError(f"extra.reference_grasps_O must be ({len(demos)}, 4, 4), got {refs.shape}")
    if n_waypoints < 2:
        raise ReferencePlanError(f"n_waypoints must be >= 2, got {n_waypoints}")
    phase = demos.phase_grid(n_waypoints)
    order = list(range(len(demos))) if demo_index is None else [int(demo_index)]
    width = 2.0 * float(piper.finger_travel) if opening_m is None else float(opening_m)
    prims_G = gripper_primitives_G(piper, width) if clear else None
    tried = []
    obj = (demos.metadata.extra or {}).get("object")
    # pass 1: each demonstration with its own reference grasp; pass 2 (clear only): candidate
    # grasps of the object on the first ``candidate_demos`` demonstrations
    passes = [("reference", i) for i in order]
    if clear and obj:
        passes += [("candidate", i) for i in order[:candidate_demos]]
    samples: dict[int, np.ndarray] = {}
    screened = 0
    blocked: list[tuple[float, int]] = []
    for source, i in passes:
        if not 0 <= i < len(demos):
            raise ReferencePlanError(f"demo_index {i} out of range: the set has {len(demos)} demonstrations")
        d = demos[i]
        X_WO = np.asarray(d.pose_at(phase), dtype=float)
        if clear and i not in samples:
            samples[i] = _surface_samples_W(demos, X_WO[0])
        if source == "reference":
            grasps = [refs[i]]
        else:
            from jfto_drake.data.tasks.reach import candidate_grasps_O

            grasps = list(candidate_grasps_O(obj))
        for X_OG in grasps:
            pen = gripper_penetration(prims_G, X_WO[0] @ X_OG, samples[i]) if clear else 0.0
            if pen > tolerance_m:
                if source == "reference":
                    blocked.append((pen, i))
                    tried.append({"demo": i, "grasp": source, "reason": f"gripper {pen * 1000:.0f} mm into the "
                                  "scene or object at the grasp/approach"})
                continue
            if source == "candidate":
                screened += 1
                if screened > max_candidates or not _quick_reachable(piper, X_WO, X_OG):
                    continue
            r = follow_demo(piper, X_WO, X_OG, pos_tol=1e-3, rot_tol=0.01)
            if not r.ok:
                if source == "reference":
                    tried.append({"demo": i, "grasp": source, "reason": r.reason,
                                  "first_fail_phase": float(phase[r.first_fail])})
                continue
            return _make(piper, d, i, X_OG, r, X_WO, phase, width, duration_s, n_waypoints, demos, source, pen,
                         tried)
        if source == "candidate":
            tried.append({"demo": i, "grasp": "candidates", "reason": "no candidate grasp is clear and followed"})
    # last resort: the least-blocked reference grasp, so the simulation shows what the contact does
    for pen, i in sorted(blocked):
        d = demos[i]
        X_WO = np.asarray(d.pose_at(phase), dtype=float)
        r = follow_demo(piper, X_WO, refs[i], pos_tol=1e-3, rot_tol=0.01)
        if r.ok:
            return _make(piper, d, i, refs[i], r, X_WO, phase, width, duration_s, n_waypoints, demos,
                         "reference (not clear)", pen, tried)
    raise ReferencePlanError(f"no demonstration of {demos.metadata.name!r} is followed with a clear grasp: {tried}")


def write_reference_plan_dir(piper, task: str, out_dir, **kwargs) -> tuple[dict, PlanData]:
    """Make :func:`reference_plan` for benchmark ``task`` (name or directory) and write
    ``out_dir/plan.npz`` plus a ``report.json`` naming the task (``method`` =
    ``"reference_ik"``, not a planner result), so ``jfto simulate out_dir`` runs it.

    Returns (the report dict, the plan)."""
    import json
    from pathlib import Path

    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.sim.plan_io import save_plan

    task_dir = resolve_task(task)
    demos = DemoSet.load(task_dir)
    plan, info = reference_plan(piper, demos, **kwargs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    save_plan(out, plan)
    report = {"task": str(demos.metadata.name), "task_dir": str(task_dir), "method": "reference_ik",
              "note": "IK along a demonstration with its reference grasp (bench.reference_plans); not a JFTO plan",
              "opening": plan.opening, "reference_plan": info}
    (out / "report.json").write_text(json.dumps(report, indent=1, default=float) + "\n", encoding="utf-8")
    return report, plan
