"""A planning problem: the demonstrations, the learned models and the robot, put together.

:class:`PlanningContext` holds everything a solve needs and builds the one
:class:`~jfto_drake.planning.objective.JftoObjective` for each method:

- ``joint``: the JFTO objective (flow log-density, grasp score, collision, smoothness);
- ``distance``: the same with S_T replaced by the mean SE(3) distance to all demos;
- ``sequential``: stage 1 the grasp term (and collision) at ``q_0`` alone; stage 2 the
  distance to the reference demonstration (``stage2_demos="reference"``) or the mean distance
  to all demonstrations (``"all"``) with ``q_0`` (so the grasp) held fixed.

It is built from the models through the contracts (robot 1, density 3, grasp 4,
collision 5); anything with the same methods works (tests use stand-ins).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from .coarse_spheres import CoarseSphereCfg
from jfto_drake.grasp.grasp_geometry import GraspGeometryCfg
from .objective import JftoObjective, ObjectiveCfg


#: how the Drake program takes its derivatives: "numpy" (each term's and constraint's numpy form
#: where the context has one: the learned models' numpy gradients and the FK's Jacobians) or "torch"
#: (autograd everywhere; the reference the numpy forms are tested against)
GRADIENTS = ("numpy", "torch")

#: what the sequential baseline's second stage follows: one demonstration (the start's) or all
SEQUENTIAL_TARGETS = ("reference", "all")


@dataclass
class ProblemCfg:
    """How the demonstrations become a program.

    n_waypoints: T + 1 waypoints on the phase grid (33: T = 32).
    duration_s: execution time of the plan; None -> the reference demonstration's duration.
    n_object_points: carried-object points used in S_C (farthest-point subset; 128 did not
        change the drill result over 32 and costs more per evaluation).
    grasp_lambda, grasp_gamma, grasp_tau: the human-grasp distance weight, D_SE3 position
        weight and smooth-min temperature of S_G. lambda is 0.2, not 1: the human grasps
        of several tasks are unreachable for the Piper on purpose, and at lambda = 1 the
        pull of D_H (slope 0.5 per m and per rad) drags the grasp out of the classifier's
        feasible set, where sigma(f) has no gradient left to bring it back.
    grasp_rotvec_wrap: D_H of S_G continuous where a rotation's angle crosses pi (the rotation
        term over both exponential coordinates of rotations beyond pi/2, ``grasp.score``'s
        ``wrap``); False (default) keeps the paper's jump. The reported ``grasp_human_distance``
        is the paper's D_H either way. Measured (this 2-core machine): on saw (full
        models, T = 32, the planner's first start, a human grasp at angle exactly pi) SNOPT
        stopped at its start with the jump (objective -9.92, info 41) and reached -11.108 with
        the wrap (Adam: -11.12); over the 7 tasks' first starts its mean final objective went
        -10.680 -> -10.851. But on metertape_multimodal (``jfto bench --quick --parts multimodal
        --inits 20``, the blended starts' grasp at angle exactly pi) 2 of the 20 flow plans then
        ended outside a demonstrated mode (objective -9.50 and -9.65, against -10.27 and -10.30
        with the jump: 90% against 100%), and figure8's seed-0 plan in Table I took a grasp
        whose trajectory had rotation error 0.129 rad (0.036 with the jump). Off by default
        until that is understood.
    clearance_constraint: per waypoint, the smooth minimum (temperature
        ``clearance_softmin_m``, a lower bound of the true minimum) of the scene clearance of
        every active sphere and object point >= ``clearance_min_m`` (2 mm: the verification
        also checks between waypoints): the hard-constraint form
        of collision (Drake solvers; Adam keeps the S_C penalty only). S_C is soft (a 1 cm
        penetration costs ~2 per point against log-density slopes of ~100 per cm), so
        without it plans can graze the scene (drill, T = 32: the object 1 to 2 mm into the
        scene mid-path by the dense check). Off by default: on drill (quick models, T = 32,
        2 starts) it did not change the verdict (the carried object 3.4 mm into the scene at
        waypoint 10.3 by the Drake-geometry check while the grid field gives the plan's
        object >= 5 mm clearance along that segment: the cost's 32 object points and field
        disagree with the verifier's geometry there), and the B-spline variant does not take
        it yet. Floors and the lift-off window: ``planner._add_clearance_constraint``. The temperature is 0.3 mm
        (the soft minimum is at most ``tau log P`` ~ 1.6 mm below the minimum over P ~ 200
        points); 2 mm made the resting object infeasible. It costs a second FK and field pass
        per evaluation (an earlier trial: 2.5x slower solves).
    self_collision_constraint: Drake's MinimumDistanceLowerBoundConstraint on the Piper's
        own collision geometry at every waypoint (the collision module's ``SelfCollision``),
        distance >= ``self_collision_min_m``. Off by default: on drill (T = 16) it made SNOPT
        stall at infeasible points (info 41) from IK guesses; verification checks
        self-collision regardless.
    n_grasp_points: object points (random subset) of the grasp-on-object term S_O.
    grasp_clearance_min_m: at the grasp (waypoint 0) the smooth minimum of the robot spheres'
        scene clearance (spheres bloated up to 1 cm over the links) >= this, as a hard
        constraint ``grasp_clearance`` (None: off); the starts are also ranked by it.
    grasp_geometry_constraint: hold the smooth grasp tests (``grasp_geometry.py``: no object
        point inside the open fingers or palm, pads centred on the object, enough points
        between the pads; settings ``grasp_geometry``) at X_OG(q_0) as a hard constraint
        named ``grasp_geometry`` (Drake solvers) / a quadratic penalty (Adam), so the plan's
        grasp passes the verification's geometric check, not only the classifier. Without
        it, drill and metertape plans ended with fingers in the handle (``off_centre``,
        ``finger_or_palm_hits_cloud``) although G was within 1.3 cm of the object.
    grasp_feasibility_constraint: hold ``logit f(E(X_OG)) >= grasp_min_logit`` as a hard
        constraint (Drake solvers) / a quadratic penalty (Adam), so the verified grasp
        check (classifier accepts) holds at the solution.
    grasp_on_object_constraint: hold G's origin near the object cloud (smooth-min distance
        <= max(``grasp_on_object_tol_m``, its value at the start's grasp +
        ``grasp_on_object_slack_m``), named ``grasp_on_object``) as a hard constraint (Drake
        solvers); Adam gets a quadratic penalty beyond ``objective.grasp_contact_tol_m``.
        Besides the soft term S_O: the classifier accepts grasps far off the object, and S_O
        alone lost to S_T on hammer (G 0.29 m off).
    """

    n_waypoints: int = 33
    duration_s: float | None = None
    n_object_points: int = 32
    n_grasp_points: int = 512
    grasp_lambda: float = 0.2
    grasp_gamma: float = 0.5
    grasp_tau: float | None = 0.05
    grasp_rotvec_wrap: bool = False
    grasp_feasibility_constraint: bool = True
    grasp_min_logit: float = 0.5
    grasp_on_object_constraint: bool = True
    grasp_on_object_tol_m: float = 0.01
    grasp_on_object_slack_m: float = 0.005
    clearance_constraint: bool = False
    self_collision_constraint: bool = False
    self_collision_min_m: float = 0.002
    clearance_min_m: float = 0.002
    clearance_softmin_m: float = 0.0003
    grasp_geometry_constraint: bool = True
    grasp_clearance_min_m: float | None = 0.0
    grasp_geometry: GraspGeometryCfg = field(default_factory=GraspGeometryCfg)
    #: robot spheres of the optimizer's collision cost and clearance constraints: "coarse"
    #: (``coarse_spheres.py``, settings ``coarse_spheres``: each coarse sphere contains its
    #: fine ones: 58 checked spheres instead of 180; the cup collision term's value and
    #: gradient, T = 32, 2.4 -> 2.0 ms at load 4, 15 -> 6 ms at load 15) or "fine" (the Piper's
    #: sphere set);
    #: the verification keeps the exact Drake geometry either way
    collision_spheres: str = "coarse"
    gradients: str = "numpy"
    coarse_spheres: CoarseSphereCfg = field(default_factory=lambda: CoarseSphereCfg(excess_m=0.02))
    objective: ObjectiveCfg = field(default_factory=ObjectiveCfg)

    def __post_init__(self) -> None:
        if self.gradients not in GRADIENTS:
            raise ValueError(f"ProblemCfg.gradients must be one of {GRADIENTS}, got {self.gradients!r}")


@dataclass
class PlanningContext:
    """Demonstrations + robot + learned models for one task.

    demos: a ``DemoSet``; piper: ``Piper``; fk: ``PiperTorchFK``; density: ``FlowDensity``
    (or None for distance-only methods); grasp_model: ``GraspModel``; field: distance field
    of the scene (``distance_torch``); X_OG_candidates: (K, 4, 4) grasps for the initial
    guesses (human grasps mapped to the gripper first, then GPG grasps near them).
    """

    demos: Any
    piper: Any
    fk: Any
    density: Any
    grasp_model: Any
    field: Any
    X_OG_human: np.ndarray
    cfg: ProblemCfg = field(default_factory=ProblemCfg)
    X_OG_candidates: np.ndarray | None = None
    #: (K,) where each candidate came from ("human", "gpg_near_human", "gpg", "...+flip"),
    #: or None
    X_OG_candidate_sources: np.ndarray | None = None
    #: (K,) bool: the geometric grasp check of each candidate (precomputed, cached), or None
    X_OG_candidate_valid: np.ndarray | None = None
    opening: float = 0.0
    #: optional replacements of the contract functions (``grasp_score_torch`` closed over the
    #: model, ``collision_score_torch`` closed over the field), e.g. for other models
    grasp_score_fn: Any = None
    collision_score_fn: Any = None
    #: optional replacement of the verification's geometric grasp check, ``X_OG -> GraspCheck``
    grasp_check_fn: Any = None
    #: the task's model cache folder (``load_context``), where derived data such as the smooth grasp
    #: tests' rank of the candidates is stored; None: kept in memory only
    cache_dir: Any = None

    def __post_init__(self) -> None:
        n = self.cfg.n_waypoints
        self.phase = self.demos.phase_grid(n)
        self.X_WO_demos = self.demos.resample(n)                          # (n_demo, T+1, 4, 4)
        ref = self.demos[0]
        dur = self.cfg.duration_s if self.cfg.duration_s is not None else ref.duration
        self.dt = float(dur) / (n - 1)
        pts = np.asarray(self.demos.object_points_O, float)
        rng = np.random.default_rng(0)
        k = min(self.cfg.n_object_points, len(pts))
        self.object_points_sub_O = pts[rng.choice(len(pts), k, replace=False)] if k else np.zeros((0, 3))
        kg = min(self.cfg.n_grasp_points, len(pts))
        self.grasp_points_O = pts[rng.choice(len(pts), kg, replace=False)] if kg else np.zeros((0, 3))

    # -- the pieces as torch callables ---------------------------------------------
    def _log_prob(self):
        d = self.density
        return None if d is None else (lambda X, s: d.log_prob_torch(X, s))

    def uses_numpy(self) -> bool:
        """Whether the Drake programs take the numpy forms (``ProblemCfg.gradients``) and the FK has them."""
        return self.cfg.gradients == "numpy" and hasattr(self.fk, "X_WG_and_jacobian")

    def _numpy_forms(self, X_WO_ref0) -> dict:
        """The objective's numpy pieces (the grasp map, S_G's gradient, the density, the collision
        terms), or nothing with ``gradients="torch"``, a stand-in grasp score or an FK without Jacobian."""
        if not self.uses_numpy() or self.grasp_score_fn is not None:
            return {}
        from .terms import Q0Grasp
        from .terms.grasp_score import numpy_grasp_score

        c = self.cfg
        return {"q0_grasp": Q0Grasp(self.fk, X_WO_ref0), "density": self.density,
                "rsc": self.robot_scene_collision(),
                "grasp_score_grad": numpy_grasp_score(self.grasp_model, self.X_OG_human, c.grasp_lambda,
                                                      c.grasp_gamma, c.grasp_tau, c.grasp_rotvec_wrap)}

    def _grasp_score(self):
        if self.grasp_score_fn is not None:
            return self.grasp_score_fn
        from jfto_drake.grasp import grasp_score_torch

        X_h = torch.as_tensor(self.X_OG_human, dtype=torch.float64)
        lam, gam, tau = self.cfg.grasp_lambda, self.cfg.grasp_gamma, self.cfg.grasp_tau
        if len(X_h) == 0:  # no human grasp: the classifier term alone
            return lambda X_OG: self.grasp_model.feasibility_torch(X_OG)
        wrap = self.cfg.grasp_rotvec_wrap
        return lambda X_OG: grasp_score_torch(self.grasp_model, X_OG, X_h, lam, gam, tau, wrap)

    def grasp_checker(self):
        """``X_OG (4,4) -> GraspCheck``: the grasp module's geometric check on the object
        (mesh points and normals when the task has a mesh), built once; or the override."""
        if self.grasp_check_fn is not None:
            return self.grasp_check_fn
        gc = getattr(self, "_grasp_check", None)
        if gc is None:
            from jfto_drake.task_models import grasp_gripper, object_normals_O
            from .verify import geometric_grasp_checker

            P_O, N_O = object_normals_O(self.demos)
            gc = self._grasp_check = geometric_grasp_checker(P_O, N_O, grasp_gripper(self.piper))
        return gc

    def grasp_logit(self):
        """``X_OG (B,4,4) -> (B,)`` the classifier's logit (for the feasibility constraint), or None."""
        f = getattr(self.grasp_model, "logit_torch", None)
        return f

    def _collision_score(self):
        if self.collision_score_fn is not None:
            return self.collision_score_fn
        if self.field is None:
            return None
        from jfto_drake.collision import collision_score_torch

        margin = self.cfg.objective.collision_margin_m
        return lambda pts, radii: collision_score_torch(self.field, pts, radii, margin=margin)

    def _collision_term(self):
        """``RobotSceneCollision.score_torch`` of the collision module (built once), or None
        when a ``collision_score_fn`` override is set or the FK is not a ``PiperTorchFK``."""
        if self.collision_score_fn is not None or self.field is None:
            return None
        rsc = getattr(self, "_rsc", None)
        if rsc is None:
            from jfto_drake.collision import CollisionCfg, RobotSceneCollision

            if not hasattr(self.fk, "X_WG_and_jacobian"):  # a stand-in FK: points + collision_score
                self._rsc = False
                return None
            kw = {}
            w = self.collision_windows()
            if w is not None:
                kw["windows"] = w
            piper = self.piper
            if self.cfg.collision_spheres == "coarse":
                from .coarse_spheres import CoarseSpherePiper, coarse_sphere_set

                piper = CoarseSpherePiper(self.piper, coarse_sphere_set(self.piper.sphere_set, self.cfg.coarse_spheres)[0])
            elif self.cfg.collision_spheres != "fine":
                raise ValueError(f"ProblemCfg.collision_spheres must be 'coarse' or 'fine', got "
                                 f"{self.cfg.collision_spheres!r}")
            rsc = RobotSceneCollision(piper, self.field, self.demos.object_points_O, self.opening,
                                      CollisionCfg(margin=self.cfg.objective.collision_margin_m,
                                                      n_object_points=self.cfg.n_object_points), fk=self.fk, **kw)
            self._rsc = rsc
        return rsc.score_torch if rsc else None

    def grasp_geometry(self):
        """The smooth grasp tests (:class:`~jfto_drake.grasp.grasp_geometry.GraspGeometry`) on
        the task's mesh points with the robot's gripper (built once), or None (switched off,
        or a stand-in robot without a gripper)."""
        if not self.cfg.grasp_geometry_constraint or not hasattr(self.piper, "gripper"):
            return None
        gg = getattr(self, "_grasp_geometry", None)
        if gg is None:
            from jfto_drake.grasp.grasp_geometry import GraspGeometry
            from jfto_drake.task_models import grasp_gripper, object_normals_O

            P_O, N_O = object_normals_O(self.demos)
            gg = self._grasp_geometry = GraspGeometry(P_O, grasp_gripper(self.piper), self.cfg.grasp_geometry,
                                                      normals_O=N_O)
        return gg

    def collision_windows(self):
        """The task's lift-off window and contact phases (``jfto_drake.collision.windows.task_windows``),
        shared by the collision cost and the verification; None where the collision module has
        no windows (then both use its fixed lift-off fraction)."""
        if not hasattr(self, "_windows"):
            try:
                from jfto_drake.collision.windows import task_windows
            except ImportError:
                self._windows = None
            else:
                self._windows = task_windows(self.demos)
        return self._windows

    def self_collision(self):
        """The collision module's ``SelfCollision`` for this robot (built once), or None."""
        if not self.cfg.self_collision_constraint or not hasattr(self.piper, "build_diagram"):
            return None
        sc = getattr(self, "_self_collision", None)
        if sc is None:
            from jfto_drake.collision import SelfCollision

            sc = self._self_collision = SelfCollision(self.piper, min_distance=self.cfg.self_collision_min_m,
                                                      opening=self.opening)
        return sc

    def robot_scene_collision(self):
        """The collision module's ``RobotSceneCollision`` of this context, or None."""
        self._collision_term()
        return getattr(self, "_rsc", None) or None

    def objective(self, method: str, ref_demo: int = 0, stage: int | None = None,
                  stage2_demos: str = "reference") -> JftoObjective:
        """The objective of ``method`` ('joint', 'distance', 'sequential' with ``stage`` 1 or 2).

        ``stage2_demos`` (sequential stage 2 only): "reference" the distance to demonstration
        ``ref_demo``, "all" the mean distance to every demonstration."""
        if stage2_demos not in SEQUENTIAL_TARGETS:
            raise ValueError(f"stage2_demos must be one of {SEQUENTIAL_TARGETS}, got {stage2_demos!r}")
        base = self.cfg.objective
        X_ref0 = self.X_WO_demos[ref_demo, 0]
        common = dict(fk=self.fk, X_WO_ref0=X_ref0, collision_score=self._collision_score(),
                      collision_term=self._collision_term(),
                      object_points_O=self.object_points_sub_O, opening=self.opening,
                      grasp_points_O=self.grasp_points_O)
        if method == "joint":
            return JftoObjective(phase=self.phase, cfg=replace(base, trajectory_term="flow"),
                                 log_prob=self._log_prob(), grasp_score=self._grasp_score(),
                                 X_WO_demos=self.X_WO_demos, **common, **self._numpy_forms(X_ref0))
        if method == "distance":
            return JftoObjective(phase=self.phase, cfg=replace(base, trajectory_term="distance"),
                                 grasp_score=self._grasp_score(), X_WO_demos=self.X_WO_demos, **common)
        if method == "sequential" and stage == 1:
            # grasp alone at t = 0: beta S_G - gamma S_C(q_0); S_T is constant at t = 0 (X_WO = X_WO_ref0)
            return JftoObjective(phase=self.phase[:1], cfg=replace(base, trajectory_term="distance", alpha=0.0,
                                                                   smooth_weight=0.0),
                                 grasp_score=self._grasp_score(), X_WO_demos=self.X_WO_demos[ref_demo:ref_demo + 1, :1],
                                 **common)
        if method == "sequential" and stage == 2:
            # grasp fixed (q_0 pinned by the program): distance to the demonstrated object poses
            demos = self.X_WO_demos if stage2_demos == "all" else self.X_WO_demos[ref_demo:ref_demo + 1]
            return JftoObjective(phase=self.phase, cfg=replace(base, trajectory_term="distance", beta=0.0),
                                 X_WO_demos=demos, **common)
        raise ValueError(f"unknown method {method!r} (stage {stage}); use joint, sequential or distance")
