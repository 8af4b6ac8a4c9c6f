"""Grip capacity (``sim.grip``), intended tool contacts and soft fixtures, small-bore wall pieces.

Fast checks: closed forms for the grip's static demand, the phase-to-time windows of
intended contacts, the proximity properties of a soft fixture in the built world, and
the convex pieces of a narrow tube (the solder holder's kind) against its bore.
"""
from __future__ import annotations

import numpy as np
import pytest

from jfto_drake.sim.grip import grip_report


def _patch(finger: str, F: float, c_W, spread: float) -> dict:
    return {"finger": finger, "normal_force_N": F, "area_m2": 1e-4, "centre_of_pressure_W": list(c_W),
            "spread_m": spread, "torsion_per_mu_Nm": spread * F}


def test_grip_report_closed_form():
    """G = W (y_G along y_W), pads centred at the origin, centre of mass 10 cm along x_G:
    the weight's torque about y_G is m g 0.1 when x_G is horizontal; turned 90 deg about y
    (x_G vertical) it is 0. Capacity mu (s1 F1 + s2 F2); the weight lies in the pads' plane."""
    m, mu = 0.2, 0.8
    pads = [_patch("a", 20.0, (0.0, -0.01, 0.0), 0.005), _patch("b", 20.0, (0.0, 0.01, 0.0), 0.004)]
    X_GO = np.eye(4)
    com_O = np.array([0.1, 0.0, 0.0])
    turned = np.eye(4)
    turned[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # x_G -> -z_W
    r = grip_report(pads, np.eye(4), X_GO, com_O, m, mu, np.stack([turned, np.eye(4)]))
    assert r["torsion_demand_Nm"] == pytest.approx(m * 9.81 * 0.1, rel=1e-9)
    assert r["torsion_demand_at_waypoint"] == 1
    assert r["torsion_capacity_Nm"] == pytest.approx(mu * (0.005 * 20 + 0.004 * 20))
    assert r["shear_capacity_N"] == pytest.approx(mu * 40.0)
    assert r["shear_demand_N"] == pytest.approx(m * 9.81)
    assert r["lever_m"] == pytest.approx(0.1)
    assert r["cop_misalignment_m"] == pytest.approx(0.0, abs=1e-12)
    assert r["mass_at_torsion_limit_kg"] == pytest.approx(m * r["torsion_capacity_Nm"] / r["torsion_demand_Nm"])
    only_turned = grip_report(pads, np.eye(4), X_GO, com_O, m, mu, turned[None])
    assert only_turned["torsion_demand_Nm"] == pytest.approx(0.0, abs=1e-12)
    # pads 3 cm apart across the closing axis: a couple that turns the object
    off = [_patch("a", 20.0, (0.0, -0.01, 0.03), 0.005), _patch("b", 20.0, (0.0, 0.01, 0.0), 0.004)]
    assert grip_report(off, np.eye(4), X_GO, com_O, m, mu, np.eye(4)[None])["cop_misalignment_m"] == \
        pytest.approx(0.03)
    # no patch: no capacity, an infinite demand ratio, not a division error
    none = grip_report([], np.eye(4), X_GO, com_O, m, mu, np.eye(4)[None])
    assert none["torsion_capacity_Nm"] == 0.0 and none["torsion_demand_ratio"] == float("inf")


def test_intended_windows_map_phase_to_time():
    from jfto_drake.sim.run import intended_windows

    phase = np.array([0.0, 0.5, 1.0])
    t = np.array([2.0, 4.0, 8.0])
    w = intended_windows([{"fixture": "foam_block", "start": 0.25, "end": 0.75},
                          {"fixture": "nail", "start": 0.9, "end": 1.0}], phase, t, margin_s=0.1)
    assert w["foam_block"] == [pytest.approx((3.0 - 0.1, 6.0 + 0.1))]
    assert w["nail"] == [(pytest.approx(7.2 - 0.1), float("inf"))]  # to the end: through the hold
    assert intended_windows([{"fixture": "x", "start": 0.0, "end": 0.5}], phase, t)["x"][0] == \
        pytest.approx((2.0 - 3.0, 4.0 + 3.0))  # default margin: the mean waypoint interval (3 s)
    with pytest.raises(ValueError, match="non-decreasing"):
        intended_windows([{"fixture": "x", "start": 0.0, "end": 0.5}], phase[::-1], t)
    assert intended_windows([], phase[::-1], t) == {}  # nothing to place: the phase is not needed
    # a contact detected against the scene cloud ("scene") is allowed on the geometry built from that cloud
    w = intended_windows([{"fixture": "scene", "start": 0.5, "end": 1.0}], phase, t, margin_s=0.1)
    assert w["scene"] == w["scene_fixture"] == [(pytest.approx(3.9), float("inf"))]


def test_soft_fixture_is_compliant_with_its_modulus():
    """The foam block of an intended contact is compliant hydroelastic at the configured
    modulus; a fixture not named soft stays rigid."""
    from test_sim_standin import get_piper

    from jfto_drake.data.mesh import box
    from jfto_drake.sim.config import SimCfg
    from jfto_drake.bench.selfplan import box_points_O
    from jfto_drake.sim.world import build_world

    X_WO = np.eye(4)
    X_WO[:3, 3] = [0.3, 0.0, 0.05]
    fixtures = [("table", *box((1.0, 1.0, 0.04), (0.3, 0.0, -0.02))),
                ("foam_block", *box((0.1, 0.2, 0.2), (0.6, 0.0, 0.1))),
                ("wood_block", *box((0.1, 0.2, 0.1), (0.3, 0.4, 0.05)))]
    w = build_world(get_piper(), box_points_O(), X_WO, None, SimCfg(), fixtures_W=fixtures,
                    soft_fixtures={"foam_block": 5e4})
    assert w.soft_fixtures == {"foam_block": 5e4}
    inspector = w.scene_graph.model_inspector()
    seen = {}
    for gid in inspector.GetAllGeometryIds():
        name = inspector.GetName(gid)
        props = inspector.GetProximityProperties(gid)
        if props is None or not any(name.startswith(n) for n in ("foam_block", "wood_block")):
            continue
        seen[name.rsplit("_", 1)[0]] = (props.GetProperty("hydroelastic", "hydroelastic_modulus")
                                        if props.HasProperty("hydroelastic", "hydroelastic_modulus") else None)
    assert seen["foam_block"] == pytest.approx(5e4)
    assert seen["wood_block"] is None  # rigid hydroelastic: no modulus


def test_narrow_tube_pieces_leave_the_bore_open():
    """A 100 mm tube of bore radius 13 mm and wall 3 mm (the solder holder's): fixed 2.5 cm
    patches reach ~8 mm into the bore; with the sagitta limit no piece covers a point 8 mm
    from the axis, and the pieces still cover the wall (hull volume >= 0.9 x the wall's)."""
    from scipy.spatial import ConvexHull

    from jfto_drake.data.mesh import revolve
    from jfto_drake.sim.object_shape import convex_hull, convex_pieces, mesh_volume

    V, F = revolve(np.array([[0.016, -0.05], [0.016, 0.05], [0.013, 0.05], [0.013, -0.05]]), n_seg=20,
                   cap_bottom=False, cap_top=False)
    wall = abs(mesh_volume(V, F))
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    probe = np.array([[0.008 * np.cos(a), 0.008 * np.sin(a), z] for a in ang for z in (-0.03, 0.0, 0.03)])

    def covered(pieces) -> int:
        return sum(int(np.any(np.all(probe @ (eq := ConvexHull(P).equations)[:, :3].T + eq[:, 3] < 0, axis=1)))
                   for P in pieces)

    coarse = convex_pieces(V, F, 0.025, max_sagitta_m=None)
    fine = convex_pieces(V, F, 0.025, max_sagitta_m=0.002)
    assert covered(coarse) > 0          # the planted fault the limit removes
    assert covered(fine) == 0
    assert sum(mesh_volume(*convex_hull(P)) for P in fine) > 0.9 * wall


def test_pad_footprint_sees_tilt_and_offset():
    """A 40 mm-wide box (along y_G) shifted 3 mm along y_G: the pads first meet it at +23 and
    -17 mm, the middle is 3 mm off G, both faces flush (tilt 0, the whole footprint within
    0.5 mm). Turned 5 deg about z_G, the faces are tilted 5 deg to the pads."""
    from jfto_drake.data.mesh import box
    from jfto_drake.sim.grip import pad_footprint_geometry

    V, F = box((0.10, 0.04, 0.10), (0.0, 0.003, 0.0))
    g = pad_footprint_geometry(V, F, np.eye(4))
    assert g["+y"]["first_contact_y_m"] == pytest.approx(0.023, abs=1e-6)
    assert g["-y"]["first_contact_y_m"] == pytest.approx(-0.017, abs=1e-6)
    assert g["centring_offset_m"] == pytest.approx(0.003, abs=1e-6)
    assert g["+y"]["tilt_deg"] == pytest.approx(0.0, abs=0.01) and g["+y"]["flush_fraction"] == 1.0
    c, s_ = np.cos(np.deg2rad(5.0)), np.sin(np.deg2rad(5.0))
    X_OG = np.eye(4)
    X_OG[:3, :3] = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    t = pad_footprint_geometry(V, F, X_OG)
    assert t["+y"]["tilt_deg"] == pytest.approx(5.0, abs=0.05)
    assert t["-y"]["tilt_deg"] == pytest.approx(5.0, abs=0.05)
    assert t["+y"]["flush_fraction"] < 0.5


def test_holding_margin_closed_form():
    """The heaviest object the grasp holds: 2 mu F / g along the pads; about the closing axis
    mu F (s1 + s2) against the weight's torque per kg, which at F per pad is grip_report's
    mass at the torsion limit; the smaller binds."""
    from jfto_drake.sim.grip import holding_margin

    m, mu, F = 0.2, 0.8, 20.0
    free = holding_margin(m, F, mu)
    assert free["max_mass_shear_kg"] == pytest.approx(2 * 0.8 * 20.0 / 9.81) == pytest.approx(3.2620, abs=1e-4)
    assert free["max_mass_torsion_kg"] is None and free["binding"] == "shear"
    assert free["margin"] == pytest.approx(free["max_mass_shear_kg"] / m)
    pads = [_patch("a", F, (0.0, -0.01, 0.0), 0.005), _patch("b", F, (0.0, 0.01, 0.0), 0.004)]
    com_O = np.array([0.1, 0.0, 0.0])          # 10 cm lever, x_G horizontal: torque m g 0.1
    r = grip_report(pads, np.eye(4), np.eye(4), com_O, m, mu, np.eye(4)[None])
    h = holding_margin(m, F, mu, r)
    want = mu * F * (0.005 + 0.004) / (9.81 * 0.1)            # 0.1468 kg
    assert h["max_mass_torsion_kg"] == pytest.approx(want, rel=1e-9) == pytest.approx(0.14679, abs=1e-5)
    assert h["max_mass_torsion_kg"] == pytest.approx(r["mass_at_torsion_limit_kg"], rel=1e-9)
    assert h["binding"] == "torsion" and h["max_mass_kg"] == h["max_mass_torsion_kg"]
    assert h["margin"] == pytest.approx(want / m) and h["margin"] < 1.0   # 0.2 kg is too heavy for this grip
    # twice the grip force holds twice the mass either way (both limits are linear in F)
    h2 = holding_margin(m, 2 * F, mu, r)
    assert h2["max_mass_torsion_kg"] == pytest.approx(2 * want) and h2["max_mass_shear_kg"] == pytest.approx(
        2 * free["max_mass_shear_kg"])
    with pytest.raises(ValueError, match="mass > 0"):
        holding_margin(0.0, F, mu)


def test_object_mass_inertia_and_friction_reach_the_simulated_body():
    """The task's mass, inertia and friction (else SimCfg's defaults, each with its source;
    --mass over the task's) are the free body's in the built world."""
    from test_sim_standin import get_piper

    from jfto_drake.data.demoset import DemoSet, Demonstration, TaskMetadata
    from jfto_drake.errors import JftoError
    from jfto_drake.sim.config import SimCfg
    from jfto_drake.sim.job import object_physics
    from jfto_drake.bench.selfplan import box_points_O
    from jfto_drake.sim.world import build_world

    X = np.repeat(np.eye(4)[None], 3, axis=0)
    X[:, :3, 3] = [0.3, 0.0, 0.05]
    table = np.c_[np.random.default_rng(0).uniform(0.1, 0.5, (300, 2)), np.zeros(300)]
    I = np.diag([3.0e-4, 2.5e-4, 1.0e-4])
    meta = TaskMetadata(name="box", object_mass_kg=0.6, object_inertia_kg_m2=I, object_friction=0.7)
    demos = DemoSet([Demonstration(np.linspace(0, 1, 3), X)], box_points_O(), table, metadata=meta)
    cfg, ph = object_physics(demos, SimCfg())
    assert (cfg.object_mass_kg, cfg.friction, ph["mass_source"], ph["friction_source"]) == \
        (0.6, 0.7, "task.json object_mass_kg", "task.json object_friction")
    w = build_world(get_piper(), box_points_O(), X[0], table, cfg)
    M = w.object_body.default_spatial_inertia()
    assert M.get_mass() == pytest.approx(0.6)
    com = np.asarray(M.get_com()).ravel()
    I_com = M.Shift(com).CalcRotationalInertia().CopyToFullMatrix3()   # about the centre of mass
    np.testing.assert_allclose(I_com, I, rtol=1e-9, atol=1e-12)
    cfg2, ph2 = object_physics(demos, SimCfg(), mass_kg=1.2)         # --mass scales the given inertia
    assert cfg2.object_mass_kg == 1.2 and ph2["mass_source"] == "--mass"
    np.testing.assert_allclose(cfg2.object_inertia_kg_m2, 2 * I)
    plain = DemoSet([Demonstration(np.linspace(0, 1, 3), X)], box_points_O(), table)
    cfg3, ph3 = object_physics(plain, SimCfg())
    assert cfg3.object_mass_kg == 0.2 and ph3["mass_source"].startswith("the default, SimCfg.object_mass_kg")
    assert cfg3.friction == 1.0 and cfg3.object_inertia_kg_m2 is None
    with pytest.raises(JftoError, match="--mass must be a positive mass in kg"):
        object_physics(plain, SimCfg(), mass_kg=-1.0)
