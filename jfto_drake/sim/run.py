"""Execute a plan in the Drake simulation and measure what happened.

``simulate_plan`` builds the world (``world.py``), the reference (``reference.py``)
and the controller (``controller.py``), runs SAP at ``cfg.time_step_s`` and samples
the state at ``cfg.record_hz`` and at every plan waypoint. ``SimResult.to_json()`` is
the content of ``simulation.json``.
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


def _contact_pairs(world, plant_ctx, t: float, table: dict) -> None:
    """Accumulate contacts other than fingers-on-object and object-on-support into ``table``."""
    plant = world.plant
    inspector = world.scene_graph.model_inspector()
    res = plant.get_contact_results_output_port().Eval(plant_ctx)
    obj = world.object_body.index()

    def name_of_geometry(gid):
        if gid in world.support_geometries:
            return "support", None
        if gid in world.fixture_geometries:
            name = inspector.GetName(gid)
            return ("scene_fixture" if name.startswith("scene_") else name.rsplit("_", 1)[0]), None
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
        e = table.setdefault(key, {"bodies": sorted(pair), "first_t": t, "last_t": t, "samples": 0,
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


def approach_opening(piper: Any, X_WG: np.ndarray, plan_width: float, p_W: np.ndarray,
                     tol_m: float = 0.001) -> float:
    """The opening (m) to approach with: the gripper's full opening when the open gripper at
    X_WG, and backed off along the approach, stays within ``tol_m`` of every point of p_W
    (object and scene surface samples, (N, 3) in W), else ``plan_width``."""
    from jfto_drake.sim.demo_plans import gripper_penetration, gripper_primitives_G

    wide = 2.0 * float(piper.finger_travel)
    if plan_width >= wide - 1e-9:
        return float(plan_width)
    if gripper_penetration(gripper_primitives_G(piper, wide), np.asarray(X_WG, float), p_W) <= tol_m:
        return wide
    return float(plan_width)


def simulate_plan(piper: Any, plan: PlanData, object_points_O: np.ndarray,
                  scene_points_W: np.ndarray | None = None, cfg: SimCfg | None = None,
                  X_WO_demos: np.ndarray | None = None, progress: Progress | None = None,
                  object_faces_O: np.ndarray | None = None, fixtures_W: list | None = None) -> SimResult:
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
        from jfto_drake.sim.demo_plans import surface_samples_W

        p_W = surface_samples_W(object_points_O, object_faces_O, X_WO_plan[0], fixtures_W)
        open_width = approach_opening(piper, X_WO_plan[0] @ plan.X_OG, open_width, p_W)
    world = build_world(piper, object_points_O, X_WO_plan[0], scene_points_W, cfg, object_faces_O, fixtures_W)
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
            _contact_pairs(world, plant_ctx, float(tk), contacts)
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
        failures.append(f"grasp: closing moved the object {tracking['grasp_offset_after_closing_m'] * 100:.1f} cm / "
                        f"{np.rad2deg(tracking['grasp_offset_after_closing_rad']):.1f} deg from the planned grasp "
                        "(the pads are not flush with its surface: not an antipodal grasp)")
    if dropped:
        failures.append(f"dropped: the object ended {d_p[-1]:.3f} m from its grasped pose in G")
    elif slip_m >= 0.01 or slip_rad >= np.deg2rad(5.0):
        failures.append(f"slip: {slip_m * 100:.2f} cm, {np.rad2deg(slip_rad):.2f} deg over the motion")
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
                    config={k: v for k, v in cfg.__dict__.items() if k != "extra"})
    if X_WO_demos is not None:
        from jfto_drake.planning.verify import trajectory_errors

        demos = np.asarray(X_WO_demos, dtype=float)
        sim_m = trajectory_errors(Xs, demos)
        plan_m = trajectory_errors(X_WO_plan, demos)
        keep = ("avg_dist_diff_m", "avg_rot_diff_rad", "closest_demonstration", "max_dist_diff_m")
        res.metrics = {k: sim_m[k] for k in keep}
        res.metrics_plan = {k: plan_m[k] for k in keep}
    return res
