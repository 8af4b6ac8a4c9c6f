"""Constraints a user adds to a plan: in the Drake program, in Adam's score, in the verification.

Every constraint is a :class:`UserConstraint` with

- ``name`` and ``window`` (the phases ``(lo, hi)``, inclusive, where it applies);
- ``add_to_program(pc)``: adds itself to a waypoint program (``pc`` a :class:`ProgramContext`:
  the ``MathematicalProgram``, the (T+1, 6) variable matrix, the phase of each waypoint, the
  robot's plant, differentiable object and gripper poses) and returns its bindings;
- ``penalty_torch(q, X_WO, X_WG)``: a differentiable penalty >= 0, zero where it holds (Adam);
- ``check(q, X_WO, phase, X_WG)``: ``{"name", "satisfied", "worst_violation", "where_phase", ...}``
  on a solved plan, computed from the plan alone (not from the solver's view of it).

Most constraints are rows ``g(q_t) <= 0`` per waypoint of their window
(:meth:`UserConstraint.residual_torch`), with the object pose ``X_WO(q_t) = X_WG(q_t) inv(X_OG(q_0))``.
Each row depends on its own waypoint and on q_0 (through the grasp): the Jacobian is one
backward pass per row kind with the grasp held (the waypoint blocks) plus central differences
over q_0's six joints through the grasp alone (cheap: one FK of q_0 and the rows' arithmetic). Configuration constraints
(:class:`FinalConfiguration`, :class:`InitialConfiguration`, :class:`JointBounds`) are
bounding boxes on the waypoint variables. :class:`Obstacles` (boxes, spheres, a point cloud)
enter the collision cost through :class:`ObstacleField` (the scene's field and the obstacles'
analytic distance combined by ``min``), a hard clearance row per waypoint in the program, and
the check on the densely interpolated path with the robot's fine sphere set and the whole
object cloud. :class:`DrakeHook` hands the program to a user's function.

The planner reads them from ``PlannerCfg.user_constraints`` through :func:`add_to_program`,
:func:`adam_penalty` and :func:`verify_constraints`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
import torch

from jfto_drake.errors import JftoError
from jfto_drake.geometry import lie_torch as GT


class ConstraintError(JftoError, ValueError):
    """A user constraint was given impossible or malformed settings (the message says which)."""


#: central-difference step (rad) of the rows' derivative in q_0 through the grasp
GRASP_FD_STEP = 1e-6

#: tolerance of :meth:`UserConstraint.check`, in the constraint's own units (rad or m): a plan
#: passes a constraint whose worst violation is at most this
CHECK_TOL = 1e-3


def _window(window, until_phase=None, from_phase=None) -> tuple[float, float]:
    lo, hi = (0.0, 1.0) if window is None else (float(window[0]), float(window[1]))
    if until_phase is not None:
        hi = float(until_phase)
    if from_phase is not None:
        lo = float(from_phase)
    if not (0.0 <= lo <= hi <= 1.0):
        raise ConstraintError(f"a phase window must satisfy 0 <= lo <= hi <= 1, got ({lo}, {hi})")
    return lo, hi


def _vec3(x, what: str) -> np.ndarray:
    a = np.asarray(x, float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConstraintError(f"{what} must be 3 finite numbers (m), got {x!r}")
    return a


def _pose(X, what: str) -> np.ndarray:
    X = np.asarray(X, float)
    if X.shape != (4, 4) or not np.all(np.isfinite(X)):
        raise ConstraintError(f"{what} must be a (4, 4) homogeneous transform, got shape {X.shape}")
    return X


# -- what the program builder hands a constraint -------------------------------------------
@dataclass
class ProgramContext:
    """What :meth:`UserConstraint.add_to_program` receives for one waypoint program.

    ``tp`` is the planner's :class:`~jfto_drake.planning.program.TrajectoryProgram`;
    ``prog`` its ``MathematicalProgram`` and ``q_vars`` the (T+1, 6) variables (row t is q_t,
    rad); ``phase`` (T+1,) the phase of each waypoint; ``piper`` the robot (``piper.plant`` a
    finalized ``MultibodyPlant``). ``poses_torch(q (1, T+1, 6))`` gives ``(X_WG, X_WO)`` (1, T+1, 4, 4) with the
    grasp held at its value at q_0 (detached); ``X_WO(q)`` the same in numpy.
    """

    tp: Any
    ctx: Any
    obj: Any

    @property
    def prog(self):
        return self.tp.prog

    @property
    def q_vars(self) -> np.ndarray:
        return self.tp.q_vars

    @property
    def phase(self) -> np.ndarray:
        return np.asarray(self.ctx.phase, float)[: self.q_vars.shape[0]]

    @property
    def piper(self):
        return self.ctx.piper

    @property
    def plant(self):
        return self.ctx.piper.plant

    def plant_context(self):
        """A fresh context of :attr:`plant` (for ``pydrake.multibody.inverse_kinematics`` constraints)."""
        return self.plant.CreateDefaultContext()

    def full_position_vars(self, t: int) -> np.ndarray:
        """The plant's position variables at waypoint ``t`` (``plant.num_positions()``, 8): the
        arm's six are ``q_vars[t]``, the two finger joints are extra variables held at the carry
        opening by a bounding box. Bind Drake's multibody constraints to these."""
        cache = self.tp.__dict__.setdefault("_full_position_vars", {})
        if t not in cache:
            p = self.piper
            x_ref = p.full_positions(np.zeros(6), float(self.ctx.opening))
            arm = [int(np.flatnonzero(np.abs(p.full_positions(np.eye(6)[j] * 0.1, float(self.ctx.opening))
                                             - x_ref) > 1e-12)[0]) for j in range(6)]
            fingers = [i for i in range(len(x_ref)) if i not in arm]
            extra = self.prog.NewContinuousVariables(len(fingers), f"fingers_{t}")
            b = self.prog.AddBoundingBoxConstraint(x_ref[fingers], x_ref[fingers], extra)
            b.evaluator().set_description(f"finger_positions_t{t}")
            self.prog.SetInitialGuess(extra, x_ref[fingers])
            out = np.empty(len(x_ref), dtype=object)
            out[arm] = self.q_vars[t]
            out[fingers] = extra
            cache[t] = out
        return cache[t]

    def X_WG_torch(self, q: torch.Tensor) -> torch.Tensor:
        """(B, T+1, 4, 4) the gripper frame G along ``q`` (B, T+1, 6)."""
        return self.ctx.fk.X_WG(q.reshape(-1, q.shape[-1])).reshape(*q.shape[:-1], 4, 4)

    def X_OG_torch(self, q0: torch.Tensor) -> torch.Tensor:
        """(B, 4, 4) the grasp taken at ``q0`` (B, 1, 6): the object starts where the reference
        demonstration starts."""
        return self.obj.grasp_and_object(q0)[1]

    def poses_torch(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(X_WG, X_WO)`` (B, T+1, 4, 4) along ``q`` (B, T+1, 6), the grasp taken at q_0."""
        X_WG = self.X_WG_torch(q)
        return X_WG, X_WG @ GT.se3_inverse(self.X_OG_torch(q[:, :1]))[:, None]

    def X_WO(self, q: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.poses_torch(torch.as_tensor(np.asarray(q, float)[None]))[1][0].numpy()


# -- the base class ----------------------------------------------------------------------
class UserConstraint:
    """A constraint over a phase window (see the module docstring).

    Subclasses give :meth:`residual_torch` (rows ``g <= 0`` per waypoint, in ``units``) or
    override :meth:`add_to_program`, :meth:`penalty_torch` and :meth:`check` themselves.
    ``penalty_weight`` scales Adam's penalty ``w sum relu(g + margin)^2``; ``penalty_margin``
    asks Adam for that much room inside the bound, since a quadratic penalty settles slightly
    outside it.
    """

    name: str = "constraint"
    window: tuple[float, float] = (0.0, 1.0)
    units: str = "m"
    penalty_weight: float = 1e4
    penalty_margin: float = 0.0
    #: configurations per segment the program's rows are taken at (1: the waypoints only); more
    #: keep a constraint between the waypoints too, where the verification checks the dense path
    program_samples: int = 1

    # the ctx-dependent parts (the object's up axis, the robot's spheres) are resolved here
    def bind(self, ctx) -> None:
        """Resolve what depends on the task (called by the planner before each use)."""

    def waypoints(self, phase: np.ndarray) -> np.ndarray:
        """Indices of the waypoints whose phase lies in :attr:`window`."""
        ph = np.asarray(phase, float)
        lo, hi = self.window
        return np.flatnonzero((ph >= lo - 1e-9) & (ph <= hi + 1e-9))

    def residual_torch(self, q: torch.Tensor, X_WG: torch.Tensor, X_WO: torch.Tensor) -> torch.Tensor:
        """(B, T+1, k) rows, ``<= 0`` where the constraint holds (units: :attr:`units`)."""
        raise NotImplementedError

    def violation_numpy(self, q: np.ndarray, X_WG: np.ndarray, X_WO: np.ndarray) -> np.ndarray:
        """(T+1,) how far each waypoint is outside the constraint (<= 0 inside), reported units."""
        with torch.no_grad():
            g = self.residual_torch(torch.as_tensor(q)[None], torch.as_tensor(X_WG)[None],
                                    torch.as_tensor(X_WO)[None])[0]
        return g.amax(-1).numpy()

    # -- the three uses ----------------------------------------------------------------
    def add_to_program(self, pc: ProgramContext) -> list:
        from jfto_drake.planning.program import add_vector_constraint

        idx = self.waypoints(pc.phase)
        if len(idx) == 0:
            return []
        T1, n_j = pc.q_vars.shape
        n = T1 * n_j
        # the configurations the rows are taken at: the window's waypoints and, with
        # ``program_samples`` > 1, points along each segment between two of them
        inw = set(int(t) for t in idx)
        ts, al = [], []
        for t in sorted(inw):
            ts.append(t)
            al.append(0.0)
            if t + 1 in inw:
                for a in np.arange(1, self.program_samples) / self.program_samples:
                    ts.append(t)
                    al.append(float(a))
        ts, al = np.asarray(ts), np.asarray(al)
        N = len(ts)
        W = np.zeros((N, T1))  # dense configurations = W @ q
        W[np.arange(N), ts] = 1.0 - al
        nxt = al > 0
        W[np.flatnonzero(nxt), ts[nxt] + 1] = al[nxt]
        Wt = torch.as_tensor(W)
        with torch.no_grad():
            z = torch.zeros(1, N, n_j, dtype=torch.float64)
            k = int(self.residual_torch(z, z.new_zeros(1, N, 4, 4) + torch.eye(4, dtype=z.dtype),
                                        z.new_zeros(1, N, 4, 4) + torch.eye(4, dtype=z.dtype)).shape[-1])

        def rows(Q, X_WG, X_OG):
            return self.residual_torch(Q, X_WG, X_WG @ GT.se3_inverse(X_OG)[:, None])[0]  # (N, k)

        def value_and_jac(x: np.ndarray):
            qn = np.asarray(x, float).reshape(1, T1, n_j)
            Q = (Wt @ torch.as_tensor(qn[0]))[None].requires_grad_(True)
            J = np.zeros((N * k, n))
            with torch.enable_grad():
                X_WG = pc.X_WG_torch(Q)
                X_OG = pc.X_OG_torch(torch.as_tensor(qn[:, :1])).detach()
                g = rows(Q, X_WG, X_OG)
                for j in range(k):  # with the grasp held, each row depends on its own configuration only
                    (gr,) = torch.autograd.grad(g[:, j].sum(), Q, retain_graph=j < k - 1, allow_unused=True)
                    gr = np.zeros((N, n_j)) if gr is None else gr[0].numpy()
                    # chain rule through the interpolation: d row_r / d q_t = W[r, t] * gr[r]
                    J[j::k] = (W[:, :, None] * gr[:, None, :]).reshape(N, n)
            with torch.no_grad():  # q_0's part through the grasp
                Qd, X_WGd = Q.detach(), X_WG.detach()
                for i in range(n_j):
                    gs = []
                    for h in (GRASP_FD_STEP, -GRASP_FD_STEP):
                        q0 = torch.tensor(qn[:, :1])
                        q0[0, 0, i] += h
                        gs.append(rows(Qd, X_WGd, pc.X_OG_torch(q0)).reshape(-1).numpy())
                    J[:, i] += (gs[0] - gs[1]) / (2 * GRASP_FD_STEP)
            return g.detach().numpy().reshape(-1), J

        m = N * k
        a = add_vector_constraint(pc.tp, value_and_jac, m, np.full(m, -np.inf), np.zeros(m), f"user:{self.name}")
        return [pc.tp.bindings[a.name]]

    def penalty_torch(self, q: torch.Tensor, X_WO: torch.Tensor, X_WG: torch.Tensor | None = None,
                      phase: np.ndarray | None = None) -> torch.Tensor:
        """(B,) ``penalty_weight * sum relu(g + penalty_margin)^2`` over the window's rows."""
        ph = np.linspace(0, 1, q.shape[1]) if phase is None else phase
        idx = torch.as_tensor(self.waypoints(ph))
        if len(idx) == 0:
            return torch.zeros(q.shape[0], dtype=q.dtype)
        g = self.penalty_rows_torch(q, X_WG, X_WO)[:, idx]
        return self.penalty_weight * (torch.relu(g + self.penalty_margin) ** 2).sum(dim=(1, 2))

    def penalty_rows_torch(self, q: torch.Tensor, X_WG: torch.Tensor, X_WO: torch.Tensor) -> torch.Tensor:
        """The rows Adam's penalty squares: :meth:`residual_torch` unless a constraint has rows in
        better-scaled units (the orientation cone: the angle, not its cosine)."""
        return self.residual_torch(q, X_WG, X_WO)

    def check(self, q: np.ndarray, X_WO: np.ndarray, phase: np.ndarray, X_WG: np.ndarray | None = None) -> dict:
        """``{"name", "satisfied", "worst_violation", "where_phase", "units", "window"}`` for a plan:
        ``worst_violation`` is the largest excess over the bound (<= 0 inside, units as
        ``units``), ``where_phase`` the phases where it exceeds :data:`CHECK_TOL`."""
        ph = np.asarray(phase, float)
        idx = self.waypoints(ph)
        v = np.asarray(self.violation_numpy(np.asarray(q, float), np.asarray(X_WG, float), np.asarray(X_WO, float)),
                       float).reshape(-1)[idx] if len(idx) else np.zeros(0)
        worst = float(v.max()) if v.size else 0.0
        bad = [round(float(ph[t]), 4) for t, vt in zip(idx, v) if not vt <= CHECK_TOL]
        return {"name": self.name, "satisfied": not bad, "worst_violation": worst, "where_phase": bad,
                "units": self.units, "window": [float(self.window[0]), float(self.window[1])]}


# -- orientation ---------------------------------------------------------------------------
class ObjectOrientationCone(UserConstraint):
    """The object's axis ``axis_O`` (in its own frame) stays within ``tol_rad`` of the world
    direction ``direction_W`` over ``window``.

    ``axis_O=None`` takes the object axis that points along ``direction_W`` at the first
    demonstration's start (so ``direction_W=(0, 0, 1)`` means "as upright as it stood").
    Program rows: ``cos(tol) - a_W . d <= 0`` (smooth); reported violation: the angle minus
    ``tol_rad`` (rad).
    """

    units = "rad"

    def __init__(self, direction_W=(0.0, 0.0, 1.0), tol_rad: float = 0.15, axis_O=None, window=None,
                 name: str | None = None, penalty_weight: float = 1e3):
        d = _vec3(direction_W, "direction_W")
        if np.linalg.norm(d) < 1e-9:
            raise ConstraintError("direction_W must not be zero")
        self.direction_W = d / np.linalg.norm(d)
        if not (0.0 <= float(tol_rad) < np.pi):
            raise ConstraintError(f"tol_rad must be in [0, pi), got {tol_rad}")
        self.tol_rad = float(tol_rad)
        self.axis_O = None if axis_O is None else _vec3(axis_O, "axis_O") / np.linalg.norm(_vec3(axis_O, "axis_O"))
        self.window = _window(window)
        self.name = name or f"orientation_cone({self.tol_rad:.3g} rad, phases {self.window[0]:g}-{self.window[1]:g})"
        self.penalty_weight = penalty_weight
        self.penalty_margin = 0.1 * self.tol_rad  # Adam: 10% of the cone inside (rad)

    def bind(self, ctx) -> None:
        if self.axis_O is None or getattr(self, "_axis_from_task", False):
            R0 = np.asarray(ctx.X_WO_demos[0, 0, :3, :3], float)
            self.axis_O = R0.T @ self.direction_W
            self._axis_from_task = True

    def _axis_W(self, X_WO):
        a = torch.as_tensor(self.axis_O, dtype=X_WO.dtype)
        return X_WO[..., :3, :3] @ a

    def residual_torch(self, q, X_WG, X_WO):
        c = self._axis_W(X_WO) @ torch.as_tensor(self.direction_W, dtype=X_WO.dtype)
        return (np.cos(self.tol_rad) - c)[..., None]

    def penalty_rows_torch(self, q, X_WG, X_WO):
        """The angle beyond ``tol_rad`` (rad), ``atan2(|a x d|, a . d)``: smooth away from the axis."""
        a = self._axis_W(X_WO)
        d = torch.as_tensor(self.direction_W, dtype=X_WO.dtype).expand_as(a)
        s = torch.linalg.norm(torch.linalg.cross(a, d) + 1e-12, dim=-1)
        return (torch.atan2(s, (a * d).sum(-1)) - self.tol_rad)[..., None]

    def tilt_rad(self, X_WO: np.ndarray) -> np.ndarray:
        """(T+1,) angle between the object's axis and ``direction_W`` (rad)."""
        a = np.asarray(X_WO, float)[..., :3, :3] @ self.axis_O
        return np.arccos(np.clip(a @ self.direction_W, -1.0, 1.0))

    def violation_numpy(self, q, X_WG, X_WO):
        return self.tilt_rad(X_WO) - self.tol_rad


class ObjectUpright(ObjectOrientationCone):
    """The object stays as upright as it stood at the start, within ``tol_rad``, over phases
    ``[from_phase, until_phase]`` (e.g. a cup keeps its water until it is over the bowl)."""

    def __init__(self, until_phase: float = 1.0, tol_rad: float = 0.15, from_phase: float = 0.0,
                 axis_O=None, name: str | None = None, penalty_weight: float = 1e3):
        w = _window(None, until_phase, from_phase)
        super().__init__((0.0, 0.0, 1.0), tol_rad, axis_O, w,
                         name or f"upright({tol_rad:.3g} rad, phases {w[0]:g}-{w[1]:g})", penalty_weight)


# -- positions -----------------------------------------------------------------------------
class _PointBox(UserConstraint):
    """A point of the object (``point_O``, default its origin) or of the gripper (G's origin)
    inside or outside an axis-aligned box ``center`` +- ``size / 2`` (m) over ``window``."""

    inside = True
    of = "object"

    def __init__(self, center, size, window=None, point_O=(0.0, 0.0, 0.0), margin_m: float = 0.0,
                 name: str | None = None, penalty_weight: float = 1e4):
        self.center, self.size = _vec3(center, "center"), _vec3(size, "size")
        if np.any(self.size <= 0):
            raise ConstraintError(f"size must be positive (m), got {self.size}")
        self.point_O = _vec3(point_O, "point_O")
        self.margin_m = float(margin_m)
        if self.inside and np.any(self.size <= 2 * self.margin_m):
            raise ConstraintError(f"margin_m {self.margin_m} leaves no room in a box of size {self.size}")
        self.window = _window(window)
        where = "in" if self.inside else "outside"
        self.name = name or f"{self.of}_{where}_box({np.round(self.center, 3).tolist()}, " \
                            f"phases {self.window[0]:g}-{self.window[1]:g})"
        self.penalty_weight = penalty_weight
        self.penalty_margin = 0.005

    def _point(self, X_WG, X_WO):
        X = X_WO if self.of == "object" else X_WG
        p = torch.as_tensor(self.point_O if self.of == "object" else np.zeros(3), dtype=X.dtype)
        return X[..., :3, :3] @ p + X[..., :3, 3]

    def residual_torch(self, q, X_WG, X_WO):
        p = self._point(X_WG, X_WO)
        c = torch.as_tensor(self.center, dtype=p.dtype)
        h = torch.as_tensor(self.size / 2, dtype=p.dtype)
        if self.inside:  # |p - c| <= h - margin, per axis
            return torch.cat([(p - c) - (h - self.margin_m), (c - p) - (h - self.margin_m)], dim=-1)
        return (self.margin_m - box_sdf_torch(p, c, h))[..., None]


class ObjectInBox(_PointBox):
    """The object's point ``point_O`` (default its origin) stays inside the box over ``window``."""

    inside, of = True, "object"


class ObjectOutsideBox(_PointBox):
    """The object's point ``point_O`` (default its origin) stays ``margin_m`` outside the box."""

    inside, of = False, "object"


class GripperInBox(_PointBox):
    """The gripper's frame G (between the pads) stays inside the box over ``window``."""

    inside, of = True, "gripper"


class GripperOutsideBox(_PointBox):
    """The gripper's frame G stays ``margin_m`` outside the box over ``window``."""

    inside, of = False, "gripper"


class PoseAtPhase(UserConstraint):
    """At the waypoint nearest ``phase`` the object pose is within ``pos_tol_m`` and
    ``rot_tol_rad`` of ``X_WO_target`` (4, 4) (hit a target at a phase). ``rot_tol_rad=None``
    constrains the position only."""

    units = "m / rad"

    def __init__(self, X_WO_target, phase: float, pos_tol_m: float = 0.01, rot_tol_rad: float | None = 0.1,
                 name: str | None = None, penalty_weight: float = 1e4):
        self.X = _pose(X_WO_target, "X_WO_target")
        if not 0.0 <= float(phase) <= 1.0:
            raise ConstraintError(f"phase must be in [0, 1], got {phase}")
        if not float(pos_tol_m) > 0 or (rot_tol_rad is not None and not float(rot_tol_rad) > 0):
            raise ConstraintError("pos_tol_m and rot_tol_rad must be positive")
        self.phase_target = float(phase)
        self.window = (self.phase_target, self.phase_target)
        self.pos_tol, self.rot_tol = float(pos_tol_m), None if rot_tol_rad is None else float(rot_tol_rad)
        self.name = name or f"pose_at_phase({self.phase_target:g})"
        self.penalty_weight = penalty_weight
        self.penalty_margin = 0.0

    def waypoints(self, phase):
        ph = np.asarray(phase, float)
        return np.array([int(np.argmin(np.abs(ph - self.phase_target)))])

    def residual_torch(self, q, X_WG, X_WO):
        X = torch.as_tensor(self.X, dtype=X_WO.dtype)
        d = X_WO[..., :3, 3] - X[:3, 3]
        rows = [((d * d).sum(-1) - self.pos_tol ** 2)[..., None] / (2 * self.pos_tol)]
        if self.rot_tol is not None:  # 1 - cos(angle) <= 1 - cos(tol)
            tr = (X[:3, :3] * X_WO[..., :3, :3]).sum(dim=(-1, -2))
            rows.append(((np.cos(self.rot_tol) - (tr - 1) / 2))[..., None])
        return torch.cat(rows, -1)

    def violation_numpy(self, q, X_WG, X_WO):
        X_WO = np.asarray(X_WO, float)
        dp = np.linalg.norm(X_WO[:, :3, 3] - self.X[:3, 3], axis=-1) - self.pos_tol
        if self.rot_tol is None:
            return dp
        tr = np.einsum("ij,tij->t", self.X[:3, :3], X_WO[:, :3, :3])
        da = np.arccos(np.clip((tr - 1) / 2, -1, 1)) - self.rot_tol
        return np.maximum(dp, da)

    def check(self, q, X_WO, phase, X_WG=None):
        out = super().check(q, X_WO, phase, X_WG)
        t = int(self.waypoints(phase)[0])
        X_WO = np.asarray(X_WO, float)
        out["position_error_m"] = float(np.linalg.norm(X_WO[t, :3, 3] - self.X[:3, 3]))
        out["rotation_error_rad"] = float(np.arccos(np.clip((np.trace(self.X[:3, :3].T @ X_WO[t, :3, :3]) - 1) / 2,
                                                            -1, 1)))
        return out


# -- joints --------------------------------------------------------------------------------
class JointBounds(UserConstraint):
    """Extra joint bounds ``lower <= q_t <= upper`` (rad, (6,); None or +-inf entries: no bound)
    at every waypoint of ``window``. Linear: bounding boxes in the program."""

    units = "rad"

    def __init__(self, lower=None, upper=None, window=None, name: str | None = None, penalty_weight: float = 1e4):
        lo = np.full(6, -np.inf) if lower is None else np.array([-np.inf if v is None else v for v in lower], float)
        hi = np.full(6, np.inf) if upper is None else np.array([np.inf if v is None else v for v in upper], float)
        if lo.shape != (6,) or hi.shape != (6,):
            raise ConstraintError(f"lower and upper must have one entry per joint (6), got {lo.shape}, {hi.shape}")
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            raise ConstraintError(f"joint bounds need lower <= upper on every joint, got {lo} and {hi}")
        self.lower, self.upper = lo, hi
        self.window = _window(window)
        self.name = name or f"joint_bounds(phases {self.window[0]:g}-{self.window[1]:g})"
        self.penalty_weight = penalty_weight
        self.penalty_margin = 1e-3

    def bounds_at(self, t: int, n_waypoints: int) -> tuple[np.ndarray, np.ndarray]:
        return self.lower, self.upper

    def add_to_program(self, pc: ProgramContext) -> list:
        out = []
        T1 = pc.q_vars.shape[0]
        for t in self.waypoints(pc.phase):
            lo, hi = self.bounds_at(int(t), T1)
            b = pc.prog.AddBoundingBoxConstraint(lo, hi, pc.q_vars[t])
            b.evaluator().set_description(f"user:{self.name}:t{t}")
            out.append(b)
        return out

    def residual_torch(self, q, X_WG, X_WO):
        lo = torch.as_tensor(np.where(np.isfinite(self.lower), self.lower, -1e9), dtype=q.dtype)
        hi = torch.as_tensor(np.where(np.isfinite(self.upper), self.upper, 1e9), dtype=q.dtype)
        return torch.cat([lo - q, q - hi], -1)


class _ConfigurationAt(JointBounds):
    """``q_t`` at one end fixed (``q`` within ``tol_rad`` per joint) or bounded (``lower``/``upper``)."""

    at_end = True

    def __init__(self, q=None, tol_rad: float = 0.0, lower=None, upper=None, name: str | None = None,
                 penalty_weight: float = 1e4):
        if q is not None:
            q = np.asarray(q, float).reshape(-1)
            if q.shape != (6,) or not np.all(np.isfinite(q)):
                raise ConstraintError(f"q must be 6 finite joint angles (rad), got {q!r}")
            if not float(tol_rad) >= 0:
                raise ConstraintError(f"tol_rad must be >= 0, got {tol_rad}")
            lower, upper = q - float(tol_rad), q + float(tol_rad)
        elif lower is None and upper is None:
            raise ConstraintError("give q (with tol_rad) or lower/upper bounds")
        self.q_target = q
        w = (1.0, 1.0) if self.at_end else (0.0, 0.0)
        super().__init__(lower, upper, w, name or ("final_configuration" if self.at_end else "initial_configuration"),
                         penalty_weight)

    def waypoints(self, phase):
        return np.array([len(np.asarray(phase)) - 1 if self.at_end else 0])


class FinalConfiguration(_ConfigurationAt):
    """The last waypoint's joints: ``q`` within ``tol_rad`` on every joint, or within ``lower``/``upper``."""

    at_end = True


class InitialConfiguration(_ConfigurationAt):
    """The first waypoint's joints (so the grasp): ``q`` within ``tol_rad``, or within ``lower``/``upper``."""

    at_end = False


# -- obstacles -----------------------------------------------------------------------------
def box_sdf_torch(p: torch.Tensor, center: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """Signed distance (m) of points ``p`` (..., 3) to the box ``center`` +- ``half``."""
    d = (p - center).abs() - half
    outside = torch.linalg.norm(torch.clamp(d, min=0.0) + 1e-12 * (d > 0), dim=-1)
    inside = torch.clamp(d.amax(-1), max=0.0)
    return outside + inside


@dataclass
class Obstacles(UserConstraint):
    """Extra obstacles the plan must clear by ``margin_m``: axis-aligned ``boxes`` ((center, size),
    m), ``spheres`` ((center, radius)) and a point cloud ``points_W`` (M, 3) m.

    They enter (i) the collision cost S_C, through :class:`ObstacleField` (the API wraps the
    task's field), (ii) the program as one row per waypoint: the smooth minimum (temperature
    ``softmin_m``, a lower bound) of the clearance of the robot's collision spheres and the
    carried object's points to the obstacles ``>= margin_m``, (iii) the check: the exact
    minimum over the robot's fine sphere set and the whole object cloud on the path
    interpolated ``interp`` times per segment.
    """

    boxes: Sequence = ()
    spheres: Sequence = ()
    points_W: Any = None
    margin_m: float = 0.005
    window: tuple = (0.0, 1.0)
    name: str = "obstacles"
    #: the smooth minimum's temperature (m): a lower bound of the exact clearance, smooth enough for
    #: SNOPT (measured on the toy arm of tests/test_constraints.py, a 1 cm ball on the path: 1 mm left
    #: 5.7 mm of violation at SNOPT's iteration limit, 5 mm 0.3 mm, 10 mm none with 8 mm to spare)
    softmin_m: float = 0.005
    interp: int = 10
    penalty_weight: float = 1e5
    penalty_margin: float = 0.003
    units: str = "m"
    program_samples: int = 4

    def __post_init__(self) -> None:
        self.boxes = [(_vec3(c, "box center"), _vec3(s, "box size")) for c, s in self.boxes]
        if any(np.any(s <= 0) for _, s in self.boxes):
            raise ConstraintError("every box size must be positive (m)")
        self.spheres = [(_vec3(c, "sphere center"), float(r)) for c, r in self.spheres]
        if any(not r > 0 for _, r in self.spheres):
            raise ConstraintError("every sphere radius must be positive (m)")
        if self.points_W is not None:
            P = np.asarray(self.points_W, float)
            if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0 or not np.all(np.isfinite(P)):
                raise ConstraintError(f"points_W must be (M, 3) finite points (m), got shape {P.shape}")
            self.points_W = P
        if not (self.boxes or self.spheres or self.points_W is not None):
            raise ConstraintError("Obstacles needs at least one box, sphere or point")
        self.window = _window(self.window)
        self._rsc = None
        self._piper = None

    # the analytic distance -------------------------------------------------------------
    def distance_torch(self, p: torch.Tensor) -> torch.Tensor:
        """(...,) signed distance (m) of points ``p`` (..., 3) to the nearest obstacle."""
        ds = []
        for c, s in self.boxes:
            ds.append(box_sdf_torch(p, torch.as_tensor(c, dtype=p.dtype), torch.as_tensor(s / 2, dtype=p.dtype)))
        for c, r in self.spheres:
            ds.append(torch.linalg.norm(p - torch.as_tensor(c, dtype=p.dtype), dim=-1) - r)
        if self.points_W is not None:
            P = torch.as_tensor(self.points_W, dtype=p.dtype)
            flat = p.reshape(-1, 3)
            ds.append(torch.cdist(flat, P).amin(-1).reshape(p.shape[:-1]))
        return torch.stack(ds, -1).amin(-1)

    def distance_numpy(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance (N,) and gradient (N, 3) at points ``p`` (N, 3)."""
        t = torch.as_tensor(np.asarray(p, float).reshape(-1, 3)).requires_grad_(True)
        with torch.enable_grad():
            d = self.distance_torch(t)
            (g,) = torch.autograd.grad(d.sum(), t)
        return d.detach().numpy(), g.numpy()

    # the robot and object points -------------------------------------------------------
    def bind(self, ctx) -> None:
        self._rsc = ctx.robot_scene_collision()
        self._piper = ctx.piper
        self._object_points_O = np.asarray(ctx.demos.object_points_O, float)
        self._opening = float(ctx.opening)
        self._fk = ctx.fk
        if self._rsc is None and not (hasattr(ctx.fk, "sphere_centers_W") and hasattr(ctx.fk, "radii")):
            raise ConstraintError("extra obstacles need the robot's collision spheres: a Piper context "
                                  "(its RobotSceneCollision) or an FK with sphere_centers_W(q) and radii")

    def _points_torch(self, q: torch.Tensor, X_OG: torch.Tensor):
        """The robot's spheres and the carried object's points (B, T+1, P, 3), their radii (P,) and
        which count (B, T+1, P): the collision module's set, or a stand-in FK's spheres plus the
        object's cloud."""
        if self._rsc is not None:
            return self._rsc.points_W(q, X_OG)
        B, T1 = q.shape[:2]
        c = self._fk.sphere_centers_W(q.reshape(B * T1, -1)).reshape(B, T1, -1, 3)
        X_WO = self._fk.X_WG(q.reshape(B * T1, -1)).reshape(B, T1, 4, 4) @ GT.se3_inverse(X_OG)[:, None]
        P = torch.as_tensor(self._object_points_O, dtype=q.dtype)
        o = (X_WO[..., :3, :3] @ P.T + X_WO[..., :3, 3:4]).transpose(-1, -2)
        pts = torch.cat([c, o], dim=2)
        radii = torch.cat([torch.as_tensor(self._fk.radii, dtype=q.dtype), torch.zeros(len(P), dtype=q.dtype)])
        return pts, radii, torch.ones(pts.shape[:3], dtype=torch.bool)

    def _clearances_torch(self, q: torch.Tensor, X_WG: torch.Tensor, X_WO: torch.Tensor) -> torch.Tensor:
        X_OG = (GT.se3_inverse(X_WO[:, 0]) @ X_WG[:, 0])
        pts, radii, active = self._points_torch(q, X_OG)
        d = self.distance_torch(pts) - radii
        return torch.where(active, d, torch.full_like(d, 1.0))

    def residual_torch(self, q, X_WG, X_WO):
        d = self._clearances_torch(q, X_WG, X_WO)
        tau = self.softmin_m
        soft = -tau * torch.logsumexp(-d / tau, dim=-1)
        return (self.margin_m - soft)[..., None]

    def penalty_torch(self, q, X_WO, X_WG=None, phase=None):
        """The squared shortfall of clearance at the window's waypoints and ``program_samples``
        points along each segment between them (as the program's rows)."""
        ph = np.linspace(0, 1, q.shape[1]) if phase is None else phase
        idx = self.waypoints(ph)
        seg = idx[np.isin(idx + 1, idx)]
        a = torch.as_tensor(np.arange(1, self.program_samples) / self.program_samples, dtype=q.dtype)
        between = (q[:, seg, None] + a[:, None] * (q[:, seg + 1] - q[:, seg])[:, :, None]).reshape(q.shape[0], -1, q.shape[2])
        Q = torch.cat([q[:, :1], q[:, idx], between], dim=1)  # q_0 first: the grasp is read from it
        X_OG = GT.se3_inverse(X_WO[:, 0]) @ X_WG[:, 0]
        pts, radii, active = self._points_torch(Q, X_OG)
        d = torch.where(active, self.distance_torch(pts) - radii, torch.full_like(pts[..., 0], 1.0))[:, 1:]
        return self.penalty_weight * (torch.relu(self.margin_m + self.penalty_margin - d) ** 2).sum(dim=(1, 2))

    def violation_numpy(self, q, X_WG, X_WO):
        """(T+1,) ``margin_m`` minus the exact clearance, the worst of the dense configurations
        after each waypoint (the fine sphere set and the whole object cloud)."""
        q = np.asarray(q, float)
        X_OG = np.linalg.inv(np.asarray(X_WO[0], float)) @ np.asarray(X_WG[0], float)
        s = np.linspace(0.0, 1.0, self.interp, endpoint=False)
        out = np.full(len(q), -np.inf)
        P_O = self._object_points_O
        X_GO = np.linalg.inv(X_OG)
        if self._rsc is None:  # a stand-in FK: its spheres and the object's cloud on the dense path
            dense = np.vstack([(q[:-1, None] + s[:, None] * (q[1:] - q[:-1])[:, None]).reshape(-1, q.shape[1]), q[-1:]])
            with torch.no_grad():
                qt = torch.as_tensor(dense.reshape(1, -1, q.shape[1]))
                d = self._clearances_torch(qt, self._fk.X_WG(qt[0])[None],
                                           self._fk.X_WG(qt[0])[None] @ torch.as_tensor(np.linalg.inv(X_OG)))[0]
            d = d.amin(-1).numpy()
            return np.array([self.margin_m - d[t * len(s):(t + 1) * len(s)].min() if t < len(q) - 1
                             else self.margin_m - d[-1] for t in range(len(q))])
        for t in range(len(q)):
            seg = [q[t]] if t == len(q) - 1 else [q[t] + a * (q[t + 1] - q[t]) for a in s]
            worst = np.inf
            for qq in seg:
                c, r = self._sphere_centers(qq)
                d = self.distance_numpy(c)[0] - r
                X_WG_q = self._piper.X_WG(qq)
                pw = (X_WG_q @ X_GO)[:3, :3] @ P_O.T + (X_WG_q @ X_GO)[:3, 3:4]
                d_obj = self.distance_numpy(pw.T)[0]
                worst = min(worst, float(d.min()), float(d_obj.min()))
            out[t] = self.margin_m - worst
        return out

    def _sphere_centers(self, q: np.ndarray):
        ss = self._piper.sphere_set
        poses = self._piper.link_poses(q, self._opening)
        centers, radii = [], []
        for link, c, r in _spheres(ss):
            X = poses[link]
            centers.append(X[:3, :3] @ c + X[:3, 3])
            radii.append(r)
        return np.asarray(centers), np.asarray(radii)

    def check(self, q, X_WO, phase, X_WG=None):
        out = super().check(q, X_WO, phase, X_WG)
        out["min_clearance_m"] = float(self.margin_m - out["worst_violation"])
        return out

    def surface_points(self, spacing: float = 0.01) -> np.ndarray:
        """Points on the obstacles' surfaces (for drawing)."""
        pts = []
        for c, s in self.boxes:
            n = np.maximum(2, np.ceil(s / spacing).astype(int))
            g = np.stack(np.meshgrid(*[np.linspace(-h, h, k) for h, k in zip(s / 2, n)], indexing="ij"), -1).reshape(-1, 3)
            on = np.any(np.isclose(np.abs(g), s / 2), axis=1)
            pts.append(c + g[on])
        for c, r in self.spheres:
            k = max(20, int(4 * np.pi * r * r / spacing ** 2))
            v = np.random.default_rng(0).normal(size=(k, 3))
            pts.append(c + r * v / np.linalg.norm(v, axis=1, keepdims=True))
        if self.points_W is not None:
            pts.append(self.points_W)
        return np.concatenate(pts)


def _spheres(sphere_set):
    """(link, center in the link (3,), radius) of every sphere of the robot's ``SphereSet``."""
    return [(link, c, float(r)) for link, c, r in zip(sphere_set.link_names, np.asarray(sphere_set.centers_L, float),
                                                       np.asarray(sphere_set.radii, float))]


def AvoidBox(center, size, margin_m: float = 0.005, window=None, name: str | None = None) -> Obstacles:
    """An axis-aligned box obstacle (``center``, ``size`` m) the robot and the carried object clear by
    ``margin_m`` (an :class:`Obstacles` with one box)."""
    return Obstacles(boxes=[(center, size)], margin_m=margin_m, window=window or (0.0, 1.0),
                     name=name or f"avoid_box({np.round(np.asarray(center, float), 3).tolist()})")


class ObstacleField:
    """A scene distance field combined with :class:`Obstacles` by ``min`` (m): what the collision
    cost and the planner's scene constraints read once the user adds obstacles. The task's
    cached field stays as it is; the obstacles' distance is analytic."""

    def __init__(self, base, obstacles: Sequence[Obstacles]):
        self.base, self.obstacles = base, list(obstacles)
        if hasattr(base, "points_W"):
            self.points_W = base.points_W

    def distance_torch(self, p):
        d = self.base.distance_torch(p)
        for o in self.obstacles:
            d = torch.minimum(d, o.distance_torch(p))
        return d

    def distance_and_gradient(self, p):
        d, g = self.base.distance_and_gradient(p)
        d, g = np.array(d, float), np.array(g, float)
        for o in self.obstacles:
            do, go = o.distance_numpy(p)
            closer = do < d
            d = np.where(closer, do, d)
            g = np.where(closer[:, None], go, g)
        return d, g

    def distance(self, p):
        return self.distance_and_gradient(np.asarray(p, float).reshape(-1, 3))[0]

    def gradient(self, p):
        return self.distance_and_gradient(np.asarray(p, float).reshape(-1, 3))[1]

    def __getattr__(self, name):
        return getattr(self.__dict__["base"], name)


# -- the raw hook ---------------------------------------------------------------------------
class DrakeHook(UserConstraint):
    """``fn(pc)`` adds pydrake constraints to the waypoint program itself and returns their
    bindings (:class:`ProgramContext` ``pc``: ``pc.prog``, ``pc.q_vars``, ``pc.plant``,
    ``pc.plant_context()``, ``pc.full_position_vars(t)``, ``pc.phase``).

    The check calls ``fn`` again on a fresh program with the same variables and evaluates
    every returned binding at the plan (bounds within :data:`CHECK_TOL`); Adam gets the same
    bindings as a penalty (their values and Drake's AutoDiff gradients). ``fn`` must therefore
    be callable more than once and return every binding it adds. Example: G's origin at
    waypoint 16 within 2 cm of a point::

        from pydrake.multibody.inverse_kinematics import PositionConstraint

        def nail(pc):
            t = 16
            p = pc.plant
            c = PositionConstraint(p, p.world_frame(), target - 0.02, target + 0.02,
                                   p.GetFrameByName("G"), np.zeros(3), pc.plant_context())
            return [pc.prog.AddConstraint(c, pc.full_position_vars(t))]

        planner.constrain(jfto.DrakeHook(nail, name="reach_nail"))

    or a plain ``pc.prog.AddLinearConstraint(pc.q_vars[-1, 0] - pc.q_vars[0, 0] >= 0.5)``.
    """

    units = "constraint units"

    def __init__(self, fn: Callable, name: str = "drake_hook", penalty_weight: float = 1e4):
        if not callable(fn):
            raise ConstraintError("DrakeHook needs a function fn(program_context) -> list of bindings")
        self.fn, self.name, self.penalty_weight = fn, name, penalty_weight
        self.window = (0.0, 1.0)
        self.penalty_margin = 0.0
        self._ctx = None

    def bind(self, ctx) -> None:
        self._ctx = ctx

    def add_to_program(self, pc: ProgramContext) -> list:
        out = self.fn(pc)
        out = [] if out is None else list(out) if isinstance(out, (list, tuple)) else [out]
        for b in out:
            try:
                b.evaluator().set_description(f"user:{self.name}")
            except Exception:  # noqa: BLE001 - a binding without a settable description keeps its own
                pass
        return out

    def _fresh(self, n_waypoints: int):
        """A program of ``n_waypoints`` x 6 variables with ``fn``'s bindings, and the waypoint of
        each of their variables."""
        from pydrake.solvers import MathematicalProgram

        from jfto_drake.planning.program import TrajectoryProgram

        cache = getattr(self, "_fresh_cache", None)
        if cache is not None and cache[0] == n_waypoints:
            return cache[1]
        prog = MathematicalProgram()
        q = prog.NewContinuousVariables(n_waypoints, 6, "q")
        tp = TrajectoryProgram(prog=prog, q_vars=q, dt=1.0)
        pc = ProgramContext(tp=tp, ctx=self._ctx, obj=None)
        bindings = self.add_to_program(pc)
        if not bindings:
            raise ConstraintError(f"DrakeHook {self.name!r}: fn returned no bindings; return the bindings it adds "
                                  "so the verification can check them")
        self._fresh_cache = (n_waypoints, (prog, q, pc, bindings))
        return self._fresh_cache[1]

    def _values(self, prog, q_vars, pc, x_q: np.ndarray, bindings, autodiff: bool = False):
        """Per binding: (values, lower, upper, waypoint indices of its arm variables, d values / d q)."""
        from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

        x_all = np.asarray(prog.GetInitialGuess(prog.decision_variables()), float)
        x_all = np.where(np.isfinite(x_all), x_all, 0.0)
        qi = prog.FindDecisionVariableIndices(q_vars.reshape(-1))
        x_all[qi] = x_q.reshape(-1)
        pos = {int(i): k for k, i in enumerate(qi)}
        out = []
        for b in bindings:
            vi = prog.FindDecisionVariableIndices(b.variables())
            xb = x_all[vi]
            q_cols = [pos.get(int(i)) for i in vi]
            wps = sorted({c // 6 for c in q_cols if c is not None})
            e = b.evaluator()
            if autodiff:
                seed = np.zeros((len(vi), x_q.size))
                for r, c in enumerate(q_cols):
                    if c is not None:
                        seed[r, c] = 1.0
                y = e.Eval(InitializeAutoDiff(xb.reshape(-1, 1), seed))
                v, J = ExtractValue(y).reshape(-1), ExtractGradient(y)
            else:
                v, J = np.asarray(e.Eval(xb), float).reshape(-1), None
            out.append((v, np.asarray(e.lower_bound(), float), np.asarray(e.upper_bound(), float), wps, J))
        return out

    def check(self, q, X_WO, phase, X_WG=None):
        q = np.asarray(q, float)
        prog, qv, pc, bindings = self._fresh(len(q))
        worst, bad = -np.inf, []
        ph = np.asarray(phase, float)
        for v, lo, hi, wps, _ in self._values(prog, qv, pc, q, bindings):
            ex = float(np.max(np.maximum(lo - v, v - hi))) if v.size else -np.inf
            worst = max(worst, ex)
            if not ex <= CHECK_TOL:
                bad += [round(float(ph[t]), 4) for t in wps] or ["(no waypoint variables)"]
        return {"name": self.name, "satisfied": not bad, "worst_violation": float(worst if np.isfinite(worst) else 0.0),
                "where_phase": sorted(set(bad), key=str), "units": self.units, "window": [0.0, 1.0]}

    def penalty_torch(self, q, X_WO, X_WG=None, phase=None):
        hook = self

        class _Pen(torch.autograd.Function):
            @staticmethod
            def forward(ctx_, qb):
                vals, grads = [], []
                for qq in qb.detach().numpy():
                    prog, qv, pc, bindings = hook._fresh(len(qq))
                    tot, g = 0.0, np.zeros(qq.size)
                    for v, lo, hi, _, J in hook._values(prog, qv, pc, qq, bindings, autodiff=True):
                        lo_ex = np.where(np.isfinite(lo), lo - v, -np.inf)
                        hi_ex = np.where(np.isfinite(hi), v - hi, -np.inf)
                        ex = np.maximum(np.maximum(lo_ex, hi_ex), 0.0)
                        tot += float((ex ** 2).sum())
                        sign = np.where(hi_ex >= lo_ex, 1.0, -1.0) * (ex > 0)
                        g += (2 * ex * sign) @ J
                    vals.append(tot)
                    grads.append(g.reshape(qq.shape))
                ctx_.save_for_backward(torch.as_tensor(np.stack(grads)))
                return torch.as_tensor(vals, dtype=qb.dtype)

            @staticmethod
            def backward(ctx_, go):
                (g,) = ctx_.saved_tensors
                return go[:, None, None] * g

        return self.penalty_weight * _Pen.apply(q)


# -- what the planner calls --------------------------------------------------------------------
def _bind_all(ctx, constraints) -> list:
    for c in constraints:
        if not isinstance(c, UserConstraint):
            raise ConstraintError(f"{c!r} is not a jfto_drake constraint (UserConstraint); wrap a function "
                                  "that adds pydrake constraints in DrakeHook(fn)")
        c.bind(ctx)
    return list(constraints)


def add_to_program(tp, ctx, obj, constraints) -> None:
    """Add every user constraint to the waypoint program ``tp`` (objective ``obj`` gives the grasp)."""
    if not constraints:
        return
    pc = ProgramContext(tp=tp, ctx=ctx, obj=obj)
    for c in _bind_all(ctx, constraints):
        for k, b in enumerate(c.add_to_program(pc)):
            tp.bindings.setdefault(f"user:{c.name}" + (f"#{k}" if k else ""), b)


def adam_penalty(ctx, obj, constraints) -> Callable | None:
    """``q (B, T+1, 6) -> (B,)`` the sum of the user constraints' penalties (None without any)."""
    if not constraints:
        return None
    cs = _bind_all(ctx, constraints)
    phase = np.asarray(ctx.phase, float)

    def penalty(q: torch.Tensor) -> torch.Tensor:
        X_WG, _, X_WO = obj.grasp_and_object(q)
        return sum(c.penalty_torch(q, X_WO, X_WG, phase) for c in cs)

    return penalty


def verify_constraints(verification, ctx, constraints, q: np.ndarray, X_OG: np.ndarray, X_WO: np.ndarray) -> None:
    """Check every user constraint on the plan; record them in ``verification.user_constraints``
    and add a failure naming each one broken (``success`` False)."""
    if not constraints:
        return
    q = np.asarray(q, float)
    X_WO = np.asarray(X_WO, float)
    X_WG = X_WO @ np.asarray(X_OG, float)
    out = []
    for c in _bind_all(ctx, constraints):
        try:
            r = c.check(q, X_WO, ctx.phase, X_WG)
        except Exception as exc:  # noqa: BLE001 - a failing check is a failed constraint, reported
            r = {"name": c.name, "satisfied": False, "worst_violation": None, "where_phase": [],
                 "error": f"{type(exc).__name__}: {exc}"}
        out.append(r)
        if not r["satisfied"]:
            where = r.get("where_phase") or []
            verification.failures.append(
                f"user constraint {r['name']!r} violated" + (f" by up to {r['worst_violation']:.4g} {r.get('units', '')}"
                                                             if r.get("worst_violation") is not None else "")
                + (f" at phases {where[:8]}" + (" ..." if len(where) > 8 else "") if where else "")
                + (f" ({r['error']})" if r.get("error") else ""))
    verification.user_constraints = out
    verification.success = verification.success and all(r["satisfied"] for r in out)


def obstacles_of(constraints) -> list[Obstacles]:
    """The :class:`Obstacles` among ``constraints``."""
    return [c for c in constraints if isinstance(c, Obstacles)]


def find_conflicts(ctx, constraints) -> list[str]:
    """The user constraints that no plan can meet, whatever the solver does, each named with the
    phases: joint bounds (:class:`JointBounds`, :class:`FinalConfiguration`, ...) that leave a joint
    no value within the robot's limits or each other's, and "inside a box" constraints on the same
    point whose boxes do not overlap at a waypoint both cover. Empty when none is found (others,
    e.g. an orientation no reachable pose has, show up as violations in the verification)."""
    phase = np.asarray(ctx.phase, float)
    p = ctx.piper
    lo_l, hi_l = np.asarray(p.q_lower, float), np.asarray(p.q_upper, float)
    T1 = len(phase)
    lo_t, hi_t = np.tile(lo_l, (T1, 1)), np.tile(hi_l, (T1, 1))
    who: dict = {}
    for c in constraints:
        if isinstance(c, JointBounds):
            for t in c.waypoints(phase):
                lo_t[t] = np.maximum(lo_t[t], c.lower)
                hi_t[t] = np.minimum(hi_t[t], c.upper)
                for j in range(6):
                    if np.isfinite(c.lower[j]) or np.isfinite(c.upper[j]):
                        who.setdefault((int(t), j), []).append(c.name)
    out, seen = [], {}
    for t, j in zip(*np.nonzero(lo_t > hi_t + 1e-12)):
        key = (j, tuple(who.get((int(t), j), [])))
        seen.setdefault(key, []).append(round(float(phase[t]), 4))
    for (j, names), phases in seen.items():
        out.append(f"joint {j + 1}: {', '.join(repr(n) for n in names)} and the joint limits "
                   f"[{lo_l[j]:.3f}, {hi_l[j]:.3f}] rad leave no value at phases {phases}")
    boxes = [c for c in constraints if isinstance(c, _PointBox) and c.inside]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            if a.of != b.of or not np.allclose(a.point_O, b.point_O):
                continue
            both = np.intersect1d(a.waypoints(phase), b.waypoints(phase))
            lo = np.maximum(a.center - a.size / 2 + a.margin_m, b.center - b.size / 2 + b.margin_m)
            hi = np.minimum(a.center + a.size / 2 - a.margin_m, b.center + b.size / 2 - b.margin_m)
            if len(both) and np.any(lo > hi):
                out.append(f"{a.name!r} and {b.name!r} ask the {a.of}'s point to be inside two boxes that do not "
                           f"overlap, at phases {[round(float(phase[t]), 4) for t in both]}")
    return out
