"""Execute a plan in the Drake simulation and measure what happened.

``simulate_plan`` builds the world (``world.py``), the reference (``reference.py``)
and the controller (``controller.py``), runs SAP at ``cfg.time_step_s`` and samples
the state at ``cfg.record_hz`` and at every plan waypoint. ``SimResult.to_json()`` is
the content of ``simulation.json``.

Contacts other than fingers-on-object and object-on-support are ``unexpected_contacts``
(a failure reason), except the task's intended tool contacts (``contact_phases``: the
object on the named fixture inside its phase window), which are ``intended_contacts``.
Right after closing, the pad patches are measured (``grip.py``: normal forces, the
torsional friction they can give against the weight's torque about the closing axis) and
what the pads meet at the planned grasp (``grip.pad_footprint_geometry``: tilt of the
surfaces to the pads, how far off G their middle is), so a slip or a closing that moves
the object comes with its cause.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from jfto_drake.geometry import lie as G
from jfto_drake.sim.config import SimCfg
from jfto_drake.sim.plan_io import PlanData

Progress = Callable[[int, int, dict], None]


@dataclass
class SimResult:
    """Recorded execution. Times t (K,) s; q (K, 6) rad; X_WO, X_WG (K, 4, 4) in W."""

    t: np.ndarray
    q: np.ndarray
    X_WO: np.ndarray
    X_WG: np.ndarray
    phase_name: list
    waypoint_rows: np.ndarray            # rows of the recording at the plan's waypoints (T+1,)
    X_WO_plan: np.ndarray                # (T+1, 4, 4)
    X_GO_grasped: np.ndarray             # (4, 4) object in G right after closing
    slip_m: float
    slip_rad: float
    dropped: bool
    peak_torque_ratio: float
    peak_torque_Nm: list
    unexpected_contacts: list
    tracking: dict
    timing: dict
    metrics: dict = field(default_factory=dict)
    metrics_plan: dict = field(default_factory=dict)
    failure_reasons: list = field(default_factory=list)
    config: dict = field(default_factory=dict)
    intended_contacts: list = field(default_factory=list)

    @property
    def held(self) -> bool:
        return (not self.dropped) and self.slip_m < 0.01 and self.slip_rad < np.deg2rad(5.0)

    def to_json(self) -> dict[str, Any]:
        wp = self.waypoint_rows
        return {
            "held": bool(self.held),
            "dropped": bool(self.dropped),
            "slip_m": self.slip_m,
            "slip_rad": self.slip_rad,
            "unexpected_contacts": self.unexpected_contacts,
            "intended_contacts": self.intended_contacts,
            "peak_torque_ratio": self.peak_torque_ratio,
            "peak_torque_Nm": self.peak_torque_Nm,
            "metrics": self.metrics,
            "metrics_plan": self.metrics_plan,
            "metrics_difference": {k: abs(self.metrics[k] - self.metrics_plan[k]) for k in self.metrics
                                   if k in self.metrics_plan and isinstance(self.metrics[k], float)},
            "tracking": self.tracking,
            "failure_reasons": self.failure_reasons,
            "timing": self.timing,
            "config": self.config,
            "object_trajectory": {
                "t": self.t[wp].tolist(),
                "X_WO": self.X_WO[wp].tolist(),
                "X_WO_plan": self.X_WO_plan.tolist(),
            },
            "recording": {"t": self.t.tolist(), "q": self.q.tolist(),
                          "p_WO": self.X_WO[:, :3, 3].tolist(), "phase": self.phase_name},
        }


def _contact_pairs(world, plant_ctx, t: float, table: dict, windows: dict | None = None,
                   intended: dict | None = None) -> None:
    """Accumulate contacts other than fingers-on-object and object-on-support into ``table``.

    ``windows``: {fixture name: [(t0, t1), ...]} of the task's intended tool contacts; an
    object-on-that-fixture contact at a time inside one goes into ``intended`` instead."""
    plant = world.plant
    inspector = world.scene_graph.model_inspector()
    res = plant.get_contact_results_output_port().Eval(plant_ctx)
    obj = world.object_body.index()

    def name_of_geometry(gid):
        if gid in world.support_geometries:
            return "support", None
        if gid in world.fixture_geometries:
            name = inspector.GetName(gid)
            return (SCENE_CLOUD_FIXTURE if name.startswith("scene_") else name.rsplit("_", 1)[0]), None
        b = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
        return b.name(), b.index()

    def classify(gA, gB, force: float) -> None:
        (na, ba), (nb, bb) = name_of_geometry(gA), name_of_geometry(gB)
        pair = {na, nb}
        bodies = {ba, bb}
        if obj in bodies and (bodies - {obj}) <= world.finger_bodies and None not in bodies:
            return  # fingers on object
        if obj in bodies and "support" in pair:
            return  # object on its support
        key = " / ".join(sorted(pair)) if len(pair) > 1 else f"{na} / {nb}"
        target = table
        if windows and intended is not None and obj in bodies and None in bodies:
            fixture = (pair - {world.object_body.name()}) or pair
            name = next(iter(fixture))
            if any(t0 <= t <= t1 for t0, t1 in windows.get(name, ())):
                target = intended
        e = target.setdefault(key, {"bodies": sorted(pair), "first_t": t, "last_t": t, "samples": 0,
                                    "max_force_N": 0.0})
        e["last_t"] = t
        e["samples"] += 1
        e["max_force_N"] = max(e["max_force_N"], force)

    for i in range(res.num_point_pair_contacts()):
        info = res.point_pair_contact_info(i)
        pp = info.point_pair()
        classify(pp.id_A, pp.id_B, float(np.linalg.norm(info.contact_force())))
    for i in range(res.num_hydroelastic_contacts()):
        info = res.hydroelastic_contact_info(i)
        s = info.contact_surface()
        classify(s.id_M(), s.id_N(), float(np.linalg.norm(info.F_Ac_W().translational())))


#: the contact name of the geometry the simulation builds from a task's scene cloud (``name_of_geometry``)
SCENE_CLOUD_FIXTURE = "scene_fixture"


def intended_windows(contact_phases: list, phase_wp: np.ndarray, t_wp: np.ndarray,
                     margin_s: float | None = None) -> dict[str, list[tuple[float, float]]]:
    """{fixture: [(t0, t1) s]}: each intended contact ``{"fixture", "start", "end"}`` (in
    demonstration phase) mapped to simulation time through the plan's waypoint phases
    ``phase_wp`` (T+1,) and times ``t_wp`` (T+1,) (piecewise linear), widened by ``margin_s``
    on each side (None: the mean waypoint interval). A contact that lasts to the end of the
    demonstration (end phase 1) lasts through the hold after the plan: its window never ends."""
    if not contact_phases:
        return {}
    phase_wp, t_wp = np.asarray(phase_wp, dtype=float), np.asarray(t_wp, dtype=float)
    if phase_wp.shape != t_wp.shape or np.any(np.diff(phase_wp) < 0):
        raise ValueError(f"the plan's phase must be non-decreasing and one per waypoint {t_wp.shape} to place "
                         f"the task's contact phases in time, got shape {phase_wp.shape}; fix plan.npz 'phase' "
                         "or drop it (then the waypoints are spread evenly over [0, 1])")
    margin = float(np.mean(np.diff(t_wp))) if margin_s is None else float(margin_s)
    out: dict = {}
    for c in contact_phases:
        t1 = np.inf if float(c["end"]) >= 1.0 else float(np.interp(c["end"], phase_wp, t_wp)) + margin
        win = (float(np.interp(c["start"], phase_wp, t_wp)) - margin, t1)
        out.setdefault(c["fixture"], []).append(win)
        if c["fixture"] == "scene":   # detected in the demonstrations against the scene cloud, whose
            out.setdefault(SCENE_CLOUD_FIXTURE, []).append(win)   # geometry the world names this way
    return out


def approach_opening(piper: Any, X_WG: np.ndarray, plan_width: float, p_W: np.ndarray,
                     tol_m: float = 0.001) -> float:
    """The opening (m) to approach with: the gripper's full opening when the open gripper at
    X_WG, and backed off along the approach, stays within ``tol_m`` of every point of p_W
    (object and scene surface samples, (N, 3) in W), else ``plan_width``."""
    from jfto_drake.bench.reference_plans import gripper_penetration, gripper_primitives_G

    wide = 2.0 * float(piper.finger_travel)
    if plan_width >= wide - 1e-9:
        return float(plan_width)
    if gripper_penetration(gripper_primitives_G(piper, wide), np.asarray(X_WG, float), p_W) <= tol_m:
        return wide
    return float(plan_width)


def simulate_plan(piper: Any, plan: PlanData, object_points_O: np.ndarray,
                  scene_points_W: np.ndarray | None = None, cfg: SimCfg | None = None,
                  X_WO_demos: np.ndarray | None = None, progress: Progress | None = None,
                  object_faces_O: np.ndarray | None = None, fixtures_W: list | None = None,
                  contact_phases: list | None = None) -> SimResult:
    """Run ``plan`` with a contact grasp; see the module docstring.

    Args:
        piper: the robot (contract 1).
        plan: joint plan q (T+1, 6), grasp X_OG; the object starts at ``plan.X_WO[0]``
            (else ``X_WG(q_0) inv(X_OG)``), resting on its support.
        object_points_O: (N, 3) the object's cloud (or mesh vertices) in O.
        object_faces_O: (F, 3) the mesh's triangles over ``object_points_O``: the collision
            shape is then the mesh's convex pieces (``world.build_world``); None: the hull.
        fixtures_W: the scene's fixture meshes [(name, V in W, F)] (``fixtures.task_fixtures``);
            None: boxes around the voxels of ``scene_points_W``.
        scene_points_W: (M, 3) the static scene (table, fixtures) in W.
        X_WO_demos: (n, T+1, 4, 4) demonstrations on the plan's phase grid; when given,
            ``metrics`` and ``metrics_plan`` hold the plan metrics of the simulated and the
            planned object (same function, ``planning.verify.trajectory_errors``).
        progress: ``progress(done, total, info)`` per recorded sample.
        contact_phases: the task's intended tool-fixture contacts
            [{"fixture", "start", "end"}] in demonstration phase (``data.phases.contact_phases``):
            object-on-that-fixture contacts inside the window (mapped to time through the
            plan's ``phase``, +- ``cfg.intended_contact_margin_s``) are reported as
            ``intended_contacts``, not as collisions; the fixtures of soft material among them
            (``cfg.soft_fixture_modulus_Pa``) are compliant.
    """
    import time

    from pydrake.systems.analysis import Simulator

    from jfto_drake.sim.controller import make_controller
    from jfto_drake.sim.reference import make_reference
    from jfto_drake.sim.world import build_world

    cfg = cfg or SimCfg()
    t_wall = time.perf_counter()
    X_GO_plan = G.se3_inverse(plan.X_OG)
    X_WO_plan = plan.X_WO if plan.X_WO is not None else np.stack([piper.X_WG(q) @ X_GO_plan for q in plan.q])
    open_width = plan.opening if plan.opening is not None else 2.0 * float(piper.finger_travel)
    open_width = float(np.clip(open_width, 0.0, 2.0 * float(piper.finger_travel)))

    plan_width = open_width
    if cfg.open_wide:
        from jfto_drake.bench.reference_plans import surface_samples_W

        p_W = surface_samples_W(object_points_O, object_faces_O, X_WO_plan[0], fixtures_W)
        open_width = approach_opening(piper, X_WO_plan[0] @ plan.X_OG, open_width, p_W)
    phases = list(contact_phases or [])
    soft = {c["fixture"]: cfg.soft_fixture_modulus_Pa[c["fixture"]] for c in phases
            if c["fixture"] in cfg.soft_fixture_modulus_Pa}
    world = build_world(piper, object_points_O, X_WO_plan[0], scene_points_W, cfg, object_faces_O, fixtures_W,
                        soft)
    from jfto_drake.sim.reference import clear_backoff

    d0 = cfg.pregrasp_distance_m
    backoff = clear_backoff(plan.X_OG, world.piece_equations_O, open_width,
                            [d0, d0 + 0.03, d0 + 0.06, d0 + 0.09])
    ref = make_reference(piper, plan.q, plan.t, open_width, cfg, backoff)
    ctrl = world.builder.AddSystem(make_controller(world, piper, ref, cfg, X_GO_plan,
                                                   world.object_body.default_spatial_inertia()
                                                   if cfg.payload_feedforward else None))
    plant = world.plant
    world.builder.Connect(ctrl.GetOutputPort("x_desired"), plant.get_desired_state_input_port(world.model))
    world.builder.Connect(ctrl.GetOutputPort("u_ff"), plant.get_actuation_input_port(world.model))
    diagram = world.builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant_ctx = plant.GetMyMutableContextFromRoot(ctx)
    for k, j in enumerate(world.arm_joints):
        j.set_angle(plant_ctx, float(ref.q_pre[k]))
    for j in world.finger_joints:
        s = -1.0 if float(j.position_upper_limits()[0]) <= 0.0 else 1.0
        j.set_translation(plant_ctx, s * open_width / 2.0)
    from pydrake.math import RigidTransform

    plant.SetFreeBodyPose(plant_ctx, world.object_body, RigidTransform(X_WO_plan[0]))
    sim.Initialize()
    t_setup = time.perf_counter() - t_wall

    t_uniform = np.arange(0.0, ref.t_end + 1e-9, 1.0 / cfg.record_hz)
    t_wp = ref.t_waypoints
    phase_wp = plan.phase if plan.phase is not None else np.linspace(0.0, 1.0, len(t_wp))
    windows = intended_windows(phases, phase_wp, t_wp, cfg.intended_contact_margin_s)
    intended: dict = {}
    grip = None
    from jfto_drake.sim.grip import grip_report, pad_patches
    t_all = np.unique(np.round(np.concatenate([t_uniform, t_wp, [ref.t_exec0, ref.t_end]]), 9))
    wp_rows = np.searchsorted(t_all, np.round(t_wp, 9))
    rows_q, rows_X, rows_G, rows_u, names = [], [], [], [], []
    contacts: dict = {}
    act_idx = [i for i, a in enumerate(world.actuators) if a.joint().name() in {j.name() for j in world.arm_joints}]
    arm_order = [[j.name() for j in world.arm_joints].index(world.actuators[i].joint().name()) for i in act_idx]
    net_port = plant.get_net_actuation_output_port(world.model)
    for n, tk in enumerate(t_all):
        sim.AdvanceTo(float(tk))
        q = np.array([j.get_angle(plant_ctx) for j in world.arm_joints])
        rows_q.append(q)
        rows_X.append(plant.EvalBodyPoseInWorld(plant_ctx, world.object_body).GetAsMatrix4())
        rows_G.append(np.asarray(piper.X_WG(q), dtype=float))
        u = np.asarray(net_port.Eval(plant_ctx))
        tau = np.zeros(6)
        tau[arm_order] = u[act_idx]
        rows_u.append(tau)
        names.append("settle" if tk < ref.t_approach0 else "approach" if tk < ref.t_close0 else
                     "close" if tk < ref.t_exec0 else "execute" if tk <= ref.t_exec0 + ref.plan_path.duration
                     else "hold")
        if tk > ref.t_approach0:
            _contact_pairs(world, plant_ctx, float(tk), contacts, windows, intended)
        if grip is None and tk >= ref.t_exec0 - 1e-9:  # the fingers have closed: measure the pad patches
            grip = pad_patches(world, plant_ctx, rows_G[-1][:3, 1])
            grip_X_WG, grip_X_GO = rows_G[-1], G.se3_inverse(rows_G[-1]) @ rows_X[-1]
        if progress is not None:
            progress(n + 1, len(t_all), {"t": float(tk)})
    t_sim_wall = time.perf_counter() - t_wall - t_setup

    t_arr, Q, X_WO, X_WG, U = (t_all, np.stack(rows_q), np.stack(rows_X), np.stack(rows_G), np.stack(rows_u))
    X_GO = G.se3_inverse(X_WG) @ X_WO
    i0 = int(np.searchsorted(t_arr, ref.t_exec0 - 1e-9))
    X_ref = X_GO[i0]
    after = slice(i0, None)
    d_p = np.linalg.norm(X_GO[after, :3, 3] - X_ref[:3, 3], axis=1)
    d_r = G.rotation_angle(X_GO[after, :3, :3], np.broadcast_to(X_ref[:3, :3], X_GO[after, :3, :3].shape))
    slip_m, slip_rad = float(d_p.max()), float(d_r.max())
    dropped = bool(d_p[-1] > cfg.drop_distance_m)
    ratio = np.abs(U[after]) / world.torque_limit
    peak_ratio = float(ratio.max())
    k_peak = int(np.argmax(ratio.max(1)))
    peak_at = {"t_s": float(t_arr[i0 + k_peak]), "joint": int(np.argmax(ratio[k_peak])) + 1}
    # Tracking: simulated against planned object at the plan's waypoints.
    Xs = X_WO[wp_rows]
    dp_track = np.linalg.norm(Xs[:, :3, 3] - X_WO_plan[:, :3, 3], axis=1)
    dr_track = G.rotation_angle(Xs[:, :3, :3], X_WO_plan[:, :3, :3])
    grasp_err = G.se3_inverse(X_GO_plan) @ X_ref
    i_close = int(np.searchsorted(t_arr, ref.t_close0 - 1e-9))
    i_app = int(np.searchsorted(t_arr, ref.t_approach0 - 1e-9))
    pushed = float(np.linalg.norm(X_WO[i_close, :3, 3] - X_WO[i_app, :3, 3]))
    tracking = {"max_position_diff_m": float(dp_track.max()), "mean_position_diff_m": float(dp_track.mean()),
                "max_rotation_diff_rad": float(dr_track.max()), "mean_rotation_diff_rad": float(dr_track.mean()),
                "grasp_offset_after_closing_m": float(np.linalg.norm(grasp_err[:3, 3])),
                "grasp_offset_after_closing_rad": float(G.rotation_angle(grasp_err[:3, :3])),
                "object_moved_during_approach_m": pushed,
                "object_settled_m": float(np.linalg.norm(X_WO[i_app, :3, 3] - X_WO_plan[0, :3, 3])),
                "approach_opening_m": open_width, "plan_opening_m": plan_width,
                "plan_time_scale": ref.plan_path.scale, "plan_duration_s": ref.plan_path.duration,
                "t_execute_start_s": ref.t_exec0, "peak_torque_at": peak_at, "pregrasp_backoff_m": backoff}
    unexpected = sorted(contacts.values(), key=lambda e: e["first_t"])
    tracking["intended_contact_windows_s"] = {k: [list(w) for w in v] for k, v in windows.items()}
    tracking["soft_fixtures_Pa"] = dict(world.soft_fixtures)
    if grip is not None:
        M = world.object_body.default_spatial_inertia()
        X_WG_plan = np.stack([np.asarray(piper.X_WG(q), dtype=float) for q in plan.q])
        tracking["grip"] = grip_report(grip, grip_X_WG, grip_X_GO, np.asarray(M.get_com()).ravel(),
                                       float(M.get_mass()), cfg.friction, X_WG_plan)
    if object_faces_O is not None:
        from jfto_drake.sim.grip import pad_footprint_geometry

        tracking["pad_footprint"] = pad_footprint_geometry(object_points_O, object_faces_O, plan.X_OG,
                                                           half_opening_m=0.5 * open_width)
    failures = []
    g_to_object = float(np.min(np.linalg.norm(np.asarray(object_points_O, float) - plan.X_OG[:3, 3], axis=1)))
    tracking["grasp_to_object_m"] = g_to_object
    tracking["fixtures_lowered_m"] = dict(world.lowered_fixtures)
    if g_to_object > 0.05:  # G sits at most half the max opening (0.038 m) inside the object
        failures.append(f"grasp: the planned G is {g_to_object:.3f} m from the nearest object point "
                        "(X_OG is not a grasp of this object)")
    if pushed > 0.005:
        failures.append(f"approach: the fingers pushed the object {pushed * 100:.1f} cm before closing")
    elif tracking["grasp_offset_after_closing_m"] > 0.01 or tracking["grasp_offset_after_closing_rad"] > 0.05:
        why = "the pads are not flush with its surface: not an antipodal grasp"
        fp = tracking.get("pad_footprint")
        if fp and fp.get("centring_offset_m") is not None:
            tilts = [fp[k]["tilt_deg"] for k in ("+y", "-y") if fp[k]["tilt_deg"] is not None]
            why += (f"; the surfaces under the pads are tilted {', '.join(f'{a:.1f}' for a in tilts)} deg to them, "
                    f"their middle is {fp['centring_offset_m'] * 1000:.1f} mm off G along the closing axis")
        failures.append(f"grasp: closing moved the object {tracking['grasp_offset_after_closing_m'] * 100:.1f} cm / "
                        f"{np.rad2deg(tracking['grasp_offset_after_closing_rad']):.1f} deg from the planned grasp "
                        f"({why})")
    if dropped:
        failures.append(f"dropped: the object ended {d_p[-1]:.3f} m from its grasped pose in G")
    elif slip_m >= 0.01 or slip_rad >= np.deg2rad(5.0):
        failures.append(f"slip: {slip_m * 100:.2f} cm, {np.rad2deg(slip_rad):.2f} deg over the motion")
    gr = tracking.get("grip")
    if gr is not None and (dropped or slip_m >= 0.01 or slip_rad >= np.deg2rad(5.0)) \
            and gr["torsion_demand_ratio"] > 1.0:
        failures.append(f"grip: the weight's torque about the closing axis ({gr['torsion_demand_Nm']:.3f} N m, lever "
                        f"{gr['lever_m'] * 100:.1f} cm) exceeds the pads' torsional friction "
                        f"({gr['torsion_capacity_Nm']:.3f} N m)")
    if unexpected:
        failures.append("collision: " + "; ".join(f"{e['bodies'][0]}-{e['bodies'][-1]} at t={e['first_t']:.2f} s"
                                                  for e in unexpected[:5]))
    if peak_ratio >= 0.999:
        failures.append(f"torque limit: joint {peak_at['joint']} saturated (first peak at t={peak_at['t_s']:.2f} s)")
    res = SimResult(t_arr, Q, X_WO, X_WG, names, wp_rows, X_WO_plan, X_ref, slip_m, slip_rad, dropped,
                    peak_ratio, np.abs(U[after]).max(0).tolist(), unexpected, tracking,
                    {"setup_s": t_setup, "simulate_s": t_sim_wall, "simulated_s": float(ref.t_end),
                     "realtime_factor": float(ref.t_end / max(t_sim_wall, 1e-9))},
                    failure_reasons=failures,
                    config={k: v for k, v in cfg.__dict__.items() if k != "extra"},
                    intended_contacts=sorted(intended.values(), key=lambda e: e["first_t"]))
    if X_WO_demos is not None:
        from jfto_drake.planning.verify import trajectory_errors

        demos = np.asarray(X_WO_demos, dtype=float)
        sim_m = trajectory_errors(Xs, demos)
        plan_m = trajectory_errors(X_WO_plan, demos)
        keep = ("avg_dist_diff_m", "avg_rot_diff_rad", "closest_demonstration", "max_dist_diff_m")
        res.metrics = {k: sim_m[k] for k in keep}
        res.metrics_plan = {k: plan_m[k] for k in keep}
    return res
