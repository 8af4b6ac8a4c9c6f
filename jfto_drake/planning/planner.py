"""Planning a task: initial guesses, multi-start solves, verification, metrics.

``plan(ctx, cfg)`` runs one method (joint / sequential / distance) with one solver
(snopt / ipopt / nlopt / adam) from several initial guesses and returns a verified
candidate (or, when none verifies, the best one with ``success`` False and the
reasons): in-process Drake solves go through the starts in rank order and stop at the
first verified plan (``stop_at_first_verified``); otherwise every start is solved and
the best verified objective wins. Multi-start solves run in local processes (``workers`` > 1, spawn, one
torch thread each) or on Ray (``ray_address``) when a picklable ``ctx_factory`` is
given; otherwise in this process.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np
import torch

from .adam import AdamCfg, solve_adam
from .bspline import BsplineCfg  # the B-spline variant (bench engineer): parameterization='bspline'
from .problem import SEQUENTIAL_TARGETS, PlanningContext, ProblemCfg
from .program import add_cost, add_vector_constraint, build_trajectory_program
from .solvers import QP_SOLVERS, SolveStatus, IpoptCfg, NloptCfg, SnoptCfg, apply_variable_scaling, solve_program
from .starts import Start, follow_grasps, make_starts, make_starts_batched, reseat_starts
from .terms import Q0Constraint
from .verify import PathCheck, VerifyCfg, executed_object_trajectory, trajectory_errors, verify_plan

from jfto_drake.errors import JftoError

METHODS = ("joint", "sequential", "distance")


class PlannerConfigError(JftoError, ValueError):
    """An impossible planner setting (the CLI prints it without a traceback)."""
SOLVERS = ("snopt", "ipopt", "nlopt", "adam")
PARAMETERIZATIONS = ("waypoints", "bspline")
#: when the smooth grasp tests (``ProblemCfg.grasp_geometry_constraint``) enter the starts and solves
GRASP_GEOMETRY_MODES = ("retry", "always", "never")


@dataclass
class PlannerCfg:
    """Everything ``plan`` needs besides the context. One place for defaults."""

    method: str = "joint"
    solver: str = "snopt"
    n_starts: int = 4
    workers: int = 1
    ray_address: str | None = None
    seed: int = 0
    a_max: float | None = None          # rad/s^2 on every joint, None: no acceleration limit
    #: serial Drake solves (workers 1, no Ray): solve the starts in rank order (the best IK
    #: guess first), verify each right away and stop at the first verified plan; False: solve
    #: every start, then verify in order of objective (the best verified objective wins)
    stop_at_first_verified: bool = True
    #: with ``stop_at_first_verified``: a verified plan ends the loop only if its objective is at
    #: most this fraction of max(1, |start objective|) above the objective of its own start (the
    #: first cost evaluation); one that lost more is kept and the next starts are solved too (the
    #: best verified objective wins). None: the first verified plan ends it. Why: figure8's
    #: second pass (seed 0, with ``ProblemCfg.grasp_rotvec_wrap`` on, stop 19) took its third start
    #: at -8.87 from a start at -9.82 while the fourth had given -10.34 (log-density 16.2 against
    #: 19.5): the smooth grasp tests had pushed the grasp somewhere worse, one solve from a better
    #: plan. It costs a solve only where it applies.
    first_verified_max_loss: float | None = 0.05
    #: SNOPT solves of the joint and distance methods first without the constraints on q_0 (grasp
    #: feasibility, grasp on object, grasp clearance) and without the velocity (and acceleration)
    #: limits' linear rows; where the solution satisfies every one of them (the same functions,
    #: rows and bounds, within SNOPT's major feasibility tolerance) it is the candidate, otherwise
    #: the program with all of them is solved from that solution (both solves' evaluations, time
    #: and history count). Why: any nonlinear constraint makes each SNOPT iteration dearer at 198
    #: variables (stop 22, a toy quadratic with the velocity rows: 0.9 ms per evaluation without,
    #: 2.8-3.3 ms with one constraint on 6 variables; cup: 5.5 -> 2.9 ms per evaluation), and the
    #: 192 velocity rows cost SNOPT ~8 ms before its first steps (cup: the same 11 evaluations to
    #: Adam's final objective in 0.024 s without them, 0.032 s with); from the planner's starts
    #: (seated, feasible grasps along a demonstration) these constraints rarely bind. Not in a solve
    #: that holds the smooth grasp tests (the plan's second pass, ``grasp_geometry``): that pass
    #: exists to solve with them, and solder's second-pass plans, solved lazily, held their tests
    #: yet slipped 7.9 and 6.7 deg in ``jfto simulate`` (seeds 0, 1; not held), where the eager
    #: solves' plans slipped 3.9 and 2.1 (held). Nor from a start that breaks one of them other than
    #: those in ``LAZY_DESPITE_START`` (saw's first start breaks grasp_clearance; the multimodality
    #: study's blended starts all do): those are solved with every constraint from the first step
    #: (still scaled); a start that breaks only the velocity or acceleration rows
    #: (``LINEAR_LAZY_CONSTRAINTS``; solder's) keeps those rows imposed and the others lazy.
    #: Measured on the full multimodality study (40 starts, stop 22's cost): 38 of 40 flow plans in
    #: a mode so, 36 with the lazy first solve from every start, 37 with neither the lazy solve nor
    #: the scaling (the same three mid-way starts, w = 0.45-0.52, miss either way:
    #: rounding-level changes of the cost move them; stop 21's cost gave 40). The check of the start
    #: and of the solution, and the unbinding and binding of the lazy constraints, count in the
    #: candidate's history and time; building the program does not (nor in a plain solve). False:
    #: always solve with every constraint.
    lazy_constraints: bool = True
    #: SNOPT's variable scaling (Drake's ``SetVariableScaling``: SNOPT works on ``q / scale``) in the
    #: joint and distance methods' waypoint programs (``solvers.variable_scales``): ``q_0``'s row by
    #: ``q0_scale`` times ``joint_scales``, every other row by ``joint_scales``; None switches either
    #: off. Why: SNOPT starts its quasi-Newton Hessian as a multiple of the identity, and the
    #: objective's curvature is far from uniform. Measured (stop 22, full models, T = 32, the
    #: planner's first start, finite-difference Hessian diagonal of the joint cost): ``q_0``'s
    #: entries 83-1219 on cup, 1158-5938 on hammer, 1270-24308 on metertape, against per-joint
    #: medians over the other waypoints of 3.7-23 (cup), 5.7-30 (hammer), 2.3-16 (metertape):
    #: ``q_0`` moves the grasp, so every waypoint's object pose and the grasp terms at once.
    #: ``joint_scales`` is ``1 / sqrt`` of cup's per-joint medians (16.4, 14.0, 23.3, 8.5, 14.4,
    #: 3.7), normalised to median 1; hammer's and metertape's medians have the same shape within a
    #: factor 1.5. The wrist roll (joint 6) moves the object least, so it gets the largest step.
    #: Effect on SNOPT alone (seven tasks, one start, no smooth grasp tests): it reaches Adam's final
    #: objective on 7 of 7 tasks instead of 5 (saw -9.92 -> -11.10, figure8 -10.27 -> -10.39) and
    #: in fewer evaluations on hammer (14 -> 7) and cup (16 -> 11); README, "SNOPT vs Adam". A property of
    #: this objective, not of SNOPT: a toy of uniform curvature solves worse with it (the machinery tests).
    #: As ``lazy_constraints``, not in a solve that holds the smooth grasp tests: with it there,
    #: figure8's second-pass plan (seed 0) verified but dropped the object in ``jfto simulate``
    #: (slip 4.6 cm / 29 deg), where the unscaled solve's plan held (2.3 deg).
    q0_scale: float | None = 0.1
    joint_scales: tuple | None = (0.93, 1.01, 0.78, 1.29, 0.99, 1.96)
    #: SNOPT's "Major step limit" in the programs that the variable scaling applies to, unless
    #: ``snopt.major_step_limit`` names one (that wins; the multimodality study's does); None: SNOPT's
    #: default (2). SNOPT bounds each line search's step by this times (1 + |x|), in the scaled
    #: variables. Why: SNOPT's first quasi-Newton steps start from a multiple of the identity, and in
    #: nearly every solve its second and fourth evaluations were trial steps of ~1 rad on one joint
    #: (metertape: waypoint 1's joint 2 by 1.01 rad; costs of 700-2400 against ~-10), each followed by a
    #: backtrack; bounded, those evaluations are useful steps. Measured (stop 25, full models, T = 32,
    #: the solver comparison's 21 task/seed pairs, one start, this 2-core CPU): evaluations until
    #: within 1% of Adam's final objective, default -> 0.003: drill 4/6/6 -> 3/5/4, figure8 seed 2
    #: 10 -> 8, hammer 7/7/6 -> 4/4/3, metertape 15/15/17 -> 10/10/10, saw 37/19/3 -> 31/15/2, solder
    #: seed 2 20 -> 15, cup and the rest the same; final objectives within 0.016 either way (solder
    #: seed 0 -11.0197 -> -11.0035, hammer -11.3710 -> -11.3726). 0.01 and 0.005 gained less (medians
    #: of the speed-up 4.05 and 4.46 against 4.43 and 4.11 in the same runs); 0.001 stalled saw seed 0
    #: (never within 1% of Adam's objective).
    scaled_major_step_limit: float | None = 0.003
    #: SNOPT's QP solver (``SnoptCfg.qp_solver``) in the same programs, unless ``snopt.qp_solver`` names
    #: one; None: Cholesky. "auto" (``solvers.uses_cg``): CG in the free programs (bounds only: the lazy
    #: first solves), Cholesky wherever a constraint is imposed. Why: SNOPT's Cholesky QP refactors the
    #: reduced Hessian of up to 198 superbasics, most in the first major iterations (gaps of 1-2.7 ms
    #: between the first six evaluations, drill and figure8, stop 25). Measured (stop 25, full models,
    #: T = 32, this 2-core CPU): on the solver comparison's 21 pairs (one start, one process) CG gave the
    #: same evaluations to within 1% of Adam's final objective on all 21 and the same final objectives
    #: to 4 decimals, sooner on 19 (hammer 10.0-15.0 -> 13.1-20.4x, drill seeds 1-2 4.8 / 4.5 -> 5.7 / 5.6x,
    #: figure8 seed 2 4.9 -> 5.9x). Where constraints are imposed it is not the better choice: with the
    #: velocity rows alone slower (solder seed 2: 2.0 -> 3.1 ms per evaluation; stop 24's toy 0.94 ->
    #: 1.22 ms, 0.58 -> 0.42 free); with q_0 constraints faster per evaluation (saw 4.8 -> 3.2 ms; toy
    #: 2.46 -> 1.15) but, on the multimodality study's 80 constrained solves, it moved 11 of 40 flow
    #: plans' objectives by more than 1e-3 (w = 0.517: -10.43 -> -9.57, out of its mode: 37 of 40 in a
    #: mode against 38), one distance plan into a collision, and the distance plans' mean time 2.3 ->
    #: 3.6 s. With CG in the free solves only: Table I (3 seeds) as with Cholesky but cup's joint
    #: rotation 0.0429 -> 0.0428 rad; the multimodality study (constrained solves) bit for bit stop 24's;
    #: the solver comparison at three seeds 5.47x and 5.73x against 4.35x and 4.07x without this and
    #: the step limit (README).
    scaled_qp_solver: str | None = "auto"
    reach_pos_tol_m: float = 0.01       # an initial guess "reaches" a waypoint within these
    reach_rot_tol_rad: float = 0.1
    snopt: SnoptCfg = field(default_factory=SnoptCfg)
    ipopt: IpoptCfg = field(default_factory=IpoptCfg)
    nlopt: NloptCfg = field(default_factory=NloptCfg)
    adam: AdamCfg = field(default_factory=AdamCfg)
    verify: VerifyCfg = field(default_factory=VerifyCfg)
    #: "waypoints" (default: q_0..q_T are the variables) or "bspline" (control points, ``bspline.py``)
    parameterization: str = "waypoints"
    bspline: BsplineCfg = field(default_factory=BsplineCfg)
    #: the smooth grasp tests (``grasp_geometry.py``, when the context has them) in the starts' ranking
    #: and seat search and as the ``grasp_geometry`` constraint (Adam: penalty). "retry" (default, read
    #: by :func:`plan`): a first pass of starts and solves without them; a second pass with them only
    #: when no plan of that pass verifies and the verification's geometric grasp check rejected one of
    #: its grasps, or when its verified grasp is not flush (``retry_seat_max_deg`` below); the report's
    #: ``timing.passes`` lists both. Measured (stop 15, in-process, four starts): cup 16.5 -> 9.4 s a
    #: plan, seven of eight tasks verify without them, metertape_multimodal needs them ("off_centre");
    #: stop 16: four of eight plan twice. "always": every solve holds them (one pass); "never": only the
    #: verification's check. :func:`solve_start` and :func:`initial_guesses` called directly hold them
    #: unless "never".
    grasp_geometry: str = "retry"
    #: with "retry", the first pass's verified plan is kept only when its grasp is flush by the
    #: verification's hard measure (``flushness.py``): closing the pads turns the object by at most
    #: ``retry_seat_max_deg`` and the surfaces under the pads tilt by at most ``retry_tilt_max_deg``
    #: (NaN, no normals: not measured, kept); otherwise the second pass plans with the smooth tests
    #: (which hold flushness) and its plan wins if it verifies. Measured (stop 16, seed 0): without
    #: the tests figure8's grasp tilted 20.7 deg and slipped 0.86 cm / 5.8 deg in simulation (not
    #: held); solder's seated by 10 deg (held, but closing turned it 7.9 deg off the plan); with
    #: them all eight were held. 3 deg (0.05 rad): a seat beyond it alone moves the executed object
    #: more than the 0.05 rad the simulation check allows between planned and executed metrics;
    #: 10 deg: between figure8's 20.7 (not held) and the 7.4 of stop 15's held figure8 plan.
    retry_seat_max_deg: float = 3.0
    retry_tilt_max_deg: float = 10.0
    #: how the sequential baseline ranks its grasps (its initial guesses): "t0" (default, the
    #: issue's "S_G with reachability at t = 0"): IK reaches the first waypoint, grasp validity,
    #: clearance at the grasp, then the grasp score S_G; the reach along the demonstration does
    #: not enter, since the baseline chooses its grasp before its motion. "trajectory": the joint
    #: planner's ranking (reach along the whole demonstration first), which stops 1-16 used for
    #: the baseline too and which hands it grasps already known to suit the motion.
    sequential_grasp: str = "t0"
    #: what the sequential baseline's second stage minimises the distance to: "all" (default: the
    #: mean D_SE3 to every demonstration, as the distance baseline's S_T; the issue's "the distance
    #: to the demonstrated object poses", the paper's "minimizes deviation from the demos") or
    #: "reference" (the D_SE3 to the one demonstration its initial guess follows, stops 1-17: where
    #: the fixed grasp lets the arm follow that demonstration exactly, it copies it). Table I
    #: depends on this choice (README).
    sequential_target: str = "all"

    def __post_init__(self) -> None:
        if self.grasp_geometry not in GRASP_GEOMETRY_MODES:
            raise PlannerConfigError(f"grasp_geometry must be one of {GRASP_GEOMETRY_MODES}, got {self.grasp_geometry!r}")
        if self.parameterization not in PARAMETERIZATIONS:
            raise PlannerConfigError(f"parameterization must be one of {PARAMETERIZATIONS}, got {self.parameterization!r}")
        if self.parameterization == "bspline" and self.solver == "adam":
            raise PlannerConfigError("the B-spline parameterization runs with a Drake solver; "
                                     "use --solver snopt, ipopt or nlopt (or --parameterization waypoints)")
        if self.method not in METHODS:
            raise PlannerConfigError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.solver not in SOLVERS:
            raise PlannerConfigError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.n_starts < 1:
            raise PlannerConfigError(f"n_starts must be >= 1, got {self.n_starts}")
        if self.q0_scale is not None and not (np.isfinite(self.q0_scale) and self.q0_scale > 0):
            raise PlannerConfigError(f"q0_scale must be a positive number or None, got {self.q0_scale}")
        if self.joint_scales is not None:
            js = np.asarray(self.joint_scales, float).reshape(-1)
            if js.size == 0 or not np.all(np.isfinite(js) & (js > 0)):
                raise PlannerConfigError(f"joint_scales must be positive numbers, one per joint, or None; "
                                         f"got {self.joint_scales}")
        if self.scaled_major_step_limit is not None and not (np.isfinite(self.scaled_major_step_limit)
                                                             and self.scaled_major_step_limit > 0):
            raise PlannerConfigError(f"scaled_major_step_limit must be a positive number or None, "
                                     f"got {self.scaled_major_step_limit}")
        if self.scaled_qp_solver is not None and self.scaled_qp_solver not in QP_SOLVERS:
            raise PlannerConfigError(f"scaled_qp_solver must be None or one of {QP_SOLVERS}, got {self.scaled_qp_solver!r}")
        if self.first_verified_max_loss is not None and not self.first_verified_max_loss >= 0:
            raise PlannerConfigError(f"first_verified_max_loss must be >= 0 or None, got {self.first_verified_max_loss}")
        if self.method == "sequential" and self.solver == "adam":
            raise PlannerConfigError("the sequential baseline runs with a Drake solver; "
                                     "use --solver snopt, ipopt or nlopt")
        if self.sequential_grasp not in ("t0", "trajectory"):
            raise PlannerConfigError(f"sequential_grasp must be 't0' or 'trajectory', got {self.sequential_grasp!r}")
        if self.sequential_target not in SEQUENTIAL_TARGETS:
            raise PlannerConfigError(f"sequential_target must be one of {SEQUENTIAL_TARGETS}, "
                                     f"got {self.sequential_target!r}")

    def solver_cfg(self):
        return {"snopt": self.snopt, "ipopt": self.ipopt, "nlopt": self.nlopt, "adam": self.adam}[self.solver]


@dataclass
class Candidate:
    """One solved start."""

    q: np.ndarray
    objective: float
    status: SolveStatus
    note: str
    solver_success: bool
    solve_s: float
    evaluations: int
    start_index: int
    demo: int
    history: list = field(default_factory=list)
    cost_errors: list = field(default_factory=list)
    verification: Any = None

    @property
    def solver_status(self) -> str:
        """The status and the note in one line (the report's ``solver_status``)."""
        return f"{self.status.value} ({self.note})" if self.note else self.status.value


def worse_status(a: SolveStatus, b: SolveStatus) -> SolveStatus:
    """The worse of two solves' statuses (a two-stage solve reports its weaker stage)."""
    order = [SolveStatus.CONVERGED, SolveStatus.LIMIT, SolveStatus.STALLED, SolveStatus.INFEASIBLE,
             SolveStatus.ERROR, SolveStatus.NONFINITE]
    return max(a, b, key=order.index)


@dataclass
class PlanResult:
    """The chosen plan and everything the report needs."""

    q: np.ndarray                        # (T+1, 6) rad
    X_OG: np.ndarray                     # (4, 4) grasp, object frame
    X_WO: np.ndarray                     # (T+1, 4, 4) executed object poses
    t_s: np.ndarray                      # (T+1,) s
    success: bool
    best: Candidate
    candidates: list
    metrics: dict
    terms: dict
    starts_info: list
    unreachable_phases: list
    timing: dict
    opening: float = 0.0                 # gripper opening while carrying, m
    phase: np.ndarray | None = None      # (T+1,) phase of each waypoint in [0, 1]


def _limits(ctx: PlanningContext, cfg: PlannerCfg):
    p = ctx.piper
    a = None if cfg.a_max is None else np.full(len(p.q_lower), cfg.a_max)
    return np.asarray(p.q_lower, float), np.asarray(p.q_upper, float), np.asarray(p.v_max, float), a


def q0_constraints(ctx: PlanningContext, obj, cfg: PlannerCfg | None, q0_start: np.ndarray) -> list:
    """The constraints on the grasp configuration q_0 that ``ctx``'s settings switch on
    (:mod:`~jfto_drake.planning.terms`): the classifier's logit floor, G's origin on the object (bound
    taken at the start's grasp ``q0_start``), the smooth grasp tests (unless ``cfg.grasp_geometry`` is
    "never") and the robot's clearance at the grasp."""
    from .terms.collision import GraspClearance
    from .terms.grasp_on_object import GraspOnObjectBound
    from .terms.grasp_score import GraspFeasibility
    from .terms.grasp_tests import GraspTests

    pc = ctx.cfg
    out = []
    logit = ctx.grasp_logit()
    if logit is not None and pc.grasp_feasibility_constraint:
        out.append(GraspFeasibility(ctx.grasp_model, pc.grasp_min_logit, logit))
    if pc.grasp_on_object_constraint and obj.grasp_points_O is not None and len(obj.grasp_points_O) > 0:
        with torch.no_grad():
            q0 = torch.as_tensor(np.asarray(q0_start, float).reshape(1, 1, -1))
            d0 = float(obj.grasp_distance(obj.grasp_and_object(q0)[1])[0])
        out.append(GraspOnObjectBound(obj.grasp_points_O, obj.cfg.grasp_contact_softmin_m,
                                      max(pc.grasp_on_object_tol_m, d0 + pc.grasp_on_object_slack_m),
                                      obj.cfg.grasp_contact_tol_m))
    gg = _grasp_geometry(ctx, cfg)
    if gg is not None:
        out.append(GraspTests(gg))
    rsc = ctx.robot_scene_collision()
    if rsc is not None and pc.grasp_clearance_min_m is not None:
        out.append(GraspClearance(ctx.fk, rsc, ctx.field, pc.grasp_clearance_min_m))
    return out


def add_q0_constraints(tp, ctx: PlanningContext, obj, constraints: list) -> None:
    """Bind each of ``constraints`` to q_0's variables (the first n_j flattened ones): the numpy form
    where the context uses it (one FK evaluation per q_0, shared with the objective's Drake cost),
    else torch autograd (:class:`~jfto_drake.planning.adapter.TorchJacobian`, exact reverse mode)."""
    from .adapter import TorchJacobian
    from .terms import Q0Grasp

    n_j = tp.q_vars.shape[1]
    q0g = None
    if ctx.uses_numpy():
        q0g = obj.q0_grasp if obj.q0_grasp is not None else Q0Grasp(ctx.fk, obj.X_WO_ref0)
    for c in constraints:
        f = c.numpy(q0g) if q0g is not None else None
        if f is None:
            f = TorchJacobian(lambda q0, c=c: c.torch(obj.grasp_and_object(q0)[1], q0[:, 0])[0], (1, 1, n_j))
        add_vector_constraint(tp, f, c.size, c.lo, c.hi, c.name, n_vars=n_j)


def _grasp_geometry(ctx: PlanningContext, cfg: PlannerCfg | None):
    """The context's smooth grasp tests, or None when it has none or ``cfg.grasp_geometry`` is "never"."""
    if cfg is not None and cfg.grasp_geometry == "never":
        return None
    return ctx.grasp_geometry()


def _add_clearance_constraint(tp, ctx: PlanningContext, obj) -> None:
    """The optional per-waypoint ``scene_clearance`` constraint
    (:func:`~jfto_drake.planning.terms.collision.scene_clearance_value_and_jac`)."""
    rsc = ctx.robot_scene_collision()
    if rsc is None or not ctx.cfg.clearance_constraint:
        return
    from jfto_drake.collision.windows import liftoff_waypoints

    from .terms.collision import scene_clearance_value_and_jac

    T1, n_j = tp.q_vars.shape
    frac = float(getattr(rsc, "liftoff_fraction", getattr(rsc.cfg, "liftoff_fraction", 0.1)))
    f = scene_clearance_value_and_jac(rsc, ctx.field, lambda q0: obj.grasp_and_object(q0)[1], T1, n_j,
                                      ctx.cfg.clearance_min_m, ctx.cfg.clearance_softmin_m,
                                      max(1, liftoff_waypoints(frac, T1)))
    add_vector_constraint(tp, f, T1, np.zeros(T1), np.full(T1, np.inf), "scene_clearance")


def _add_self_collision(tp, ctx: PlanningContext) -> None:
    """Drake self-collision lower bounds at every waypoint (named ``self_collision``)."""
    sc = ctx.self_collision()
    if sc is None:
        return
    for k, b in enumerate(sc.add_to(tp.prog, tp.q_vars)):
        tp.bindings[f"self_collision_t{k}"] = b


def _adam_score(ctx: PlanningContext, obj, cfg: PlannerCfg | None, q0_start: np.ndarray):
    """The objective minus the quadratic penalties of the constraints on q_0 that have one (Adam's form
    of them, :mod:`~jfto_drake.planning.terms`); the verification then checks the constraints."""
    penalised = [c for c in q0_constraints(ctx, obj, cfg, q0_start) if type(c).penalty is not Q0Constraint.penalty]
    if not penalised:
        return obj.score

    def score(q):
        X_OG = obj.grasp_and_object(q[:, :1])[1]
        out = obj.score(q)
        for c in penalised:
            out = out - c.penalty(X_OG, q[:, 0])
        return out

    return score


def lost_against_start(c: Candidate, max_loss: float | None) -> bool:
    """Whether ``c``'s objective is more than ``max_loss`` max(1, |v0|) above ``v0``, the objective
    at its start (its first recorded cost evaluation); False without a limit or a history."""
    h = [v for _, v in (c.history or []) if v is not None]
    if max_loss is None or not h or not np.isfinite(h[0]):
        return False
    return bool(c.objective > h[0] + max_loss * max(1.0, abs(h[0])))


def _snopt_without_grasp_tests(ctx: PlanningContext, cfg: PlannerCfg) -> bool:
    """Where the variable scaling and the lazy constraints apply: SNOPT, without the smooth grasp tests."""
    return cfg.solver == "snopt" and _grasp_geometry(ctx, cfg) is None


def _start_solver_cfg(ctx: PlanningContext, cfg: PlannerCfg):
    """The solver settings of :func:`build_start_program`'s programs: ``cfg``'s, with
    ``PlannerCfg.scaled_major_step_limit`` and ``scaled_qp_solver`` where the variable scaling applies
    and SNOPT's settings name no step limit or QP solver of their own."""
    scfg = cfg.solver_cfg()
    if not (_snopt_without_grasp_tests(ctx, cfg) and (cfg.q0_scale is not None or cfg.joint_scales is not None)):
        return scfg
    if cfg.scaled_major_step_limit is not None and scfg.major_step_limit is None:
        scfg = replace(scfg, major_step_limit=cfg.scaled_major_step_limit)
    if cfg.scaled_qp_solver is not None and scfg.qp_solver is None:
        scfg = replace(scfg, qp_solver=cfg.scaled_qp_solver)
    return scfg


def build_start_program(ctx: PlanningContext, cfg: PlannerCfg, start: Start, obj, q_init: np.ndarray,
                        lazy: bool = False):
    """The joint or distance method's waypoint program for ``start`` (objective ``obj``, initial guess
    ``q_init``): the joint limits, the cost, the optional scene clearance and self-collision, and
    unless ``lazy`` (:data:`LAZY_CONSTRAINTS`) the velocity and acceleration limits and the
    constraints on q_0 (the grasp-on-object bound taken at ``start``'s grasp); for SNOPT without the
    smooth grasp tests, the variable scaling (``PlannerCfg.q0_scale``)."""
    lo, hi, vmax, amax = _limits(ctx, cfg)
    tp = build_trajectory_program(len(start.q), lo, hi, None if lazy else vmax, ctx.dt,
                                  a_max=None if lazy else amax, q_init=q_init)
    add_cost(tp, obj.flat_cost(), f"jfto_{cfg.method}")
    if not lazy:
        add_q0_constraints(tp, ctx, obj, q0_constraints(ctx, obj, cfg, start.q[0]))
    _add_clearance_constraint(tp, ctx, obj)
    _add_self_collision(tp, ctx)
    if _snopt_without_grasp_tests(ctx, cfg):
        apply_variable_scaling(tp, cfg.q0_scale, cfg.joint_scales)
    return tp


#: the constraints that ``PlannerCfg.lazy_constraints`` leaves out of the first solve: the linear rows
#: of the velocity and acceleration limits and the (nonlinear) constraints on q_0
LAZY_CONSTRAINTS = ("velocity_limits", "acceleration_limits",
                    "grasp_feasibility", "grasp_on_object", "grasp_geometry", "grasp_clearance")


#: lazy constraints that a start may break and still be solved without them first: the objective itself
#: pushes the same way. ``grasp_feasibility`` is a floor on the classifier's logit, and S_G = sigma(logit)
#: - lam D_H rises with the logit (beta > 0). Measured (``jfto bench --parts solvers --seeds 3``: full
#: models, T = 32, one start, seeds 0-2 of hammer, whose first starts break it): the free solve held
#: every constraint on all three (objective -11.3710 / -11.3710 / -11.3698 against -11.3702 / -11.3702 /
#: -11.3730 with every constraint from the first step) and reached Adam's final objective 6.3-6.9x
#: sooner than Adam instead of 4.2-6.8x (the same hour). The solution is checked like any lazy constraint.
LAZY_DESPITE_START = ("grasp_feasibility",)

#: the lazy constraints that are linear rows. A start that breaks only these (and those of
#: ``LAZY_DESPITE_START``) keeps them imposed from the first step, and the nonlinear ones lazy: the
#: rows cost SNOPT little per iteration, the nonlinear constraints on q_0 most of it (stop 24, solder's
#: seed-2 start of the solver comparison, which breaks the velocity limits: 6.1 ms per evaluation with
#: every constraint, ~2 ms without the q_0 ones; SNOPT vs Adam on that pair 2.9x -> 7.5x and 3.9x -> 6.8x
#: in two same-hour A/B runs). Its solution is checked like any lazy one. Measured effects (stop 24):
#: Table I's solder joint row better (rotation 0.0311 -> 0.0231 rad over three seeds); ``jfto plan
#: --task solder`` now takes two passes (its first pass's grasps fail the geometric check; 4.6 -> 8.5
#: s) and gives a better plan (rotation 0.043 -> 0.019 rad, held in simulation).
LINEAR_LAZY_CONSTRAINTS = ("velocity_limits", "acceleration_limits")


def unbind_lazy_constraints(tp, keep=()) -> list:
    """Remove ``tp``'s bindings of :data:`LAZY_CONSTRAINTS` but those named in ``keep`` from its program
    (``tp.bindings`` and ``tp.constraints`` keep them, so :func:`lazy_constraint_violations` still checks
    them) and return them, in the order they were added, for :func:`bind_lazy_constraints` to impose
    them again. The program left (``keep`` empty) is :func:`build_start_program`'s ``lazy=True`` one (the
    same variables, bounds, cost, other constraints and scaling) without a second build (~0.5 ms per
    start)."""
    out = []
    for name, b in list(tp.bindings.items()):
        if name in LAZY_CONSTRAINTS and name not in keep:
            if tp.prog.RemoveConstraint(b) != 1:
                raise RuntimeError(f"constraint {name!r} was not in the program it was bound to")
            out.append(b)
    return out


def bind_lazy_constraints(tp, unbound: list) -> None:
    """Impose the ``unbound`` constraints (:func:`unbind_lazy_constraints`) on ``tp.prog`` again, in the
    program's original constraint order: the constraints added after the first of them are taken out
    and added back behind them, so SNOPT sees the rows in the order of a program built with every
    constraint (the order changes its iterates at rounding level)."""
    if not unbound:
        return
    from pydrake.solvers import BoundingBoxConstraint, Constraint

    out = {id(b) for b in unbound}
    names = list(tp.bindings)
    first = min(i for i, n in enumerate(names) if id(tp.bindings[n]) in out)
    tail = [tp.bindings[n] for n in names[first:]
            if isinstance(tp.bindings[n].evaluator(), Constraint)
            and not isinstance(tp.bindings[n].evaluator(), BoundingBoxConstraint)]
    for b in tail:
        if id(b) not in out:
            tp.prog.RemoveConstraint(b)
    for b in tail:
        tp.prog.AddConstraint(b)


def lazy_constraint_violations(tp, q: np.ndarray, tol: float, skip=(), only=None) -> list[str]:
    """Names of ``tp``'s constraints in :data:`LAZY_CONSTRAINTS` that ``q`` (T+1, n_j) violates by more
    than ``tol`` (absolute, in each constraint's own units: rad for the limits' rows; the bindings'
    own bounds). A constraint whose evaluation fails counts as violated. Those named in ``skip`` are
    not evaluated; with ``only``, only those named there are."""
    x = np.asarray(q, float).reshape(-1)
    out = []

    def wanted(name: str) -> bool:
        return name not in skip and (only is None or name in only)

    for name in ("velocity_limits", "acceleration_limits"):
        b = tp.bindings.get(name)
        if b is None or not wanted(name):
            continue
        e = b.evaluator()
        v = e.get_sparse_A() @ x  # the rows were added over tp.flat_vars (row-major q)
        if not np.all((v >= e.lower_bound() - tol) & (v <= e.upper_bound() + tol)):
            out.append(name)
    for a in tp.constraints:
        if a.name not in LAZY_CONSTRAINTS or not wanted(a.name):
            continue
        b = tp.bindings[a.name].evaluator()
        n_err = len(a.errors)
        g, _ = a.evaluate(x[:a.n])
        excess = np.maximum(np.asarray(b.lower_bound()) - g, g - np.asarray(b.upper_bound()))
        if len(a.errors) > n_err or not np.all(excess <= tol):
            out.append(a.name)
    return out


def solve_start(ctx: PlanningContext, cfg: PlannerCfg, start: Start, index: int) -> Candidate:
    """Solve one start with a Drake solver (snopt/ipopt/nlopt) for ``cfg.method``."""
    if cfg.parameterization == "bspline":  # control points instead of waypoints (bspline.py)
        from .bspline import solve_start_bspline

        return solve_start_bspline(ctx, cfg, start, index)
    lo, hi, vmax, amax = _limits(ctx, cfg)
    scfg = cfg.solver_cfg()
    if cfg.method in ("joint", "distance"):
        scfg = _start_solver_cfg(ctx, cfg)
        obj = ctx.objective(cfg.method, ref_demo=start.demo)
        if not (cfg.lazy_constraints and _snopt_without_grasp_tests(ctx, cfg)):
            r = solve_program(build_start_program(ctx, cfg, start, obj, start.q, lazy=False), scfg)
            return Candidate(r.q, r.objective, r.status, r.note, r.success, r.solve_s, r.evaluations, index,
                             start.demo, r.history, r.cost_errors)
        tp = build_start_program(ctx, cfg, start, obj, start.q, lazy=False)  # every constraint, scaled
        # what this path does beyond a plain solve (checking the start and the free solution, unbinding
        # and binding the lazy constraints) counts in the history and solve time; building the program
        # does not, as in a plain solve (``solve_program`` times from its first cost evaluation) and Adam
        t0 = time.perf_counter()
        tol = scfg.major_feasibility_tolerance
        # the constraints of LAZY_DESPITE_START are left out of the decision, so out of its timed check
        # too (the classifier's floor: ~0.5 ms); whether the start broke them is told in the status
        at_start = lazy_constraint_violations(tp, start.q, tol, skip=LAZY_DESPITE_START)

        def broke_note() -> str:  # after the timing: the report's words, not part of the solve
            despite = lazy_constraint_violations(tp, start.q, tol, only=LAZY_DESPITE_START)
            broken = [n for n in LAZY_CONSTRAINTS if n in at_start or n in despite]
            if not broken:
                return ""
            imposed = f"; {', '.join(at_start)} imposed from the first step" if at_start else ""
            return f" (the start broke {', '.join(broken)}{imposed})"

        if not set(at_start) <= set(LINEAR_LAZY_CONSTRAINTS):
            # the start breaks nonlinear ones: they may well bind, so impose every one from the first step.
            # Those of LAZY_DESPITE_START are checked at the start here, as the others were: SNOPT's first
            # evaluation of them, at the start, then reads the constraints' caches (no extra work, and the
            # same iterates as a check of all of them before the decision)
            lazy_constraint_violations(tp, start.q, tol, only=LAZY_DESPITE_START)
            pre = time.perf_counter() - t0
            r = solve_program(tp, scfg)
            solve_s = time.perf_counter() - t0
            return Candidate(r.q, r.objective, r.status, f"{r.note}; the start breaks {', '.join(at_start)}: "
                             "solved with every constraint", r.success, solve_s, r.evaluations,
                             index, start.demo, [(pre + t, v) for t, v in r.history], r.cost_errors)
        # the same program without them (one build, one cost); rows the start breaks stay imposed
        unbound = unbind_lazy_constraints(tp, keep=at_start)
        pre = time.perf_counter() - t0
        r1 = solve_program(tp, scfg)
        history = [(pre + t, v) for t, v in r1.history]
        violated = lazy_constraint_violations(tp, r1.q, tol)
        if not violated:
            solve_s = time.perf_counter() - t0
            return Candidate(r1.q, r1.objective, r1.status, f"{r1.note}; lazy constraints held unimposed{broke_note()}",
                             r1.success, solve_s, r1.evaluations, index, start.demo, history, r1.cost_errors)
        cost_errors_1 = [e for c in tp.costs for e in c.errors]  # the next solve resets the costs' counters
        bind_lazy_constraints(tp, unbound)
        tp.q_init = np.asarray(r1.q, float).copy()  # within the joint limits (SNOPT keeps its bounds)
        tp.prog.SetInitialGuess(tp.q_vars, tp.q_init)
        offset = time.perf_counter() - t0
        r2 = solve_program(tp, scfg)  # its errors: the costs' in this solve and every constraint's so far
        history += [(offset + t, v) for t, v in r2.history]
        solve_s = time.perf_counter() - t0
        note = f"{r1.solver_status} without the lazy constraints{broke_note()} ({', '.join(violated)} violated); " \
               f"{r2.note} with them"
        return Candidate(r2.q, r2.objective, r2.status, note, r2.success, solve_s,
                         r1.evaluations + r2.evaluations, index, start.demo, history, cost_errors_1 + r2.cost_errors)
    # sequential: stage 1 grasp at q_0, stage 2 trajectory with q_0 fixed
    obj1 = ctx.objective("sequential", ref_demo=start.demo, stage=1)
    tp1 = build_trajectory_program(1, lo, hi, None, ctx.dt, q_init=start.q[:1])
    add_cost(tp1, obj1.flat_cost(), "sequential_grasp")
    add_q0_constraints(tp1, ctx, obj1, q0_constraints(ctx, obj1, cfg, start.q[0]))
    r1 = solve_program(tp1, scfg)
    q_init = start.q.copy()
    q_init[0] = r1.q[0]
    obj2 = ctx.objective("sequential", ref_demo=start.demo, stage=2, stage2_demos=cfg.sequential_target)
    # the first step may need more than v_max dt to follow the new q_0: shift the guess
    q_init[1:] += (r1.q[0] - start.q[0])
    tp2 = build_trajectory_program(len(start.q), lo, hi, vmax, ctx.dt, a_max=amax, q_init=q_init, fix_q0=r1.q[0])
    add_cost(tp2, obj2.flat_cost(), "sequential_trajectory")
    _add_clearance_constraint(tp2, ctx, obj2)
    _add_self_collision(tp2, ctx)
    r2 = solve_program(tp2, scfg)
    return Candidate(r2.q, r2.objective, worse_status(r1.status, r2.status),
                     f"stage1 {r1.solver_status}; stage2 {r2.solver_status}",
                     r1.success and r2.success, r1.solve_s + r2.solve_s, r1.evaluations + r2.evaluations, index,
                     start.demo, r2.history, r1.cost_errors + r2.cost_errors)


def solve_adam_batch(ctx: PlanningContext, cfg: PlannerCfg, starts: list[Start]) -> list[Candidate]:
    """The paper's Algorithm 1 on all starts at once (joint or distance; sequential uses SNOPT stages)."""
    lo, hi, vmax, _ = _limits(ctx, cfg)
    out = []
    # the objective depends on the reference demo through X_WO_ref0: one batch per demo;
    # Algorithm 1 keeps the best candidate of each batch
    for demo in sorted({s.demo for s in starts}):
        idx = [i for i, s in enumerate(starts) if s.demo == demo]
        obj = ctx.objective(cfg.method, ref_demo=demo)
        r = solve_adam(_adam_score(ctx, obj, cfg, starts[idx[0]].q[0]), np.stack([starts[i].q for i in idx]), lo, hi, vmax, ctx.dt, cfg.adam)
        objective = float(-obj.score(torch.as_tensor(r.q)[None]).detach()[0])  # the objective itself, no penalty
        out.append(Candidate(r.q, objective, r.status, r.note, True, r.solve_s, r.evaluations, idx[r.best_index],
                             demo, r.history, []))
    return out


# -- workers --------------------------------------------------------------------------
_WORKER_CTX: dict = {}


def _worker_init(ctx_factory: Callable[[], PlanningContext]) -> None:
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    _WORKER_CTX["blas_limit"] = threadpool_limits(1)  # held for the worker's life
    _WORKER_CTX["ctx"] = ctx_factory()


def _worker_solve(cfg: PlannerCfg, start: Start, index: int) -> Candidate:
    return solve_start(_WORKER_CTX["ctx"], cfg, start, index)


def _solve_all(ctx, cfg, starts, ctx_factory, progress) -> list[Candidate]:
    if cfg.solver == "adam":
        return solve_adam_batch(ctx, cfg, starts)
    n = len(starts)
    if cfg.ray_address and ctx_factory is not None:
        from .ray_runner import solve_on_ray

        return solve_on_ray(cfg.ray_address, ctx_factory, cfg, starts, progress)
    if cfg.workers > 1 and n > 1 and ctx_factory is not None:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(cfg.workers, n), mp_context=mp.get_context("spawn"),
                                 initializer=_worker_init, initargs=(ctx_factory,)) as ex:
            futs = [ex.submit(_worker_solve, cfg, s, i) for i, s in enumerate(starts)]
            out = []
            for k, f in enumerate(futs):
                out.append(f.result())
                if progress:
                    progress(k + 1, n, {"stage": "solve"})
            return out
    out = []
    for i, s in enumerate(starts):
        out.append(solve_start(ctx, cfg, s, i))
        if progress:
            progress(i + 1, n, {"stage": "solve"})
    return out


# -- verification -----------------------------------------------------------------------
def default_path_checker(ctx: PlanningContext, interp: int = 10) -> Callable[[np.ndarray, np.ndarray], PathCheck]:
    """The collision module's Drake-geometry check (contract 5) as a :class:`PathCheck`.

    Scene clearance, self-collision and object-vs-arm contacts along the path
    interpolated ``interp`` times per segment; the Drake diagram is built once per scene.
    """
    from jfto_drake.collision import VerifyConfig, scene_verifier

    verifier = scene_verifier(ctx.piper, ctx.demos.scene_points_W, ctx.demos.object_points_O,
                              VerifyConfig(interp=interp))

    windows = ctx.collision_windows() if hasattr(ctx, "collision_windows") else None
    kw = {} if windows is None else {"windows": windows}

    def check(q: np.ndarray, X_OG: np.ndarray) -> PathCheck:
        r = verifier.verify(np.asarray(q, float), X_OG=X_OG, opening=ctx.opening, **kw)
        selfc = any(c.kind == "self" for c in r.collisions)
        where = "; ".join(f"{c.kind} {c.body_A}-{c.body_B} "
                          f"at waypoint {c.waypoint:.1f} ({c.distance_m:.4f} m)" for c in r.collisions[:3])
        def at(c):   # where a clearance is measured: the two bodies and the path position
            return None if c is None else {"bodies": [c.body_A, c.body_B], "waypoint": float(c.waypoint),
                                           "distance_m": float(c.distance_m)}

        return PathCheck(min_clearance_m=float(r.min_clearance_m), in_collision=not r.collision_free,
                         self_collision=bool(selfc), where=where,
                         details={"n_configurations": r.n_configurations, "min_clearance_at": at(r.worst_scene),
                                  "min_clearance_excl_rest_m": float(r.min_clearance_excl_rest_m),
                                  "min_clearance_excl_rest_at": at(r.worst_scene_excl_rest),
                                  "clearance_capped_m": float(verifier.cfg.query_distance)})

    return check


def _start_clearance(ctx: PlanningContext):
    """``q0 (B, 6) -> (B,)`` the robot's smooth-minimum clearance at the grasp, for ranking the starts."""
    rsc = ctx.robot_scene_collision()
    if rsc is None:
        return None
    from .terms.collision import robot_clearance_torch

    return robot_clearance_torch(rsc, ctx.field)


def initial_guesses(ctx: PlanningContext, cfg: PlannerCfg, grasp_checker: Callable | None = None,
                    progress: Callable | None = None) -> list[Start]:
    """The planner's ranked initial guesses (``cfg.n_starts``) for ``ctx``: batched IK along the
    demonstrations for every grasp candidate (:func:`~jfto_drake.planning.starts.make_starts_batched`),
    ranked by reach, grasp validity (the verification's geometric check and the smooth grasp
    tests), velocity limits and clearance at the grasp; the robot's own IK for stand-in FKs."""
    cands_O = ctx.X_OG_candidates if ctx.X_OG_candidates is not None else ctx.X_OG_human
    if cands_O is None or len(cands_O) == 0:
        from jfto_drake.errors import JftoError

        raise JftoError("no grasp candidates: the task has no human grasps and GPG found none")
    rng = np.random.default_rng(cfg.seed)
    order = np.arange(len(cands_O))
    if cfg.seed:  # other seeds: a different order of the candidates after the first
        order[1:] = rng.permutation(order[1:])
    cands_all, cands_O = cands_O, cands_O[order]
    rank_by = "t0" if (cfg.method == "sequential" and cfg.sequential_grasp == "t0") else "trajectory"
    if hasattr(ctx.fk, "X_WG_and_jacobian"):  # batched torch IK over every candidate
        from jfto_drake import geometry as G

        if rank_by == "t0":  # the sequential grasp: the best grasp score first (minus S_G, lower first)
            score = ctx.objective("sequential", stage=1).grasp_score
            with torch.no_grad():
                hd = -np.asarray(score(torch.as_tensor(cands_O, dtype=torch.float64)), float)
        else:
            hd = G.pose_distance(cands_O[:, None], ctx.X_OG_human[None], 0.5).min(1) \
                if len(ctx.X_OG_human) else None
        p = ctx.piper
        src = ctx.X_OG_candidate_sources
        src = None if src is None or len(src) != len(order) else np.asarray(src)[order]
        valid = ctx.X_OG_candidate_valid
        if grasp_checker is not None or valid is None or len(valid) != len(order):
            gcheck0 = grasp_checker or ctx.grasp_checker()
            valid = np.array([bool(gcheck0(X).valid) for X in cands_O])  # the verification's own grasp check
        else:
            valid = np.asarray(valid, bool)[order]
        gg = _grasp_geometry(ctx, cfg)
        if gg is not None:  # start inside the smooth grasp constraint's bounds where possible: rank 0
            # within all of them, 1 within all but flushness (cup: no reachable flush start; the
            # unflush human grasps ranked before its verified GPG grasp and none verified), 2 outside
            valid = np.where(valid, _grasp_geometry_rank(ctx, gg, cands_all, order), 2.0)
        kw = dict(seed=cfg.seed, pos_tol=cfg.reach_pos_tol_m, rot_tol=cfg.reach_rot_tol_rad,
                  v_max=np.asarray(p.v_max, float), dt=ctx.dt, clearance_q0=_start_clearance(ctx), rank_by=rank_by)
        cache = ctx.__dict__.setdefault("_starts_ik_cache", {})  # the second pass reuses the first's IK
        if len(cache) > 8:
            cache.clear()
        starts = make_starts_batched(ctx.fk, p.q_lower, p.q_upper, p.q_home, ctx.X_WO_demos, cands_O,
                                     cfg.n_starts, hd, valid=valid, sources=src, cache=cache, **kw)
        if gg is not None:  # grasps outside the smooth bounds: the nearest one within them (turned)
            gcheck1 = grasp_checker or ctx.grasp_checker()

            def follow(X_OG, demo):
                r = make_starts_batched(ctx.fk, p.q_lower, p.q_upper, p.q_home, ctx.X_WO_demos, X_OG[None], 1,
                                        demos_to_use=[demo], **kw)
                return r[0] if r else None

            def follow_many(X_OGs, demos):  # the same guesses as ``follow``, one IK pass for all
                return follow_grasps(ctx.fk, p.q_lower, p.q_upper, p.q_home, ctx.X_WO_demos, np.stack(X_OGs), demos,
                                     seed=cfg.seed, pos_tol=cfg.reach_pos_tol_m, rot_tol=cfg.reach_rot_tol_rad)

            reach = (lambda s: float(s.reached[0])) if rank_by == "t0" else None
            starts = reseat_starts(starts, gg, lambda X: bool(gcheck1(X).valid), follow, reach=reach,
                                   follow_many=follow_many)
    else:  # the robot's own IK, waypoint by waypoint
        starts = make_starts(ctx.piper, ctx.X_WO_demos, cands_O, cfg.n_starts, progress=progress, rank_by=rank_by)
    return starts


def _grasp_geometry_rank(ctx: PlanningContext, gg, X_OG: np.ndarray, order: np.ndarray) -> np.ndarray:
    """``gg.rank`` of the grasps ``X_OG`` (K, 4, 4) in ``order`` (:func:`~jfto_drake.planning.models.grasp_geometry_rank_cached`:
    once per grasp set in a process, and stored in the context's cache folder)."""
    from .models import grasp_geometry_rank_cached

    X = np.asarray(X_OG, float)
    key = (id(gg), X.shape, hash(np.ascontiguousarray(X).tobytes()))
    memo = ctx.__dict__.get("_grasp_geometry_rank")
    if memo is None or memo[0] != key:
        memo = ctx._grasp_geometry_rank = (key, grasp_geometry_rank_cached(gg, X, ctx.cache_dir))
    return memo[1][order]


def _rejected_grasp_geometrically(c: Candidate) -> bool:
    """The verification of ``c`` ran and its geometric grasp check rejected the grasp."""
    v = c.verification
    return v is not None and any(f.startswith("grasp rejected by the geometric check") for f in v.failures)


def _unflush(r: "PlanResult", cfg: PlannerCfg) -> str | None:
    """Why the chosen grasp of ``r`` is not flush enough to keep the first pass (None: it is, or unmeasured)."""
    v = r.best.verification
    seat = float(getattr(v, "grasp_seat_rotation_deg", np.nan))
    tilt = float(getattr(v, "grasp_flush_tilt_deg", np.nan))
    out = []
    if np.isfinite(seat) and seat > cfg.retry_seat_max_deg:
        out.append(f"closing seats the object by {seat:.1f} deg (> {cfg.retry_seat_max_deg:g})")
    if np.isfinite(tilt) and tilt > cfg.retry_tilt_max_deg:
        out.append(f"the surface under a pad tilts {tilt:.1f} deg (> {cfg.retry_tilt_max_deg:g})")
    return "; ".join(out) or None


def plan(ctx: PlanningContext, cfg: PlannerCfg, ctx_factory: Callable | None = None,
         path_checker: Callable | None = None, progress: Callable | None = None,
         starts: list[Start] | None = None, grasp_checker: Callable | None = None) -> PlanResult:
    """Plan ``ctx``'s task with ``cfg``; see the module docstring.

    ``path_checker(q, X_OG) -> PathCheck`` and ``grasp_checker(X_OG) -> GraspCheck`` replace
    the default verification checks (the collision module's Drake geometry and the grasp
    module's ``check_grasp``, :meth:`PlanningContext.grasp_checker`).

    With ``cfg.grasp_geometry == "retry"`` and a context that has the smooth grasp tests, a first
    pass plans without them; a second pass plans with them when none of the first pass's plans
    verifies and the geometric grasp check rejected one of them, or when its verified plan's grasp
    is not flush (:attr:`PlannerCfg.retry_seat_max_deg`, ``retry_tilt_max_deg``). Given ``starts``
    serve both passes. ``timing["passes"]`` lists each pass; ``timing`` totals both; the result is
    the second pass's unless only the first verified.
    """
    t0 = time.perf_counter()
    if cfg.grasp_geometry != "retry" or ctx.grasp_geometry() is None:
        r = _plan_pass(ctx, cfg, ctx_factory, path_checker, progress, starts, grasp_checker)
        r.timing["passes"] = [_pass_summary(r, _grasp_geometry(ctx, cfg) is not None)]
        return r
    from dataclasses import replace

    r1 = _plan_pass(ctx, replace(cfg, grasp_geometry="never"), ctx_factory, path_checker, progress, starts,
                    grasp_checker)
    passes = [_pass_summary(r1, False)]
    unflush = _unflush(r1, cfg) if r1.success else None
    if r1.success:
        passes[0]["unflush"] = unflush
    if (r1.success and unflush is None) or (not r1.success and
                                            not any(_rejected_grasp_geometrically(c) for c in r1.candidates)):
        r1.timing["passes"] = passes
        return r1
    r2 = _plan_pass(ctx, replace(cfg, grasp_geometry="always"), ctx_factory, path_checker, progress, starts,
                    grasp_checker)
    passes.append(_pass_summary(r2, True))
    # the second pass's plan unless only the first verified (then the first's, not flush)
    r = r1 if (r1.success and not r2.success) else r2
    passes[-1]["kept"] = r is r2
    r.timing["passes"] = passes
    for k in ("starts_s", "solve_s", "verify_s", "cost_evaluations"):
        r.timing[k] = r1.timing[k] + r2.timing[k]
    r.timing["total_s"] = time.perf_counter() - t0
    return r


def _pass_summary(r: PlanResult, grasp_geometry: bool) -> dict:
    return {"grasp_geometry": bool(grasp_geometry), "success": bool(r.success),
            "total_s": r.timing["total_s"], "starts_s": r.timing["starts_s"], "solve_s": r.timing["solve_s"],
            "verify_s": r.timing["verify_s"], "cost_evaluations": r.timing["cost_evaluations"],
            "candidates": len(r.candidates)}


def _plan_pass(ctx: PlanningContext, cfg: PlannerCfg, ctx_factory: Callable | None,
               path_checker: Callable | None, progress: Callable | None,
               starts: list[Start] | None, grasp_checker: Callable | None) -> PlanResult:
    """One pass of :func:`plan`: starts, solves, verification, metrics (``cfg.grasp_geometry`` as given)."""
    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    if starts is None:
        starts = initial_guesses(ctx, cfg, grasp_checker=grasp_checker, progress=progress)
    t_starts = time.perf_counter() - t0
    checker = path_checker or default_path_checker(ctx)
    gcheck = grasp_checker or ctx.grasp_checker()
    lo, hi, vmax, _ = _limits(ctx, cfg)
    gf = lambda X: float(np.asarray(ctx.grasp_model.feasibility(np.asarray(X)[None]))[0])  # noqa: E731

    def verify(c: Candidate) -> bool:
        if c.status == SolveStatus.NONFINITE or not np.all(np.isfinite(c.q)):  # never the solver's plan
            c.verification = verify_plan(np.full_like(np.asarray(c.q, float), np.nan), np.eye(4), lo, hi, vmax,
                                         ctx.dt, checker, gf, cfg.verify, gcheck)
            c.verification.failures = ["the solver returned non-finite joints; its initial guess is reported in "
                                       "their place and is not a plan"]
            return False
        X_WG = np.asarray(ctx.piper.X_WG_batch(c.q))
        X_OG, X_WO = executed_object_trajectory(X_WG, ctx.X_WO_demos[c.demo, 0])
        c.verification = verify_plan(c.q, X_OG, lo, hi, vmax, ctx.dt, checker, gf, cfg.verify, gcheck,
                                     X_WO_exec=X_WO, X_WO_demos=ctx.X_WO_demos, phase=ctx.phase)
        return bool(c.verification.success)

    best = None
    serial = cfg.solver != "adam" and not cfg.ray_address and (cfg.workers <= 1 or ctx_factory is None)
    t_verify = 0.0
    if cfg.stop_at_first_verified and serial:
        # starts in rank order, each verified right after its solve; the first verified plan that
        # did not lose much against its own start ends the loop, else the best verified wins
        cands = []
        for i, s in enumerate(starts):
            cands.append(solve_start(ctx, cfg, s, i))
            tv = time.perf_counter()
            ok = verify(cands[-1])
            t_verify += time.perf_counter() - tv
            if progress:
                progress(i + 1, len(starts), {"stage": "solve"})
            if ok:
                if best is None or cands[-1].objective < best.objective:
                    best = cands[-1]
                if not lost_against_start(cands[-1], cfg.first_verified_max_loss):
                    break
        t_solve = time.perf_counter() - t0 - t_starts - t_verify
    else:
        cands = _solve_all(ctx, cfg, starts, ctx_factory, progress)
        t_solve = time.perf_counter() - t0 - t_starts
        # verify in order of objective and stop at the first verified plan (the dense Drake
        # geometry check is the expensive part)
        for c in sorted(cands, key=lambda c: (not np.isfinite(c.objective), c.objective)):
            if verify(c):
                best = c
                break
        t_verify = time.perf_counter() - t0 - t_starts - t_solve
    if best is None:  # none verified: the best objective wins, success False
        best = min(cands, key=lambda c: (not np.isfinite(c.objective), c.objective))
    X_WG = np.asarray(ctx.piper.X_WG_batch(best.q))
    X_OG, X_WO = executed_object_trajectory(X_WG, ctx.X_WO_demos[best.demo, 0])
    metrics = plan_metrics(ctx, best, X_OG, X_WO, cfg.verify)
    terms = ctx.objective(cfg.method if cfg.method != "sequential" else "joint", ref_demo=best.demo) \
        .evaluate_numpy(best.q) if ctx.density is not None else {}
    # phases that no initial guess reached by IK (for any grasp tried)
    reached_any = np.any(np.stack([s.reached for s in starts]), axis=0) if starts else np.zeros(0, bool)
    unreachable = [float(ctx.phase[t]) for t in np.flatnonzero(~reached_any)]
    starts_info = [{"demo": s.demo, "grasp_index": s.grasp_index, "reach_fraction": s.reach_fraction,
                    "source": s.source} for s in starts]
    timing = {"total_s": time.perf_counter() - t0, "starts_s": t_starts, "solve_s": t_solve,
              "verify_s": t_verify, "best_solve_s": best.solve_s,
              "cost_evaluations": int(sum(c.evaluations for c in cands))}
    return PlanResult(q=best.q, X_OG=X_OG, X_WO=X_WO, t_s=np.arange(len(best.q)) * ctx.dt,
                      success=bool(best.verification.success), best=best, candidates=cands, metrics=metrics,
                      terms=terms, starts_info=starts_info, unreachable_phases=unreachable, timing=timing,
                      opening=float(ctx.opening), phase=np.asarray(ctx.phase, float))


def plan_metrics(ctx: PlanningContext, best: Candidate, X_OG: np.ndarray, X_WO: np.ndarray,
                 vcfg: VerifyCfg) -> dict:
    """Paper metrics and the report's metric fields for the chosen candidate."""
    from jfto_drake import geometry as G

    err = trajectory_errors(X_WO, ctx.X_WO_demos)
    v = best.verification
    m = {"avg_dist_diff_m": err["avg_dist_diff_m"], "avg_rot_diff_rad": err["avg_rot_diff_rad"],
         "closest_demonstration": err["closest_demonstration"],
         "follows_demonstration": bool(err["max_dist_diff_m"] <= vcfg.follow_tube_m),
         "max_dist_diff_m": err["max_dist_diff_m"], "follow_tube_m": float(vcfg.follow_tube_m)}
    if ctx.density is not None:
        lp = np.asarray(ctx.density.log_prob(X_WO, ctx.phase, exact=True), float)
        m["avg_log_density"] = float(lp.mean())
    else:
        m["avg_log_density"] = float("nan")
    m["grasp_feasibility"] = v.grasp_feasibility
    m["grasp_valid"] = v.grasp_valid
    m["grasp_to_object_m"] = v.grasp_to_object_m
    m["grasp_seat_rotation_deg"] = v.grasp_seat_rotation_deg   # flushness (reported, not checked)
    m["grasp_flush_tilt_deg"] = v.grasp_flush_tilt_deg
    m["grasp_contact_offset_m"] = v.grasp_contact_offset_m
    m["grasp_human_distance"] = float(G.pose_distance(X_OG[None], ctx.X_OG_human, 0.5).min()) \
        if len(ctx.X_OG_human) else float("nan")
    with torch.no_grad():
        obj = ctx.objective("distance", ref_demo=best.demo)
        t = obj.terms(torch.as_tensor(best.q)[None])
    m["collision_score"] = float(t["S_C"][0])
    m["smoothness_rad2"] = float(t["smooth"][0])
    m["min_clearance_m"] = v.min_clearance_m
    for k in ("min_clearance_at", "min_clearance_excl_rest_m", "min_clearance_excl_rest_at", "clearance_capped_m"):
        m[k] = v.path_details.get(k)
    m["joint_limit_violation_rad"] = v.joint_limit_violation_rad
    m["max_velocity_ratio"] = v.max_velocity_ratio
    return m
