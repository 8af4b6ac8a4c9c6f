"""The simulated world: the Piper, the object as a free body, the table and fixtures.

``build_world`` returns a :class:`World` holding a *discrete* MultibodyPlant (SAP) with

- the Piper from ``piper.add_to_plant`` (joint damping, torque-limited PD actuators
  on the six arm joints and both fingers; the finger actuators saturate at the grip
  force, so "close the fingers with a set force" is exact; a coupler constraint keeps
  the two fingers symmetric about G, as the gripper's single drive does: two
  independent saturated fingers let the held object drift along the closing axis
  under any force along it);
- the object as a free body: mass ``cfg.object_mass_kg``, inertia of its closed mesh
  (else its convex hull) at uniform density, or ``cfg.object_inertia_kg_m2``; collision
  shape: the convex pieces of its mesh (``object_shape.convex_pieces``: one per convex part, wall patches of thin
  shells), rigid hydroelastic against the compliant finger pads and table;
- the static scene: with ``fixtures_W`` (``fixtures.task_fixtures``: the benchmark
  task's own fixture meshes) the table and each fixture as convex pieces, a fixture
  that cuts into the object's start pose lowered until it only touches it (recorded in
  ``World.lowered_fixtures``), a fixture of soft material that the task's tool goes into
  (the drill's foam) compliant hydroelastic; otherwise the table (top at z = 0 of W where the scene
  has one), a support box under the object where it starts above the table, and the
  other fixtures of the scene cloud as point-contact boxes (voxels of
  ``cfg.scene_voxel_m``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jfto_drake.errors import JftoError
from jfto_drake.sim.config import SimCfg
from jfto_drake.sim.object_shape import convex_hull, convex_pieces, mesh_volume

# The robot model's effort limits (models/piper/piper.urdf), used when its actuators are absent.
DEFAULT_TORQUE_LIMIT_NM = (10.0, 10.0, 10.0, 3.0, 3.0, 3.0)


class SimSetupError(JftoError):
    """The world cannot be built from the given robot, object or scene."""


@dataclass
class World:
    """Handles into the built plant. Geometry ids are SceneGraph GeometryIds."""

    builder: Any
    plant: Any
    scene_graph: Any
    model: Any
    object_body: Any
    arm_joints: list
    finger_joints: list
    actuators: list                       # JointActuator, in the model's actuator order
    torque_limit: np.ndarray              # (6,) N m
    finger_bodies: set = field(default_factory=set)        # BodyIndex
    support_geometries: set = field(default_factory=set)   # GeometryId (table, support box)
    fixture_geometries: set = field(default_factory=set)   # GeometryId (scene voxels)
    hull_vertices_O: np.ndarray | None = None
    piece_equations_O: list = field(default_factory=list)  # per convex piece: (F, 4) hull planes in O
    lowered_fixtures: dict = field(default_factory=dict)   # fixture piece -> m it was lowered by
    soft_fixtures: dict = field(default_factory=dict)      # fixture name -> hydroelastic modulus (Pa)


def convex_hull_O(points_O: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull (V (n, 3), F (m, 3) outward-oriented triangles) of points (N, 3) in O."""
    p = np.asarray(points_O, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 4:
        raise SimSetupError(f"the object needs at least 4 points (N, 3) for its hull, got {p.shape}")
    return convex_hull(p)


def _obj_text(V: np.ndarray, F: np.ndarray) -> str:
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in V]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    return "\n".join(lines) + "\n"


def hull_volume(V: np.ndarray, F: np.ndarray) -> float:
    """Volume (m^3) of a closed, outward-oriented triangle mesh."""
    return abs(mesh_volume(V, F))


def _compliant(cfg: SimCfg, mu: float, modulus: float | None = None):
    from pydrake.geometry import AddCompliantHydroelasticProperties, AddContactMaterial, ProximityProperties
    from pydrake.multibody.plant import CoulombFriction

    props = ProximityProperties()
    AddCompliantHydroelasticProperties(cfg.resolution_hint_m, modulus or cfg.hydroelastic_modulus_Pa, props)
    AddContactMaterial(cfg.hunt_crossley_dissipation, None, CoulombFriction(mu, mu), props)
    return props


def _rigid(cfg: SimCfg, mu: float):
    from pydrake.geometry import AddContactMaterial, AddRigidHydroelasticProperties, ProximityProperties
    from pydrake.multibody.plant import CoulombFriction

    props = ProximityProperties()
    AddRigidHydroelasticProperties(cfg.resolution_hint_m, props)
    AddContactMaterial(cfg.hunt_crossley_dissipation, None, CoulombFriction(mu, mu), props)
    return props


def _point(mu: float):
    from pydrake.geometry import AddContactMaterial, ProximityProperties
    from pydrake.multibody.plant import CoulombFriction

    props = ProximityProperties()
    AddContactMaterial(None, None, CoulombFriction(mu, mu), props)
    return props


def scene_boxes(scene_points_W: np.ndarray, voxel: float, keep_out: list[tuple[np.ndarray, float]],
                max_boxes: int) -> np.ndarray:
    """Centroids (K, 3) of the points in each occupied voxel of the scene cloud above the table
    (z > 8 mm; the table's noise is ~1 mm). A box of the voxel's size at each centroid
    over-covers the surface by at most about half a voxel.

    ``keep_out``: (centre (3,), radius) balls whose voxels are dropped (the robot's base,
    the object's start). At most ``max_boxes``, the most populated first.
    """
    p = np.asarray(scene_points_W, dtype=float).reshape(-1, 3)
    p = p[p[:, 2] > 0.008]
    for c, r in keep_out:
        p = p[np.linalg.norm(p - c, axis=1) > r]
    if voxel <= 0 or len(p) == 0:
        return np.zeros((0, 3))
    keys, inverse, counts = np.unique(np.floor(p / voxel).astype(np.int64), axis=0, return_inverse=True,
                                      return_counts=True)
    centroids = np.zeros((len(keys), 3))
    np.add.at(centroids, inverse.reshape(-1), p)
    centroids /= counts[:, None]
    return centroids[np.argsort(-counts, kind="stable")][:max_boxes]


def _object_inertia(V_O: np.ndarray, F_O: np.ndarray | None, mass: float, V_hull: np.ndarray,
                    F_hull: np.ndarray, inertia_kg_m2=None):
    """Spatial inertia about O of the object of total ``mass`` (kg): at uniform density
    from its closed mesh when faces are given (a hollow cup is a shell), else its hull;
    ``inertia_kg_m2`` (3, 3), about the centre of mass in O's axes, replaces the rotational
    part (the centre of mass stays the uniform-density one)."""
    from pydrake.geometry import SurfaceTriangle, TriangleSurfaceMesh
    from pydrake.multibody.tree import CalcSpatialInertia, RotationalInertia, SpatialInertia

    V, F = (V_hull, F_hull)
    if F_O is not None and mesh_volume(V_O, F_O) > 1e-8:
        V, F = np.asarray(V_O, dtype=float), np.asarray(F_O)
    vol = mesh_volume(V, F)
    mesh = TriangleSurfaceMesh([SurfaceTriangle(int(a), int(b), int(c)) for a, b, c in F], [v for v in V])
    M = CalcSpatialInertia(mesh, mass / vol)
    if inertia_kg_m2 is None:
        return M
    I = np.asarray(inertia_kg_m2, dtype=float)
    return SpatialInertia.MakeFromCentralInertia(mass, np.asarray(M.get_com()).ravel(),
                                                 RotationalInertia(I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]))


def _surface_samples_W(V_O: np.ndarray, F_O: np.ndarray | None, X_WO: np.ndarray, n: int = 20000) -> np.ndarray:
    """(n, 3) points on the object's surface (its vertices without faces) at pose X_WO."""
    V_O = np.asarray(V_O, dtype=float)
    if F_O is not None:
        from jfto_drake.data.mesh import sample_surface

        V_O = np.vstack([V_O, sample_surface(V_O, np.asarray(F_O), n, np.random.default_rng(0))])
    X = np.asarray(X_WO, dtype=float)
    return V_O @ X[:3, :3].T + X[:3, 3]


def _clearing_drop(P_W: np.ndarray, p_WS: np.ndarray, tol: float = 0.001, max_drop: float = 0.05) -> float:
    """How far (m, 1 mm steps) the convex piece with vertices P_W must move down so that no
    point of p_WS is more than ``tol`` inside it; 0 when none is. Raises past ``max_drop``."""
    from scipy.spatial import ConvexHull

    P_W = np.asarray(P_W, dtype=float)
    lo, hi = P_W.min(0) - tol, P_W.max(0) + tol
    lo[2] -= max_drop
    p_WS = p_WS[np.all((p_WS >= lo) & (p_WS <= hi), axis=1)]   # only points the piece can reach
    if len(p_WS) == 0:
        return 0.0
    eq = ConvexHull(P_W).equations
    for dz in np.arange(0.0, max_drop + 1e-9, 0.001):
        q = p_WS + np.array([0.0, 0.0, dz])     # moving the piece down = the points up
        if not np.any(np.max(q @ eq[:, :3].T + eq[:, 3], axis=1) < -tol):
            return float(dz)
    raise SimSetupError(f"a scene fixture cuts more than {max_drop} m into the object's start pose")


def build_world(piper: Any, object_points_O: np.ndarray, X_WO0: np.ndarray,
                scene_points_W: np.ndarray | None, cfg: SimCfg, object_faces_O: np.ndarray | None = None,
                fixtures_W: list | None = None, soft_fixtures: dict | None = None) -> World:
    """Build the plant (not yet finalized into a diagram: the caller adds the controller).

    The object's collision shape: with ``object_faces_O`` (the mesh's triangles, and
    ``object_points_O`` its vertices), rigid-hydroelastic convex pieces of the mesh
    (``object_shape.convex_pieces``: one per convex part, patches of concave shells), so
    the fingers touch the real surface; mass and inertia from the closed mesh. Without
    faces, the convex hull of the points (fatter than a non-convex object).

    ``fixtures_W``: [(name, V (n, 3) in W, F)] meshes of the static scene (``fixtures.py``);
    each becomes convex pieces on the world body (the table compliant, the rest rigid
    hydroelastic: object-on-fixture falls back to point contact), and those the object touches
    (within 3 mm) at ``X_WO0`` count as its support. None: the table, a support box under
    the object and voxel boxes from ``scene_points_W``.

    ``soft_fixtures``: {fixture name: hydroelastic modulus (Pa)}: those fixtures are
    compliant hydroelastic (a soft material the tool goes into, ``SimCfg.soft_fixture_modulus_Pa``).
    """
    from pydrake.geometry import Box, Convex, InMemoryMesh, RoleAssign
    from pydrake.common import MemoryFile
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.multibody.tree import PdControllerGains
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=cfg.time_step_s, discrete_contact_approximation="sap",
                             contact_model="hydroelastic_with_fallback"), builder)
    model = piper.add_to_plant(plant)
    arm = [plant.GetJointByName(n, model) for n in piper.arm_joint_names]
    arm_idx = [j.index() for j in arm]
    fingers = [plant.get_joint(j) for j in plant.GetJointIndices(model)
               if plant.get_joint(j).type_name() == "prismatic" and j not in arm_idx]
    if len(fingers) != 2:
        raise SimSetupError(f"expected two prismatic finger joints in the robot model, found {len(fingers)}")
    for j in arm:
        j.set_default_damping(cfg.arm_damping)
    for j in fingers:
        j.set_default_damping(cfg.finger_damping)
    if cfg.couple_fingers:  # the Piper's fingers are driven together: q_a = rho q_b, symmetric about G
        sign = [-1.0 if float(j.position_upper_limits()[0]) <= 0.0 else 1.0 for j in fingers]
        plant.AddCouplerConstraint(fingers[0], fingers[1], sign[0] / sign[1], 0.0)

    existing = {plant.get_joint_actuator(a).joint().index(): plant.get_joint_actuator(a)
                for a in plant.GetJointActuatorIndices(model)}
    if cfg.torque_limit_Nm is not None:
        tau_max = np.asarray(cfg.torque_limit_Nm, dtype=float)
    else:
        tau_max = np.array([existing[j.index()].effort_limit() if j.index() in existing
                            and np.isfinite(existing[j.index()].effort_limit())
                            else DEFAULT_TORQUE_LIMIT_NM[k] for k, j in enumerate(arm)])
    kp, kd = np.asarray(cfg.kp_arm, float), np.asarray(cfg.kd_arm, float)
    for k, j in enumerate(arm):
        act = existing.get(j.index()) or plant.AddJointActuator(f"{j.name()}_actuator", j, float(tau_max[k]))
        act.set_effort_limit(float(tau_max[k]))
        act.set_controller_gains(PdControllerGains(p=float(kp[k]), d=float(kd[k])))
    for j in fingers:
        act = existing.get(j.index()) or plant.AddJointActuator(f"{j.name()}_actuator", j, cfg.grip_force_N)
        act.set_effort_limit(cfg.grip_force_N)
        act.set_controller_gains(PdControllerGains(p=cfg.kp_finger, d=cfg.kd_finger))

    # The object: a free body whose collision shape is a set of convex pieces (object_shape.py).
    pieces = convex_pieces(object_points_O, object_faces_O, cfg.piece_size_m, max_sagitta_m=cfg.max_sagitta_m) \
        if cfg.convex_pieces else \
        [np.asarray(object_points_O, dtype=float)]
    V, F = convex_hull_O(object_points_O)
    vol = hull_volume(V, F)
    if vol < 1e-8:
        raise SimSetupError(f"the object's hull has volume {vol:.3g} m^3: a flat or degenerate cloud")
    obj_model = plant.AddModelInstance("object")
    M_BBo = _object_inertia(object_points_O, object_faces_O, cfg.object_mass_kg, V, F, cfg.object_inertia_kg_m2)
    body = plant.AddRigidBody("object", obj_model, M_BBo)
    hull_equations = []
    from scipy.spatial import ConvexHull

    for k, P in enumerate(pieces):
        Vk, Fk = convex_hull_O(P)
        shape = Convex(InMemoryMesh(mesh_file=MemoryFile(_obj_text(Vk, Fk), ".obj", f"object_piece_{k}")))
        props = _rigid(cfg, cfg.friction) if len(pieces) > 1 else _compliant(cfg, cfg.friction)
        plant.RegisterCollisionGeometry(body, RigidTransform(), shape, f"object_collision_{k}", props)
        hull_equations.append(ConvexHull(Vk).equations)
    if object_faces_O is not None:
        from pydrake.geometry import Mesh as DrakeMesh

        visual = DrakeMesh(InMemoryMesh(mesh_file=MemoryFile(_obj_text(np.asarray(object_points_O, float),
                                                                        np.asarray(object_faces_O)), ".obj",
                                                             "object_mesh")))
    else:
        visual = Convex(InMemoryMesh(mesh_file=MemoryFile(_obj_text(V, F), ".obj", "object_hull")))
    plant.RegisterVisualGeometry(body, RigidTransform(), visual, "object_visual", np.array([0.1, 0.45, 0.95, 1.0]))

    world = plant.world_body()
    supports, fixtures = set(), set()
    X_WO0 = np.asarray(X_WO0, dtype=float)
    p_WV = V @ X_WO0[:3, :3].T + X_WO0[:3, 3]
    z_low = float(p_WV[:, 2].min())
    has_table = scene_points_W is not None and np.any(np.abs(np.asarray(scene_points_W)[:, 2]) < 0.005)
    lowered: dict[str, float] = {}
    soft = {k: float(v) for k, v in (soft_fixtures or {}).items()}
    if fixtures_W is not None:
        p_WS = _surface_samples_W(object_points_O, object_faces_O, X_WO0)
        for name, Vf, Ff in fixtures_W:
            for k, P in enumerate(convex_pieces(Vf, Ff, cfg.piece_size_m, max_sagitta_m=cfg.max_sagitta_m)):
                dz = _clearing_drop(P, p_WS)
                if dz > 0.0:  # the fixture cuts into the object's start pose: lower it until they touch
                    P = P - np.array([0.0, 0.0, dz])
                    lowered[f"{name}_{k}"] = dz
                Vk, Fk = convex_hull_O(P)
                shape = Convex(InMemoryMesh(mesh_file=MemoryFile(_obj_text(Vk, Fk), ".obj", f"{name}_{k}")))
                props = _compliant(cfg, cfg.support_friction, 1e7) if name == "table" else \
                    _compliant(cfg, cfg.support_friction, soft[name]) if name in soft else \
                    _rigid(cfg, cfg.support_friction)
                gid = plant.RegisterCollisionGeometry(world, RigidTransform(), shape, f"{name}_{k}", props)
                eq = ConvexHull(Vk).equations
                touching = np.any(np.max(p_WS @ eq[:, :3].T + eq[:, 3], axis=1) < 0.003)
                (supports if name == "table" or touching else fixtures).add(gid)
    elif has_table or z_low < 0.005:
        gid = plant.RegisterCollisionGeometry(world, RigidTransform([0.35, 0.0, -0.025]), Box(1.6, 1.6, 0.05),
                                              "table", _compliant(cfg, cfg.support_friction, 1e7))
        supports.add(gid)
    if fixtures_W is None and z_low >= 0.005:
        lo, hi = p_WV[:, :2].min(0) - 0.02, p_WV[:, :2].max(0) + 0.02
        c = np.r_[(lo + hi) / 2, z_low - 0.01]
        gid = plant.RegisterCollisionGeometry(world, RigidTransform(c), Box(*(hi - lo), 0.02), "support",
                                              _compliant(cfg, cfg.support_friction, 1e7))
        supports.add(gid)
    if fixtures_W is None and scene_points_W is not None and cfg.scene_voxel_m > 0:
        r_obj = float(np.linalg.norm(p_WV - p_WV.mean(0), axis=1).max())
        keep_out = [(np.array([0.0, 0.0, 0.06]), 0.12), (p_WV.mean(0), r_obj + cfg.scene_voxel_m)]
        for i, c in enumerate(scene_boxes(scene_points_W, cfg.scene_voxel_m, keep_out, cfg.max_scene_boxes)):
            s = cfg.scene_voxel_m
            fixtures.add(plant.RegisterCollisionGeometry(world, RigidTransform(c), Box(s, s, s), f"scene_{i:04d}",
                                                         _point(cfg.support_friction)))

    plant.Finalize()
    # Finger pads: compliant hydroelastic with the pad friction (a patch resists torsion).
    finger_bodies = {j.child_body().index() for j in fingers}
    for b in finger_bodies:
        for gid in plant.GetCollisionGeometriesForBody(plant.get_body(b)):
            scene_graph.AssignRole(plant.get_source_id(), gid, _compliant(cfg, cfg.friction), RoleAssign.kReplace)
    actuators = [plant.get_joint_actuator(a) for a in plant.GetJointActuatorIndices(model)]
    return World(builder, plant, scene_graph, model, body, arm, fingers, actuators, tau_max,
                 finger_bodies, supports, fixtures, V, hull_equations, lowered,
                 {k: v for k, v in soft.items() if fixtures_W is not None and any(n == k for n, _, _ in fixtures_W)})
