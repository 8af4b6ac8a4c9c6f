"""How much the closed grip can resist, measured on the simulated pad contact patches.

A parallel gripper holds an object by friction on two pad patches. Along the pads'
plane it resists a force up to ``mu (F_1 + F_2)`` (F_i the normal force of pad i);
about the closing axis y_G it resists a torque only through the spread of each patch,
``T_i = mu * integral p(x) |(x - c_i) x y_G| dA`` about the patch's centre of pressure
c_i (a point contact has no spread and resists no torsion: ``world.py``'s compliant
pads are why a patch exists at all). The demand is the object's weight ``m g`` acting
at its centre of mass: a torque ``((p_com - c) x m g) . y_G`` about the closing axis
through the mean centre of pressure c, which grows with the lever from the grasp to the
centre of mass and with how horizontal that lever is along the plan. Inertial loads of
the motion come on top (not included: the plan's accelerations are limited by
``SimCfg.a_max`` and the static term dominates at these speeds).

``pad_patches`` reads the hydroelastic contact surfaces of the fingers on the object
from the plant's contact results; ``grip_report`` turns them into capacities and
compares them with the static demand along the planned gripper poses. Frames: W world,
G gripper (y_G the closing axis), O object. Units: N, N m, m.
"""
from __future__ import annotations

import numpy as np

GRAVITY_W = np.array([0.0, 0.0, -9.81])


def pad_patches(world, plant_ctx, y_W: np.ndarray) -> list[dict]:
    """Per finger in contact with the object: normal force along ``y_W`` (N, >= 0: the
    contact force the plant applied, ``F_Ac_W``), patch area (m^2), centre of pressure (3,)
    in W, the pressure-weighted mean lever ``spread_m`` = integral p |(x - c) x y| dA /
    integral p dA of the patch's polygons, and the torsional capacity per unit friction
    coefficient ``spread_m * normal force`` (N m). Point contacts add their force with zero
    area and zero torsion."""
    plant = world.plant
    inspector = world.scene_graph.model_inspector()
    res = plant.get_contact_results_output_port().Eval(plant_ctx)
    obj = world.object_body.index()
    y = np.asarray(y_W, dtype=float) / np.linalg.norm(y_W)
    acc: dict = {}

    def finger_of(gA, gB):
        bA = plant.GetBodyFromFrameId(inspector.GetFrameId(gA)).index()
        bB = plant.GetBodyFromFrameId(inspector.GetFrameId(gB)).index()
        if obj in (bA, bB):
            other = bB if bA == obj else bA
            if other in world.finger_bodies:
                return other
        return None

    for i in range(res.num_hydroelastic_contacts()):
        info = res.hydroelastic_contact_info(i)
        s = info.contact_surface()
        f = finger_of(s.id_M(), s.id_N())
        if f is None or s.is_triangle():
            continue
        mesh, field = s.poly_mesh_W(), s.poly_e_MN()
        n = mesh.num_elements()
        if n == 0:
            continue
        x = np.array([np.asarray(mesh.element_centroid(e)).ravel() for e in range(n)])
        a = np.array([mesh.area(e) for e in range(n)])
        p = np.array([field.EvaluateCartesian(e, x[e]) for e in range(n)])
        nrm = np.array([abs(float(np.dot(np.asarray(mesh.face_normal(e)).ravel(), y))) for e in range(n)])
        e = acc.setdefault(f, {"x": [], "w": [], "a": 0.0, "point_N": 0.0, "F_N": 0.0})
        e["x"].append(x)
        e["w"].append(p * a * nrm)          # pressure weight of each polygon along y
        e["a"] += float(a.sum())
        e["F_N"] += abs(float(np.dot(info.F_Ac_W().translational(), y)))  # the force the plant applied
    for i in range(res.num_point_pair_contacts()):
        info = res.point_pair_contact_info(i)
        pp = info.point_pair()
        f = finger_of(pp.id_A, pp.id_B)
        if f is not None:
            e = acc.setdefault(f, {"x": [], "w": [], "a": 0.0, "point_N": 0.0, "F_N": 0.0})
            e["point_N"] += abs(float(np.dot(info.contact_force(), y)))
    out = []
    for f, e in sorted(acc.items(), key=lambda kv: int(kv[0])):
        F = e["F_N"]
        if e["x"]:
            x, w = np.vstack(e["x"]), np.concatenate(e["w"])
            W = float(w.sum())
            c = (w[:, None] * x).sum(0) / W if W > 0 else x.mean(0)
            spread = float((w * np.linalg.norm(np.cross(x - c, y), axis=1)).sum() / W) if W > 0 else 0.0
        else:
            c, spread = np.full(3, np.nan), 0.0
        out.append({"finger": plant.get_body(f).name(), "normal_force_N": F + e["point_N"],
                    "area_m2": e["a"], "centre_of_pressure_W": c.tolist(), "spread_m": spread,
                    "torsion_per_mu_Nm": spread * F})
    return out


def grip_report(patches: list[dict], X_WG: np.ndarray, X_GO: np.ndarray, com_O: np.ndarray, mass_kg: float,
                mu: float, X_WG_plan: np.ndarray) -> dict:
    """Capacities of the grip measured at pose ``X_WG`` (4, 4) against the static demand of
    the object (``mass_kg``, centre of mass ``com_O`` (3,) in O, held at ``X_GO``) along the
    planned gripper poses ``X_WG_plan`` (K, 4, 4).

    Returns: ``normal_force_N`` per pad, ``torsion_capacity_Nm`` (mu times the sum of the
    pads' spread integrals), ``torsion_demand_Nm`` (max over the plan of the weight's torque
    about y_G through the mean centre of pressure), ``shear_capacity_N`` / ``shear_demand_N``
    (friction in the pads' plane vs the weight's component in it), ``lever_m`` (centre of
    pressure to centre of mass, perpendicular to y_G), ``cop_misalignment_m`` (the two pads'
    centres of pressure apart across y_G: the normal forces then make a couple that turns
    the object), the ratios demand / capacity, and ``mass_at_torsion_limit_kg``.
    """
    X_WG = np.asarray(X_WG, dtype=float)
    R_GW = X_WG[:3, :3].T
    y = np.array([0.0, 1.0, 0.0])
    ok = [p for p in patches if np.all(np.isfinite(p["centre_of_pressure_W"]))]
    c_G = [R_GW @ (np.asarray(p["centre_of_pressure_W"]) - X_WG[:3, 3]) for p in ok]
    out = {"pads_in_contact": len(patches), "fingers": [p["finger"] for p in patches],
           "normal_force_N": [p["normal_force_N"] for p in patches],
           "patch_area_m2": [p["area_m2"] for p in patches],
           "pad_spread_m": [p["spread_m"] for p in patches],
           "centre_of_pressure_G": [c.tolist() for c in c_G]}
    F = float(sum(p["normal_force_N"] for p in patches))
    out["torsion_capacity_Nm"] = float(mu * sum(p["torsion_per_mu_Nm"] for p in patches))
    out["shear_capacity_N"] = float(mu * F)
    c = np.mean(c_G, axis=0) if c_G else np.zeros(3)
    if len(c_G) == 2:
        d = c_G[0] - c_G[1]
        out["cop_misalignment_m"] = float(np.linalg.norm(d - np.dot(d, y) * y))
    X_GO = np.asarray(X_GO, dtype=float)
    com_G = X_GO[:3, :3] @ np.asarray(com_O, dtype=float) + X_GO[:3, 3]
    r = com_G - c
    out["lever_m"] = float(np.linalg.norm(r - np.dot(r, y) * y))
    Rs = np.asarray(X_WG_plan, dtype=float)[:, :3, :3]
    g_G = np.einsum("kji,j->ki", Rs, mass_kg * GRAVITY_W)                 # weight in G per waypoint
    tau = np.cross(np.broadcast_to(r, g_G.shape), g_G) @ y
    shear = np.linalg.norm(g_G - np.outer(g_G @ y, y), axis=1)
    out["torsion_demand_Nm"] = float(np.abs(tau).max())
    out["torsion_demand_at_waypoint"] = int(np.abs(tau).argmax())
    out["shear_demand_N"] = float(shear.max())
    cap = out["torsion_capacity_Nm"]
    out["torsion_demand_ratio"] = float(out["torsion_demand_Nm"] / cap) if cap > 0 else float("inf")
    out["shear_demand_ratio"] = float(out["shear_demand_N"] / out["shear_capacity_N"]) if F > 0 else float("inf")
    out["mass_at_torsion_limit_kg"] = float(mass_kg / out["torsion_demand_ratio"]) \
        if out["torsion_demand_ratio"] > 0 else float("inf")
    return out


def holding_margin(mass_kg: float, grip_force_N: float, mu: float, grip: dict | None = None,
                   g: float = 9.81) -> dict:
    """The heaviest object the planned grasp holds at grip force ``grip_force_N`` per pad,
    in closed form from the pad friction ``mu``:

    - friction along the pads: two pads each pushing F resist ``2 mu F`` in their plane,
      so with the weight wholly in that plane (pads vertical) ``m_max = 2 mu F / g``;
    - torsion about the closing axis (with ``grip``, :func:`grip_report` of the simulated
      pad patches): each patch resists ``mu spread_i F_i``; at F per pad that is
      ``mu F sum(spread_i)`` (the spreads as measured in the simulation, whose finger
      actuators saturate at the same F), against the weight's torque ``m * (torsion_demand_Nm / mass_kg)``
      (the lever from the pads to the centre of mass, worst along the plan), so
      ``m_max = mu F sum(spread_i) / (torsion_demand_Nm / mass_kg)``; None without patches.

    Returns the inputs, both limits (kg), ``max_mass_kg`` (the smaller), which one binds, and
    ``margin`` = max_mass_kg / mass_kg (> 1: the object's weight is within the grip).
    """
    if not (mass_kg > 0 and grip_force_N >= 0 and mu > 0):
        raise ValueError(f"holding_margin needs mass > 0, grip force >= 0, mu > 0; got {mass_kg}, "
                         f"{grip_force_N}, {mu}")
    out = {"mass_kg": float(mass_kg), "grip_force_N": float(grip_force_N), "friction": float(mu), "g": float(g),
           "max_mass_shear_kg": 2.0 * mu * grip_force_N / g, "max_mass_torsion_kg": None}
    if grip is not None and grip.get("torsion_demand_Nm") and grip.get("pad_spread_m"):
        spread = float(sum(grip["pad_spread_m"]))          # as measured at the simulated grip
        per_kg = float(grip["torsion_demand_Nm"]) / mass_kg
        out["pads_spread_m"] = spread
        out["torsion_demand_per_kg_Nm"] = per_kg
        out["max_mass_torsion_kg"] = mu * grip_force_N * spread / per_kg
    limits = {"shear": out["max_mass_shear_kg"], "torsion": out["max_mass_torsion_kg"]}
    binding = min((k for k in limits if limits[k] is not None), key=lambda k: limits[k])
    out["max_mass_kg"], out["binding"] = limits[binding], binding
    out["margin"] = out["max_mass_kg"] / mass_kg
    return out


def pad_footprint_geometry(V_O: np.ndarray, F_O: np.ndarray, X_OG: np.ndarray, half_opening_m: float = 0.038,
                           half_width_m: float = 0.0195, half_length_m: float = 0.023, n: int = 9,
                           depth_m: float = 0.003) -> dict:
    """What each pad meets as the fingers close on the mesh (V_O (n, 3), F_O (m, 3) in O) at
    the grasp ``X_OG``: rays along -+y_G from the open pads (y_G = +-``half_opening_m``) over
    the pad's footprint (x_G in +-``half_width_m``, z_G in +-``half_length_m``: the fingertip
    collision box, an n x n grid). Surfaces outside the opening are not seen.

    Per pad (``"+y"``, ``"-y"``): ``first_contact_y_m`` (where the surface is first met, in
    G), ``flush_fraction`` (share of the footprint's rays that hit within 0.5 mm of that),
    ``tilt_deg`` (angle between y_G and the normal of the plane fitted to the hits within
    ``depth_m`` of the first contact; None with < 3 such hits). ``centring_offset_m``: the
    middle of the two first contacts along y_G, i.e. how far the coupled fingers, closing
    symmetrically about G, push the object before both pads touch it.
    """
    from jfto_drake._open3d import o3d

    X_GO = np.linalg.inv(np.asarray(X_OG, dtype=float))
    V_G = np.asarray(V_O, dtype=float) @ X_GO[:3, :3].T + X_GO[:3, 3]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(V_G.astype(np.float32)), o3d.core.Tensor(np.asarray(F_O).astype(np.uint32)))
    xs, zs = np.meshgrid(np.linspace(-half_width_m, half_width_m, n), np.linspace(-half_length_m, half_length_m, n))
    out: dict = {}
    first = {}
    for side, s in (("+y", 1.0), ("-y", -1.0)):
        start = half_opening_m * s
        rays = np.stack([xs.ravel(), np.full(xs.size, start), zs.ravel(),
                         np.zeros(xs.size), np.full(xs.size, -s), np.zeros(xs.size)], axis=1)
        t = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy().astype(float)
        hit = np.isfinite(t) & (t <= 2.0 * half_opening_m)
        if not hit.any():
            out[side] = {"first_contact_y_m": None, "flush_fraction": 0.0, "tilt_deg": None}
            continue
        y = start - s * t                     # y_G of the surface each ray meets
        y0 = float(np.max(y[hit])) if s > 0 else float(np.min(y[hit]))
        first[side] = y0
        near = hit & (np.abs(y - y0) <= depth_m)
        tilt = None
        if near.sum() >= 3:
            P = np.stack([xs.ravel()[near], y[near], zs.ravel()[near]], axis=1)
            nrm = np.linalg.svd(P - P.mean(0), full_matrices=False)[2][-1]
            tilt = float(np.degrees(np.arccos(min(1.0, abs(nrm[1])))))
        out[side] = {"first_contact_y_m": y0, "flush_fraction": float(np.mean(hit & (np.abs(y - y0) <= 5e-4))),
                     "tilt_deg": tilt}
    out["centring_offset_m"] = 0.5 * (first["+y"] + first["-y"]) if len(first) == 2 else None
    return out
