"""Verification of a joint trajectory, independent of the optimiser's distance field.

The scene becomes Drake geometry: the :class:`HeightmapSolid` of the scene cloud (the
same "solid below what the cameras saw" reading the fields use), merged into a few
anchored ``Box`` shapes. The Piper brings its own collision primitives
(``Piper.add_to_plant``: parent-child links and the two fingers are filtered by the
model). The carried object is a free body whose collision geometry is its cloud
split into ``object_clusters`` k-means clusters, each the convex hull of its points
thickened by ``object_thickness`` along the cluster's thinnest axis (few convex
shapes keep the broadphase fast; hulls of local patches follow a concave object far
better than one hull), placed at ``X_WO = X_WG(q) inv(X_OG)`` at every checked
configuration.

The path is interpolated linearly in joint space, ``interp`` configurations per
segment, and at each one SceneGraph's ``ComputeSignedDistancePairwiseClosestPoints``
gives every pair closer than ``query_distance``. Pairs are sorted into

* ``scene``: robot link or object vs scene box,
* ``self``: robot link vs robot link (adjacent pairs filtered by the model),
* ``object_robot``: object vs a robot link other than the palm and the fingers.

Expected contacts: ``base_link`` (standing on the table) never meets the scene (filtered);
object vs palm/fingers is filtered (the grasp); the object resting on its support at
the start (lift-off, below).

Lift-off: at waypoint 0 the carried object is at the demonstrated initial pose, on its
support, and the box scene (a 1 cm height map, tops rounded up) can overlap it by up
to a few cm. The object-vs-scene signed distance ``d_0`` at dense index 0 is the
expected start contact. The lift-off window is the cost's
(:mod:`jfto_drake.collision.windows`, one definition): with
``n = liftoff_waypoints(liftoff_phase, T+1) = ceil(liftoff_phase * (T+1))`` the
verification tolerates, at every dense configuration with path coordinate ``s < n``,
object-vs-scene contacts with ``d >= d_0 - support_tolerance`` when ``d_0 < min_clearance``
(the object started in contact; a start clear of the scene tolerates nothing). Deeper
than that in the window, or any ``d < min_clearance`` after it, is a collision.
``liftoff_phase`` is the task's (``windows``) or ``SceneVerifyCfg.liftoff_fraction``.
Tolerated contacts are left out of ``min_clearance_m`` and reported in
``VerificationResult.lift_off``.

Contact phases (``windows.contacts``, e.g. the drill bit in the foam): at a dense
configuration whose phase ``s / T`` lies in a contact interval, an object-vs-scene pair
is tolerated when its distance is ``>= -(D + tolerance)``, D the deepest penetration
of the object into the scene boxes at the demonstrated poses of the interval (Drake's
signed distance, :meth:`SceneVerifier.demonstrated_depth`), and the pair's witness
point on the object is within ``radius_m`` (3 cm) of where that point of the object is
in a demonstration at that phase. Reported per contact phase in
``VerificationResult.contacts``.

The Drake diagram of a (robot, scene, object) is built once and cached; each call
reuses the context.
"""
from __future__ import annotations

import copy
import hashlib
from dataclasses import asdict, dataclass, field

import numpy as np

from jfto_drake.collision.windows import LIFTOFF_FRACTION, CollisionWindows, ContactPhase, liftoff_waypoints
from jfto_drake.collision.solid import HeightmapSolid, SceneCloudError, check_points

GRIPPER_LINKS = ("link6", "link7", "link8")


@dataclass
class SceneVerifyCfg:
    """Settings of the verification (one place for the defaults).

    Attributes:
        interp: configurations per waypoint segment (10: a 64-waypoint plan is 631 checks).
        min_clearance: required scene clearance, m (0: touching is a collision).
        min_self_distance: required distance between non-adjacent links, m.
        query_distance: pairs farther than this are not reported, m; a path with no pair
            reports ``min_clearance_m = query_distance`` and ``clearance_capped = True``.
            Drake computes an exact signed distance for every pair within it, which is
            most of the time: 2 cm (twice the default margin) keeps a 64x10 check fast.
        cell: height-map cell of the scene solid, m.
        fill_depth: columns reach this far below the lowest scene point, m.
        object_clusters: convex pieces of the carried object (k-means clusters of its cloud).
        object_thickness: each piece is thickened by this along its thinnest axis, m
            (so a flat patch is a valid convex shape; conservative by this much).
        exclude_scene_links: links never checked against the scene.
        liftoff_fraction: lift-off window as a fraction of the waypoints (the cost's
            ``CollisionCfg.liftoff_fraction``; window ``s < liftoff_waypoints(...)``),
            used when ``verify`` gets no ``windows``.
        support_tolerance: during lift-off, how much deeper than at dense index 0 the
            object may go into the scene, m.
    """

    interp: int = 10
    min_clearance: float = 0.0
    min_self_distance: float = 0.0
    query_distance: float = 0.02
    cell: float = 0.01
    fill_depth: float = 0.3
    object_clusters: int = 16
    object_thickness: float = 0.002
    exclude_scene_links: tuple[str, ...] = ("base_link",)
    liftoff_fraction: float = LIFTOFF_FRACTION
    support_tolerance: float = 0.002


@dataclass
class Contact:
    """One closest pair: kind, the two bodies, signed distance (m), where on the path."""

    kind: str
    body_A: str
    body_B: str
    distance_m: float
    dense_index: int
    waypoint: float  # position on the path in waypoint units (2.5 = halfway from 2 to 3)


@dataclass
class VerificationResult:
    """Outcome of :func:`verify_trajectory` (``collision_free`` is what ``success`` rests on)."""

    collision_free: bool
    min_clearance_m: float
    min_self_distance_m: float
    min_object_robot_distance_m: float
    clearance_capped: bool
    worst_scene: Contact | None
    worst_self: Contact | None
    collisions: list[Contact] = field(default_factory=list)  # first contact of every colliding body pair
    n_configurations: int = 0
    scene_geometry: dict = field(default_factory=dict)
    # what lift-off tolerated: window_waypoints n (window s < n, waypoint units),
    # start_distance_m d_0 (object-scene signed distance at dense index 0, None when
    # farther than query_distance), start_depth_m max(0, -d_0), tolerated_to_m (the
    # deepest accepted signed distance, None when nothing is tolerated),
    # n_tolerated (dense configurations with a tolerated contact), deepest_tolerated_m.
    lift_off: dict = field(default_factory=dict)
    # per contact phase of the windows given: fixture, start, end, radius_m, tolerance_m,
    # demo_depth_m (deepest demonstrated penetration, Drake geometry), tolerated_to_m
    # (-(demo_depth + tolerance)), dense_range (first/last dense index in the interval),
    # n_tolerated (tolerated object-scene pairs), deepest_tolerated_m.
    contacts: list = field(default_factory=list)
    # the scene clearance without the carried object's resting contact: object-vs-scene
    # pairs in the lift-off window left out when the object starts on its support (within
    # ``support_tolerance`` of touching at dense index 0); what the arm and the moving
    # object keep. ``query_distance`` (capped) when nothing else comes that close.
    min_clearance_excl_rest_m: float = float("nan")
    worst_scene_excl_rest: Contact | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def convex_pieces(points_O: np.ndarray, k: int, thickness: float) -> list:
    """Drake ``Convex`` shapes: hulls of ``k`` k-means clusters of points_O (N, 3), m.

    Each cluster is thickened by +-thickness/2 along its thinnest principal axis, so
    planar patches give valid hulls.
    """
    from pydrake.common import MemoryFile
    from pydrake.geometry import Convex, InMemoryMesh
    from scipy.cluster.vq import kmeans2

    p = np.asarray(points_O, dtype=np.float64)
    k = max(1, min(int(k), len(p)))
    if k > 1:
        _, label = kmeans2(p, k, seed=0, minit="++")
    else:
        label = np.zeros(len(p), dtype=int)
    shapes = []
    for c in range(k):
        q = p[label == c]
        if len(q) == 0:
            continue
        mu = q.mean(axis=0)
        _, _, Vt = np.linalg.svd(q - mu, full_matrices=False) if len(q) > 1 else (None, None, np.eye(3))
        n = Vt[-1] if Vt.shape[0] == 3 else np.cross(*Vt[:2]) if Vt.shape[0] == 2 else np.array([0.0, 0.0, 1.0])
        n = n / max(np.linalg.norm(n), 1e-12)
        pts = np.concatenate([q + 0.5 * thickness * n, q - 0.5 * thickness * n])
        if len(q) < 4:  # too few for a 3-D hull: a small box around them
            pts = np.concatenate([pts] + [q + 0.5 * thickness * np.array(s) for s in np.ndindex(2, 2, 2)])
        obj = "".join(f"v {a:.9g} {b:.9g} {z:.9g}\n" for a, b, z in pts)
        shapes.append(Convex(InMemoryMesh(mesh_file=MemoryFile(obj, ".obj", f"object_piece_{c}"))))
    return shapes


def _digest(*arrays) -> str:  # noqa: ANN002
    h = hashlib.sha1()
    for a in arrays:
        if a is None:
            h.update(b"none")
        else:
            a = np.ascontiguousarray(a, dtype=np.float64)
            h.update(str(a.shape).encode())
            h.update(a.tobytes())
    return h.hexdigest()


class SceneVerifier:
    """A Drake diagram of Piper + scene boxes (+ carried object) for repeated checks.

    Args:
        piper: a :class:`jfto_drake.robot.Piper`.
        scene_points_W: (M, 3) static scene cloud in W, m.
        object_points_O: (N, 3) carried object's cloud in O, m, or None.
        config: :class:`SceneVerifyCfg`.
    """

    def __init__(self, piper, scene_points_W: np.ndarray, object_points_O: np.ndarray | None = None,
                 config: SceneVerifyCfg | None = None) -> None:  # noqa: ANN001
        from pydrake.geometry import Box, CollisionFilterDeclaration, GeometrySet
        from pydrake.math import RigidTransform
        from pydrake.multibody.plant import CoulombFriction
        from pydrake.multibody.tree import SpatialInertia, UnitInertia

        self.cfg = cfg = config or SceneVerifyCfg()
        self.piper = piper
        pts = check_points(scene_points_W, "scene_points_W")
        self.solid = HeightmapSolid.from_points(pts, cell=cfg.cell, fill_depth=cfg.fill_depth)
        centers, sizes = self.solid.boxes()
        builder, plant, sg, model = piper.build_diagram(time_step=0.0, finalize=False)
        friction = CoulombFriction(0.5, 0.5)
        self._scene_ids = []
        for k, (c, s) in enumerate(zip(centers, sizes)):
            self._scene_ids.append(plant.RegisterCollisionGeometry(
                plant.world_body(), RigidTransform(c), Box(*s), f"scene_box_{k}", friction))
        self._object = None
        obj_ids = []
        if object_points_O is not None:
            po = check_points(object_points_O, "object_points_O")
            if len(po) == 0:
                raise SceneCloudError("object_points_O is empty; give the carried object's cloud or None")
            obj_model = plant.AddModelInstance("carried_object")
            body = plant.AddRigidBody("carried_object", obj_model,
                                      SpatialInertia(0.1, np.zeros(3), UnitInertia.SolidSphere(0.05)))
            for k, piece in enumerate(convex_pieces(po, cfg.object_clusters, cfg.object_thickness)):
                obj_ids.append(plant.RegisterCollisionGeometry(body, RigidTransform(), piece, f"object_{k}", friction))
            self._object = body
        plant.Finalize()
        mgr = sg.collision_filter_manager()
        inspector = sg.model_inspector()

        def body_geoms(names):  # noqa: ANN001, ANN202
            out = []
            for n in names:
                out += list(plant.GetCollisionGeometriesForBody(plant.GetBodyByName(n, model)))
            return out

        scene_set = GeometrySet(self._scene_ids)
        excl = body_geoms(cfg.exclude_scene_links)
        if excl:
            mgr.Apply(CollisionFilterDeclaration().ExcludeBetween(scene_set, GeometrySet(excl)))
        if obj_ids:
            mgr.Apply(CollisionFilterDeclaration().ExcludeBetween(GeometrySet(obj_ids), GeometrySet(body_geoms(GRIPPER_LINKS))))
        self.diagram = builder.Build()
        self.plant, self.scene_graph, self.model = plant, sg, model
        self.context = self.diagram.CreateDefaultContext()
        self._plant_ctx = plant.GetMyMutableContextFromRoot(self.context)
        self._sg_ctx = sg.GetMyContextFromRoot(self.context)
        self._frame_G = plant.GetFrameByName("G", model)
        self._demo_depths: dict[int, tuple] = {}
        self._kind_of_geometry = {}
        for gid in inspector.GetAllGeometryIds():
            b = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            if gid in set(self._scene_ids):
                self._kind_of_geometry[gid] = ("scene", "scene")
            elif gid in set(obj_ids):
                self._kind_of_geometry[gid] = ("object", "carried_object")
            else:
                self._kind_of_geometry[gid] = ("robot", b.name())
        del inspector
        self.scene_geometry = {
            "representation": "height-map columns below the observed surfaces, merged into anchored boxes",
            "cell_m": cfg.cell, "n_boxes": int(len(centers)),
            "floor_z_m": float(self.solid.floor_z),
            "top_z_range_m": [float(self.solid.top_z.max()), float(self.solid.top_z[self.solid.top_z > self.solid.floor_z].min())]
            if np.any(self.solid.top_z > self.solid.floor_z) else [],
            "object_pieces": len(obj_ids), "object_piece": "convex hull of a k-means cluster of the object cloud",
            "object_thickness_m": cfg.object_thickness if obj_ids else 0.0,
        }

    # ------------------------------------------------------------------ one check
    def _pairs(self, q: np.ndarray | None, opening: float, X_GO: np.ndarray | None,
               X_WO: np.ndarray | None = None) -> list[tuple]:
        """Closest pairs within ``query_distance`` at arm angles q (object at X_WG(q) X_GO, or
        at ``X_WO`` when given): ``(kind, body_A, body_B, d, witness)``, one per body pair,
        except object-vs-scene pairs, which are all kept with the object's witness point
        ``witness = (p_O (3,), p_W (3,))`` in O and W (None for the other kinds)."""
        from pydrake.math import RigidTransform

        plant, ctx = self.plant, self._plant_ctx
        if q is not None:
            plant.SetPositions(ctx, self.model, self.piper.full_positions(q, opening))
        X = None
        if self._object is not None and (X_GO is not None or X_WO is not None):
            if X_WO is None:
                X = plant.CalcRelativeTransform(ctx, plant.world_frame(), self._frame_G) @ RigidTransform(X_GO)
            else:
                X = RigidTransform(X_WO)
            plant.SetFreeBodyPose(ctx, self._object, X)
        query = self.scene_graph.get_query_output_port().Eval(self._sg_ctx)
        kind_of = self._kind_of_geometry
        best: dict[tuple[str, str, str], float] = {}  # closest distance per (kind, body A, body B)
        obj_scene = []
        for pr in query.ComputeSignedDistancePairwiseClosestPoints(max_distance=self.cfg.query_distance):
            ka, na = kind_of[pr.id_A]
            kb, nb = kind_of[pr.id_B]
            if ka == "scene" or kb == "scene":
                if "object" in (ka, kb):  # the object's geometry frames are its body frame O
                    p_O = pr.p_BCb if kb == "object" else pr.p_ACa
                    obj_scene.append(("scene", "scene", "carried_object", float(pr.distance),
                                      (np.asarray(p_O, float), X.multiply(p_O))))
                    continue
                key = ("scene", "scene", nb if ka == "scene" else na)  # body_A the scene, body_B the mover
            elif ka == "robot" and kb == "robot":
                key = ("self", na, nb) if na <= nb else ("self", nb, na)
            else:
                key = ("object_robot", "carried_object", nb if ka == "object" else na)
            d = pr.distance
            if d < best.get(key, np.inf):
                best[key] = d
        return [(k[0], k[1], k[2], float(d), None) for k, d in best.items()] + obj_scene

    def demonstrated_depth(self, contact: ContactPhase, max_samples: int = 21) -> float:
        """Deepest penetration (m, >= 0) of the carried object into the scene boxes at the
        demonstrated poses of a contact phase (Drake's signed distances, cached)."""
        key = id(contact)
        if key not in self._demo_depths:
            if self._object is None:
                raise SceneCloudError("this verifier carries no object: contact phases need the object's cloud")
            K = contact.X_WO_demos.shape[1]
            ks = np.unique(np.linspace(0, K - 1, min(K, max_samples)).round().astype(int))
            worst = 0.0
            for X_d in contact.X_WO_demos[:, ks].reshape(-1, 4, 4):
                for _, _, nb, d, _ in self._pairs(None, 0.0, None, X_WO=X_d):
                    if nb == "carried_object":
                        worst = min(worst, d)
            self._demo_depths[key] = (contact, -worst)  # keep the contact alive: id() stays unique
        return self._demo_depths[key][1]

    def verify(self, q: np.ndarray, X_OG: np.ndarray | None = None, opening: float = 0.0,
               config: SceneVerifyCfg | None = None, windows: CollisionWindows | None = None) -> VerificationResult:
        """Check joint trajectory q (T+1, 6) rad, interpolated ``interp`` times per segment.

        ``config`` overrides the check-time settings (interp, min_clearance,
        min_self_distance, liftoff_fraction, support_tolerance); the geometry settings are
        those the verifier was built with. ``windows`` (the task's lift-off window and
        contact phases, :func:`jfto_drake.collision.windows.task_windows`; give the cost the
        same) replaces ``liftoff_fraction`` by its ``liftoff_phase`` and adds its contact phases.
        """
        cfg = config or self.cfg
        q = np.asarray(q, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 6 or len(q) < 1 or not np.all(np.isfinite(q)):
            raise SceneCloudError(f"q must be a finite (T+1, 6) joint trajectory in rad, got shape {q.shape}")
        if int(cfg.interp) < 1:
            raise SceneCloudError(f"interp must be >= 1, got {cfg.interp}")
        X_GO = None
        if self._object is not None:
            if X_OG is None:
                raise SceneCloudError("this verifier carries an object: pass X_OG (pose of G in O, 4x4)")
            X_OG = np.asarray(X_OG, dtype=np.float64)
            if X_OG.shape != (4, 4):
                raise SceneCloudError(f"X_OG must be (4, 4), got {X_OG.shape}")
            X_GO = np.linalg.inv(X_OG)
        n = cfg.interp
        s = np.arange((len(q) - 1) * n + 1) / n  # waypoint coordinate of each check
        i0 = np.minimum(np.floor(s).astype(int), len(q) - 2) if len(q) > 1 else np.zeros(len(s), int)
        f = (s - i0)[:, None]
        Q = q[i0] * (1 - f) + q[np.minimum(i0 + 1, len(q) - 1)] * f
        if cfg.support_tolerance < 0:
            raise SceneCloudError(f"support_tolerance must be >= 0 m, got {cfg.support_tolerance}")
        frac = cfg.liftoff_fraction if windows is None else windows.liftoff_phase
        n_lift = liftoff_waypoints(frac, len(q)) if len(q) > 1 and X_GO is not None else 0
        best = {"scene": None, "self": None, "object_robot": None}
        best_moving = None    # the worst scene pair other than the object resting on its support
        collisions: dict[tuple, Contact] = {}
        lift = {"window_waypoints": int(n_lift), "liftoff_fraction": float(frac),
                "source": "SceneVerifyCfg.liftoff_fraction" if windows is None else windows.source,
                "support_tolerance_m": float(cfg.support_tolerance), "start_distance_m": None,
                "start_depth_m": 0.0, "tolerated_to_m": None, "n_tolerated": 0, "deepest_tolerated_m": None}
        phase = s / max(len(q) - 1, 1)
        contacts = []  # (ContactPhase, report dict)
        for c in (windows.contacts if windows is not None and X_GO is not None else ()):
            D = self.demonstrated_depth(c)
            inside = np.flatnonzero(c.contains(phase))
            contacts.append((c, {**c.to_dict(), "demo_depth_m": D, "tolerated_to_m": -(D + c.tolerance_m),
                                 "dense_range": [int(inside[0]), int(inside[-1])] if len(inside) else None,
                                 "n_tolerated": 0, "deepest_tolerated_m": None}))
        start_rests = False
        for k, (qk, sk) in enumerate(zip(Q, s)):
            pairs = self._pairs(qk, opening, X_GO)
            if k == 0 and X_GO is not None:
                d0 = min((d for kind, _, nb, d, _ in pairs if kind == "scene" and nb == "carried_object"), default=None)
                lift["start_distance_m"] = d0
                lift["start_depth_m"] = max(0.0, -d0) if d0 is not None else 0.0
                if n_lift > 0 and d0 is not None and d0 < cfg.min_clearance:
                    lift["tolerated_to_m"] = d0 - cfg.support_tolerance
            tol = lift["tolerated_to_m"]
            if k == 0:   # the object starts on its support: its contact there is the rest, not a clearance
                d0 = lift["start_distance_m"]
                start_rests = X_GO is not None and d0 is not None and d0 <= cfg.min_clearance + cfg.support_tolerance
            rest_now = start_rests and (k == 0 or sk < n_lift)
            tolerated = False
            worst_here: dict[tuple, Contact] = {}
            for kind, na, nb, d, wit in pairs:
                if kind == "scene" and nb == "carried_object" and d < cfg.min_clearance:
                    if tol is not None and sk < n_lift and d >= tol:
                        tolerated = True  # the object leaving its support, no deeper than at t = 0
                        if lift["deepest_tolerated_m"] is None or d < lift["deepest_tolerated_m"]:
                            lift["deepest_tolerated_m"] = d
                        continue
                    hit = next((rep for c, rep in contacts if c.contains(phase[k]) and d >= rep["tolerated_to_m"]
                                and c.near_demo(wit[0][None], wit[1][None], np.asarray(phase[k]))[0]), None)
                    if hit is not None:  # the demonstrated tool-fixture contact, no deeper than shown
                        hit["n_tolerated"] += 1
                        if hit["deepest_tolerated_m"] is None or d < hit["deepest_tolerated_m"]:
                            hit["deepest_tolerated_m"] = d
                        continue
                c = Contact(kind, na, nb, d, k, float(sk))
                if (kind, na, nb) not in worst_here or d < worst_here[(kind, na, nb)].distance_m:
                    worst_here[(kind, na, nb)] = c
            for (kind, na, nb), c in worst_here.items():
                if best[kind] is None or c.distance_m < best[kind].distance_m:
                    best[kind] = c
                if kind == "scene" and not (rest_now and nb == "carried_object") \
                        and (best_moving is None or c.distance_m < best_moving.distance_m):
                    best_moving = c
                limit = cfg.min_self_distance if kind == "self" else cfg.min_clearance
                if c.distance_m < limit and (kind, na, nb) not in collisions:
                    collisions[(kind, na, nb)] = c
            lift["n_tolerated"] += int(tolerated)
        cap = cfg.query_distance

        def dist(c: Contact | None) -> float:
            return cap if c is None else c.distance_m

        return VerificationResult(
            collision_free=not collisions,
            min_clearance_m=dist(best["scene"]),
            min_self_distance_m=dist(best["self"]),
            min_object_robot_distance_m=dist(best["object_robot"]),
            clearance_capped=best["scene"] is None,
            worst_scene=best["scene"], worst_self=best["self"],
            collisions=sorted(collisions.values(), key=lambda c: c.dense_index),
            n_configurations=len(Q), scene_geometry=dict(self.scene_geometry), lift_off=lift,
            contacts=[rep for _, rep in contacts],
            min_clearance_excl_rest_m=dist(best_moving), worst_scene_excl_rest=best_moving,
        )

_CACHE: dict[tuple, SceneVerifier] = {}
_CACHE_MAX = 4
_GEOMETRY_FIELDS = ("query_distance", "cell", "fill_depth", "object_clusters", "object_thickness",
                    "exclude_scene_links")


def scene_verifier(piper, scene_points_W: np.ndarray, object_points_O: np.ndarray | None = None,
                   config: SceneVerifyCfg | None = None) -> SceneVerifier:  # noqa: ANN001
    """A cached :class:`SceneVerifier` (one per robot, scene cloud, object cloud and geometry settings).

    The returned verifier's default check-time settings are this ``config`` (a cached
    diagram is shared; a caller with other settings gets a shallow copy holding them).
    """
    cfg = config or SceneVerifyCfg()
    key = (id(piper), _digest(scene_points_W, object_points_O), tuple(getattr(cfg, k) for k in _GEOMETRY_FIELDS))
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_MAX:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = SceneVerifier(piper, scene_points_W, object_points_O, cfg)
    ver = _CACHE[key]
    if ver.cfg != cfg:  # same diagram and context, this caller's check-time settings
        ver = copy.copy(ver)
        ver.cfg = cfg
    return ver


def verify_trajectory(piper, q: np.ndarray, scene_points_W: np.ndarray, X_OG: np.ndarray | None = None,
                      object_points_O: np.ndarray | None = None, opening: float = 0.0, interp: int = 10,
                      config: SceneVerifyCfg | None = None,
                      windows: CollisionWindows | None = None) -> VerificationResult:  # noqa: ANN001
    """Check a joint trajectory against the scene and itself (see the module docstring).

    Args:
        piper: the robot.
        q: (T+1, 6) joint angles, rad.
        scene_points_W: (M, 3) static scene cloud in W, m.
        X_OG: (4, 4) fixed grasp (pose of G in the object frame), with ``object_points_O``.
        object_points_O: (N, 3) carried object's cloud in O, m, or None.
        opening: gripper opening along the path, m.
        interp: checks per segment (overrides ``config.interp``).
        windows: the task's lift-off window and contact phases (see :meth:`SceneVerifier.verify`).
    """
    cfg = config or SceneVerifyCfg()
    if interp != cfg.interp:
        cfg = SceneVerifyCfg(**{**asdict(cfg), "interp": int(interp)})
    if (X_OG is None) != (object_points_O is None):
        raise SceneCloudError("give both X_OG and object_points_O (a carried object) or neither")
    ver = scene_verifier(piper, scene_points_W, object_points_O, cfg)
    return ver.verify(q, X_OG, opening, config=cfg, windows=windows)
