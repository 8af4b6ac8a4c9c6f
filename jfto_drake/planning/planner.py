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
from .bspline import BsplineCfg  # parameterization='bspline': control points instead of waypoints
from .problem import SEQUENTIAL_TARGETS, PlanningContext, ProblemCfg
from .program import add_cost, add_vector_constraint, build_trajectory_program
from .solvers import SolveStatus, IpoptCfg, NloptCfg, SnoptCfg, solve_program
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
    #: serial Drake solves (workers 1, no Ray): the starts in rank order (the best IK guess first),
    #: each verified right after its solve, stopping at the first verified plan; False: solve every
    #: start, then verify in order of objective (the best verified objective wins)
    stop_at_first_verified: bool = True
    #: a first verified plan ends the loop only if its objective is at most this fraction of
    #: max(1, |v0|) above its own start's objective v0; one that lost more is kept and the next
    #: starts are solved too (the best verified wins). None: the first verified plan ends it
    first_verified_max_loss: float | None = 0.05
    #: SNOPT works on q_0 / q0_scale in the waypoint programs without the smooth grasp tests (Drake's
    #: ``SetVariableScaling``): q_0 moves the grasp and with it every later object pose, so the cost's
    #: curvature along q_0 is 10-1000x that along the other waypoints, and SNOPT's first quasi-Newton
    #: steps assume it uniform. Without it saw's SNOPT solve stalls at its start. None: unscaled
    #: (``docs/decisions.md``, "one solve path")
    q0_scale: float | None = 0.1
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
    #: and as a constraint on q_0 (Adam: a penalty). "retry": a first pass without them, a second pass
    #: with them when no plan of the first verifies and the geometric grasp check rejected one of its
    #: grasps, or when its verified grasp is not flush (``retry_seat_max_deg``, ``retry_tilt_max_deg``);
    #: ``timing.passes`` lists the passes. "always": one pass with them; "never": only the
    #: verification's check (``docs/decisions.md``, "plan again with the smooth grasp tests")
    grasp_geometry: str = "retry"
    #: "retry" keeps the first pass's plan when closing the pads turns the object by at most this and
    #: the surfaces under the pads tilt by at most ``retry_tilt_max_deg`` (``flushness.py``; NaN: kept)
    retry_seat_max_deg: float = 3.0
    retry_tilt_max_deg: float = 10.0
    #: how the sequential baseline ranks its grasps: "t0" (IK reaches the first waypoint, grasp
    #: validity, clearance at the grasp, then S_G: it chooses its grasp before its motion) or
    #: "trajectory" (the joint planner's ranking, reach along the whole demonstration first)
    sequential_grasp: str = "t0"
    #: what the sequential baseline's second stage minimises the distance to: "all" (the mean D_SE3 to
    #: every demonstration, as the distance baseline's S_T) or "reference" (the one demonstration its
    #: initial guess follows); Table I depends on it (``docs/decisions.md``)
    sequential_target: str = "all"
    #: the user's constraints (``jfto_drake.constraints``): in the waypoint programs (joint, distance,
    #: the sequential second stage), as penalties in Adam's score, and in the verification
    user_constraints: tuple = ()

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


def user_constraints(ctx: PlanningContext, cfg: PlannerCfg, obj=None, tp=None, score=None, verification=None,
                     plan: tuple | None = None):
    """Where ``cfg.user_constraints`` (:mod:`jfto_drake.constraints`) enter the planner: added to the
    waypoint program ``tp``; as penalties subtracted from Adam's ``score`` (the score is returned);
    checked on a solved ``plan`` ``(q, X_OG, X_WO)``, each recorded by name in ``verification`` (a
    broken one is a failure). Without user constraints nothing changes and ``score`` comes back."""
    if not cfg.user_constraints:
        return score
    from jfto_drake import constraints as UC

    if tp is not None:
        UC.add_to_program(tp, ctx, obj, cfg.user_constraints)
    if verification is not None:
        UC.verify_constraints(verification, ctx, cfg.user_constraints, *plan)
    if score is not None:
        pen = UC.adam_penalty(ctx, obj, cfg.user_constraints)
        return lambda q: score(q) - pen(q)
    return score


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


@dataclass(frozen=True)
class ProgramStrategy:
    """What one Drake program imposes and how it is solved; :func:`program_strategies` chooses it
    once per program. Every constraint the plan must meet is imposed from the first iteration; the
    verification checks the solution independently of them.

    ``cost``: the objective and its name in the program; ``n_waypoints``: T+1, or 1 for the
    sequential baseline's grasp stage; ``fix_q0``: q_0 pinned (its trajectory stage); ``limits``: the
    velocity (and acceleration) rows; ``q0_constraints``: the constraints on the grasp configuration
    (:func:`q0_constraints`); ``collision``: the per-waypoint scene clearance and self-collision
    constraints; ``solver``: the solver's settings; ``q0_scale``: SNOPT works on q_0 / q0_scale
    (``PlannerCfg.q0_scale``), None: unscaled."""

    cost_name: str
    objective: Any
    n_waypoints: int
    fix_q0: np.ndarray | None
    limits: bool
    q0_constraints: tuple
    collision: bool
    solver: Any
    q0_scale: float | None = None

    def build(self, ctx: PlanningContext, cfg: PlannerCfg, q_init: np.ndarray):
        """The :class:`~jfto_drake.planning.program.TrajectoryProgram` this strategy describes."""
        lo, hi, vmax, amax = _limits(ctx, cfg)
        tp = build_trajectory_program(self.n_waypoints, lo, hi, vmax if self.limits else None, ctx.dt,
                                      a_max=amax if self.limits else None, q_init=q_init, fix_q0=self.fix_q0)
        add_cost(tp, self.objective.flat_cost(), self.cost_name)
        if self.q0_constraints:
            add_q0_constraints(tp, ctx, self.objective, list(self.q0_constraints))
        if self.collision:
            _add_clearance_constraint(tp, ctx, self.objective)
            _add_self_collision(tp, ctx)
        if self.n_waypoints > 1:  # every waypoint program (not the sequential baseline's grasp stage)
            user_constraints(ctx, cfg, self.objective, tp=tp)
        if self.q0_scale is not None:
            for v in tp.q_vars[0]:
                tp.prog.SetVariableScaling(v, float(self.q0_scale))
        return tp


def waypoint_strategy(ctx: PlanningContext, cfg: PlannerCfg, start: Start, obj) -> ProgramStrategy:
    """The joint or distance method's program for ``start``: every waypoint free, the limits, the
    constraints on q_0 (the grasp-on-object bound taken at ``start``'s grasp), the collision ones;
    q_0 scaled for SNOPT where the smooth grasp tests are not held (with them, figure8's scaled
    second-pass plan verified but dropped the object in simulation)."""
    scale = cfg.q0_scale if cfg.solver == "snopt" and _grasp_geometry(ctx, cfg) is None else None
    return ProgramStrategy(f"jfto_{cfg.method}", obj, len(start.q), None, True,
                           tuple(q0_constraints(ctx, obj, cfg, start.q[0])), True, cfg.solver_cfg(), scale)


def _candidate(r, index: int, start: Start) -> Candidate:
    return Candidate(r.q, r.objective, r.status, r.note, r.success, r.solve_s, r.evaluations, index,
                     start.demo, r.history, r.cost_errors)


def solve_start(ctx: PlanningContext, cfg: PlannerCfg, start: Start, index: int) -> Candidate:
    """Solve one start with a Drake solver (snopt/ipopt/nlopt) for ``cfg.method``."""
    if cfg.parameterization == "bspline":  # control points instead of waypoints (bspline.py)
        from .bspline import solve_start_bspline

        return solve_start_bspline(ctx, cfg, start, index)
    if cfg.method in ("joint", "distance"):
        obj = ctx.objective(cfg.method, ref_demo=start.demo)
        s = waypoint_strategy(ctx, cfg, start, obj)
        return _candidate(solve_program(s.build(ctx, cfg, start.q), s.solver), index, start)
    # sequential: stage 1 the grasp at q_0, stage 2 the trajectory with q_0 fixed
    obj1 = ctx.objective("sequential", ref_demo=start.demo, stage=1)
    s1 = ProgramStrategy("sequential_grasp", obj1, 1, None, False,
                         tuple(q0_constraints(ctx, obj1, cfg, start.q[0])), False, cfg.solver_cfg())
    r1 = solve_program(s1.build(ctx, cfg, start.q[:1]), s1.solver)
    obj2 = ctx.objective("sequential", ref_demo=start.demo, stage=2, stage2_demos=cfg.sequential_target)
    # the first step may need more than v_max dt to follow the new q_0: shift the guess
    q_init = start.q + (r1.q[0] - start.q[0])
    s2 = ProgramStrategy("sequential_trajectory", obj2, len(start.q), r1.q[0], True, (), True, cfg.solver_cfg())
    r2 = solve_program(s2.build(ctx, cfg, q_init), s2.solver)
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
        score = user_constraints(ctx, cfg, obj, score=_adam_score(ctx, obj, cfg, starts[idx[0]].q[0]))
        r = solve_adam(score, np.stack([starts[i].q for i in idx]), lo, hi, vmax, ctx.dt, cfg.adam)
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
    from jfto_drake.collision import SceneVerifyCfg, scene_verifier

    verifier = scene_verifier(ctx.piper, ctx.demos.scene_points_W, ctx.demos.object_points_O,
                              SceneVerifyCfg(interp=interp))

    windows = ctx.collision_windows() if hasattr(ctx, "collision_windows") else None
    kw = {} if windows is None else {"windows": windows}

    def check(q: np.ndarray, X_OG: np.ndarray) -> PathCheck:
        from jfto_drake.task_models import grasp_carry_opening  # the opening follows from the grasp checked

        r = verifier.verify(np.asarray(q, float), X_OG=X_OG, opening=grasp_carry_opening(ctx, X_OG), **kw)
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
    """``gg.rank`` of the grasps ``X_OG`` (K, 4, 4) in ``order`` (:func:`~jfto_drake.task_models.grasp_geometry_rank_cached`:
    once per grasp set in a process, and stored in the context's cache folder)."""
    from jfto_drake.task_models import grasp_geometry_rank_cached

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
    def run_pass(c: PlannerCfg) -> PlanResult:
        return _plan_pass(ctx, c, ctx_factory, path_checker, progress, starts, grasp_checker)

    return plan_passes(run_pass, ctx, cfg)


def plan_passes(run_pass: Callable[[PlannerCfg], PlanResult], ctx: PlanningContext, cfg: PlannerCfg) -> PlanResult:
    """The passes of :func:`plan` around ``run_pass(cfg) -> PlanResult`` (one pass of the planner
    with that configuration): one pass, or with ``cfg.grasp_geometry == "retry"`` a first pass
    without the smooth grasp tests and a second with them when the first needs it."""
    t0 = time.perf_counter()
    if cfg.grasp_geometry != "retry" or ctx.grasp_geometry() is None:
        r = run_pass(cfg)
        r.timing["passes"] = [_pass_summary(r, _grasp_geometry(ctx, cfg) is not None)]
        return r
    from dataclasses import replace

    r1 = run_pass(replace(cfg, grasp_geometry="never"))
    passes = [_pass_summary(r1, False)]
    unflush = _unflush(r1, cfg) if r1.success else None
    if r1.success:
        passes[0]["unflush"] = unflush
    if (r1.success and unflush is None) or (not r1.success and
                                            not any(_rejected_grasp_geometrically(c) for c in r1.candidates)):
        r1.timing["passes"] = passes
        return r1
    r2 = run_pass(replace(cfg, grasp_geometry="always"))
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


def plan_verifier(ctx: PlanningContext, cfg: PlannerCfg, path_checker: Callable | None = None,
                  grasp_checker: Callable | None = None) -> Callable:
    """``check(q (T+1, n), demo) -> Verification``: the planner's verification of a plan whose object
    starts at demonstration ``demo``'s first pose (joint and velocity limits, the dense path check, the
    grasp checks, the reach of the demonstrated motion, the user's constraints; ``cfg.verify``'s
    tolerances). Non-finite joints fail without running the checks."""
    checker = path_checker or default_path_checker(ctx)
    gcheck = grasp_checker or ctx.grasp_checker()
    lo, hi, vmax, _ = _limits(ctx, cfg)
    gf = lambda X: float(np.asarray(ctx.grasp_model.feasibility(np.asarray(X)[None]))[0])  # noqa: E731

    def check(q: np.ndarray, demo: int):
        q = np.asarray(q, float)
        if not np.all(np.isfinite(q)):
            return verify_plan(np.full_like(q, np.nan), np.eye(4), lo, hi, vmax, ctx.dt, checker, gf, cfg.verify,
                               gcheck)
        X_WG = np.asarray(ctx.piper.X_WG_batch(q))
        X_OG, X_WO = executed_object_trajectory(X_WG, ctx.X_WO_demos[demo, 0])
        v = verify_plan(q, X_OG, lo, hi, vmax, ctx.dt, checker, gf, cfg.verify, gcheck,
                        X_WO_exec=X_WO, X_WO_demos=ctx.X_WO_demos, phase=ctx.phase)
        user_constraints(ctx, cfg, verification=v, plan=(q, X_OG, X_WO))
        return v

    return check


def _plan_pass(ctx: PlanningContext, cfg: PlannerCfg, ctx_factory: Callable | None,
               path_checker: Callable | None, progress: Callable | None,
               starts: list[Start] | None, grasp_checker: Callable | None) -> PlanResult:
    """One pass of :func:`plan`: starts, solves, verification, metrics (``cfg.grasp_geometry`` as given)."""
    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    if starts is None:
        starts = initial_guesses(ctx, cfg, grasp_checker=grasp_checker, progress=progress)
    t_starts = time.perf_counter() - t0
    check_plan = plan_verifier(ctx, cfg, path_checker, grasp_checker)

    def verify(c: Candidate) -> bool:
        if c.status == SolveStatus.NONFINITE or not np.all(np.isfinite(c.q)):  # never the solver's plan
            c.verification = check_plan(np.full_like(np.asarray(c.q, float), np.nan), c.demo)
            c.verification.failures = ["the solver returned non-finite joints; its initial guess is reported in "
                                       "their place and is not a plan"]
            return False
        c.verification = check_plan(c.q, c.demo)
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
                      opening=_carry_opening_at(ctx, X_OG), phase=np.asarray(ctx.phase, float))


def _carry_opening_at(ctx: PlanningContext, X_OG: np.ndarray) -> float:
    """The carrying opening of the plan: at its grasp (``models.grasp_carry_opening``)."""
    from jfto_drake.task_models import grasp_carry_opening

    return grasp_carry_opening(ctx, X_OG)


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
