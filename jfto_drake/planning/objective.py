"""The one JFTO objective (paper eq. (1)), defined once for every solver and baseline.

For a batch of joint trajectories ``q`` (B, T+1, 6) rad at the phase grid ``s_t``:

- ``X_OG = inv(X_WO_ref[0]) X_WG(q_0)`` (B, 4, 4): the grasp, fixed after t = 0;
- ``X_WO(q_t) = X_WG(q_t) inv(X_OG)`` (B, T+1, 4, 4): the carried object;
  gradients flow through ``q_0`` in both places;
- ``S_T = mean_t log p(X_WO(q_t) | s_t)`` (flow density, fast path; with a
  ``log_prob_floor`` each waypoint's log p below the floor ``f`` is compressed to
  ``f - log(1 + f - log p)``: C1 at the floor, still increasing), or for the
  distance baseline ``S_T = -mean_{n,t} d(X_WO(q_t), X_WO_demo[n, t])``;
- ``S_G = grasp score at X_OG`` (sigma(f(E(X_OG))) - lambda D_H);
- ``S_C`` = collision score (paper Sec. IV-E) of the arm/gripper spheres and the
  carried object's points against the scene distance field;
- ``smooth = sum_t ||q_{t+1} - q_t||^2`` (rad^2);
- ``S_O`` = grasp-on-object penalty (m): with ``d`` the smooth minimum (temperature
  ``grasp_contact_softmin_m``) over the object points of ``||p_G||``, ``p_G = inv(X_OG) p_O``
  (the distance from G's origin to the object cloud), ``h = max(d - grasp_contact_tol_m, 0)``
  and ``S_O = sqrt(h^2 + delta^2) - delta`` (delta = 1 mm: zero on the object, C1, ~h
  beyond). The classifier term alone does not keep G on the object: it extrapolates far
  from its training grasps (a cup plan ended with G 0.68 m from the cup).

``score = alpha S_T + beta S_G - gamma S_C - smooth_weight smooth - grasp_contact_weight S_O``
(maximised). The
paper writes ``+ gamma S_C`` with S_C a safety score; with S_C as the penalty
defined in its Sec. IV-E the sign is minus. Solvers minimise ``-score``.

The pieces are passed in as callables with the contracts' signatures, so the
objective does not care whether they are the learned models or test stand-ins. Each term is
one object of :mod:`jfto_drake.planning.terms` with its torch and numpy forms; the objective
and its Drake cost (:class:`NumpyCost`) iterate over the same list.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np
import torch

from jfto_drake.geometry import lie_torch as GT

from .terms.trajectory import pose_geodesic_distance, soft_floor  # noqa: F401  (public here too)


@dataclass
class ObjectiveCfg:
    """Weights and settings of the JFTO objective (defaults from the paper, Sec. V-C).

    alpha: weight of the trajectory likelihood S_T.
    beta: weight of the grasp score S_G (0.8: the paper's reliable-grasp setting).
    gamma: weight of the collision penalty S_C (1: collisions strictly penalised).
    smooth_weight: weight of sum_t ||q_{t+1} - q_t||^2 (1/rad^2); small, only regularises
        (steps of ~0.05 rad make it ~1e-3 of the other terms at 0.01).
    trajectory_term: "flow" (log-density) or "distance" (the distance-based baseline).
    distance_gamma: in the distance term, weight of position (m) vs rotation (rad).
    collision_margin_m: the safety margin l of S_C (the paper's 0.01 m; 0.02 did not change
        the drill result in a trial).
    grasp_contact_weight: weight of the grasp-on-object penalty S_O (1/m: 1 per cm beyond
        the tolerance at the default 100). 0 switches it off.
    grasp_contact_tol_m: distance from G's origin to the nearest object point that costs
        nothing. 0.035 m, not less: on a valid grasp G sits midway between the contacts, up to
        half the opening from the nearest surface point of a thick part (GPG grasps on the 7
        benchmark objects: at most 0.031 m, cup).
    grasp_contact_softmin_m: temperature of the smooth minimum over the object points (m).
    log_prob_floor: soft floor of the per-waypoint log-density in S_T, or None (off). The
        fast log-density reaches -500 far from the data, so a few bad waypoints dominate the
        objective (and its gradient) and SNOPT stops at its iteration limit; below the floor
        ``f`` the value is ``f - log(1 + f - log p)`` (slope 1 at the floor, 1/(1 + f - log p)
        below: still pointing back to the data). Off by default: on metertape (quick models,
        T = 32, one start) -20 changed neither SNOPT's status (info 32, iteration limit) nor
        its objective much (-10.52 vs -10.44) and took 406 vs 351 evaluations
        (``benchmarks/bench_planner.py --log-prob-floor``; shared machine, load ~3).
    """

    alpha: float = 0.5
    beta: float = 0.8
    gamma: float = 1.0
    smooth_weight: float = 0.01
    trajectory_term: str = "flow"
    distance_gamma: float = 0.5
    collision_margin_m: float = 0.01
    grasp_contact_weight: float = 100.0
    grasp_contact_tol_m: float = 0.035
    grasp_contact_softmin_m: float = 0.002
    log_prob_floor: float | None = None

    def __post_init__(self) -> None:
        if self.log_prob_floor is not None and not np.isfinite(self.log_prob_floor):
            raise ValueError(f"ObjectiveCfg.log_prob_floor must be finite or None, got {self.log_prob_floor}")
        if self.trajectory_term not in ("flow", "distance"):
            raise ValueError(f"trajectory_term must be 'flow' or 'distance', got {self.trajectory_term!r}")
        if not (np.isfinite(self.grasp_contact_softmin_m) and self.grasp_contact_softmin_m > 0):
            raise ValueError(f"ObjectiveCfg.grasp_contact_softmin_m must be > 0, got {self.grasp_contact_softmin_m}")
        for k in ("alpha", "beta", "gamma", "smooth_weight", "collision_margin_m", "grasp_contact_weight",
                  "grasp_contact_tol_m"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"ObjectiveCfg.{k} must be a finite number >= 0, got {v}")


class TorchFK(Protocol):
    """What the objective needs from the robot's torch FK (contract 1, ``PiperTorchFK``)."""

    radii: torch.Tensor

    def X_WG(self, q: torch.Tensor) -> torch.Tensor: ...              # (B,6) -> (B,4,4)

    def sphere_centers_W(self, q: torch.Tensor, opening) -> torch.Tensor: ...  # (B,6) -> (B,S,3)


@dataclass
class JftoObjective:
    """The JFTO objective over joint trajectories; see the module docstring.

    fk: torch FK (``X_WG``, ``sphere_centers_W``, ``radii``), float64.
    phase: (T+1,) phase of each waypoint in [0, 1].
    X_WO_ref0: (4, 4) demonstrated object pose at t = 0 (defines the grasp).
    log_prob: ``(X_WO (N,4,4), phase (N,)) -> (N,)`` differentiable (flow fast path).
    grasp_score: ``X_OG (B,4,4) -> (B,)`` differentiable (S_G incl. the human-grasp term).
    collision_score: ``(points_W (B,T+1,P,3), radii (P,)) -> (B,)`` (S_C) or None.
    collision_term: ``(q (B,T+1,6), X_OG (B,4,4)) -> (B,)`` S_C computed by the collision
        module from the joints (``RobotSceneCollision.score_torch``: it knows the expected
        contacts, e.g. the object on its support at lift-off); used instead of
        ``collision_score`` when given.
    object_points_O: (P_o, 3) points of the carried object used in S_C, or None.
    X_WO_demos: (n_demo, T+1, 4, 4) demonstrations on the same phase grid (distance term).
    opening: gripper opening (m) for the finger spheres.
    grasp_points_O: (P_g, 3) object points (m, in O) of the grasp-on-object term S_O, or None
        (S_O = 0). Dense enough that the nearest one is near the true surface (~500).
    The numpy forms of the Drake cost (:attr:`numpy_cost`), all or none:
    q0_grasp: ``q_0 (6,) -> (X_OG, d xi / d q_0)`` (:class:`~jfto_drake.planning.terms.Q0Grasp`);
    grasp_score_grad: ``X_OG (4, 4) -> (S_G, dS_G/dxi (6,))`` (``grasp.grasp_score_grad``);
    density: the ``FlowDensity`` (``log_prob_and_grad``); rsc: the collision module's
        ``RobotSceneCollision`` (``score_and_gradients``).
    """

    fk: TorchFK
    phase: torch.Tensor
    X_WO_ref0: torch.Tensor
    cfg: ObjectiveCfg
    log_prob: Callable | None = None
    grasp_score: Callable | None = None
    collision_score: Callable | None = None
    collision_term: Callable | None = None
    object_points_O: torch.Tensor | None = None
    X_WO_demos: torch.Tensor | None = None
    opening: float = 0.0
    grasp_points_O: torch.Tensor | None = None
    q0_grasp: Callable | None = None
    grasp_score_grad: Callable | None = None
    density: object = None
    rsc: object = None

    def __post_init__(self) -> None:
        if self.grasp_points_O is not None:
            self.grasp_points_O = torch.as_tensor(self.grasp_points_O, dtype=torch.float64).reshape(-1, 3)
        self.phase = torch.as_tensor(self.phase, dtype=torch.float64)
        self.X_WO_ref0 = torch.as_tensor(self.X_WO_ref0, dtype=torch.float64)
        if self.X_WO_demos is not None:
            self.X_WO_demos = torch.as_tensor(self.X_WO_demos, dtype=torch.float64)
            if self.X_WO_demos.shape[1] != self.phase.shape[0]:
                raise ValueError(f"X_WO_demos has {self.X_WO_demos.shape[1]} phases, the grid {self.phase.shape[0]}")
        if self.object_points_O is not None:
            self.object_points_O = torch.as_tensor(self.object_points_O, dtype=torch.float64).reshape(-1, 3)
        if self.cfg.trajectory_term == "flow" and self.log_prob is None:
            raise ValueError("trajectory_term 'flow' needs log_prob (the density's log_prob_torch)")
        if self.cfg.trajectory_term == "distance" and self.X_WO_demos is None:
            raise ValueError("trajectory_term 'distance' needs X_WO_demos (n_demo, T+1, 4, 4)")
        self.term_list = self._build_terms()
        self.numpy_cost = NumpyCost(self) if self._numpy_ready() else None

    def _build_terms(self) -> list:
        """The terms with a non-zero weight, in the order they are summed."""
        from .terms.collision import CollisionScore
        from .terms.grasp_on_object import GraspOnObject
        from .terms.grasp_score import GraspScore
        from .terms.smoothness import Smoothness
        from .terms.trajectory import DemoDistance, FlowLikelihood

        cfg = self.cfg
        out = [FlowLikelihood(self.log_prob, self.phase, cfg.log_prob_floor, self.density)
               if cfg.trajectory_term == "flow" else DemoDistance(self.X_WO_demos, cfg.distance_gamma)]
        if self.grasp_score is not None and cfg.beta > 0:
            out.append(GraspScore(self.grasp_score, self.grasp_score_grad))
        if cfg.gamma > 0 and (self.collision_term is not None or self.collision_score is not None):
            out.append(CollisionScore(self.collision_term, self.collision_score, self.rsc))
        out.append(Smoothness())
        if cfg.grasp_contact_weight > 0 and self.grasp_points_O is not None and self.grasp_points_O.shape[0] > 0:
            out.append(GraspOnObject(self.grasp_points_O, cfg.grasp_contact_tol_m, cfg.grasp_contact_softmin_m))
        return [t for t in out if t.weight(cfg) != 0]

    def _numpy_ready(self) -> bool:
        return (self.q0_grasp is not None and hasattr(self.fk, "link_poses_and_joint_axes")
                and all(t.has_numpy for t in self.term_list))

    @property
    def n_waypoints(self) -> int:
        return int(self.phase.shape[0])

    # -- kinematics ---------------------------------------------------------------
    def _flat(self, q: torch.Tensor) -> torch.Tensor:
        """(B*(T+1), n) view of ``q``, the same tensor object for the same ``q`` (lets an FK
        that caches on its input reuse one forward pass for poses and spheres)."""
        last = getattr(self, "_flat_cache", None)
        if last is not None and last[0] is q:
            return last[1]
        qf = q.reshape(-1, q.shape[-1])
        self._flat_cache = (q, qf)
        return qf

    def grasp_and_object(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``X_WG`` (B,T+1,4,4), ``X_OG`` (B,4,4) and ``X_WO`` (B,T+1,4,4) for ``q`` (B,T+1,6)."""
        B, T1, n_j = q.shape
        X_WG = self.fk.X_WG(self._flat(q)).reshape(B, T1, 4, 4)
        X_OG = GT.se3_inverse(self.X_WO_ref0) @ X_WG[:, 0]
        X_WO = X_WG @ GT.se3_inverse(X_OG)[:, None]
        return X_WG, X_OG, X_WO

    # -- terms ------------------------------------------------------------------
    def terms(self, q: torch.Tensor) -> dict[str, torch.Tensor]:
        """All terms, each (B,), and ``score`` (B,) to maximise, for ``q`` (B, T+1, 6) float64.

        With an FK that can share one pass between terms (``SharedFK.shared``), the grasp,
        the carried object and the collision spheres come from one FK pass."""
        if q.ndim != 3 or q.shape[1] != self.n_waypoints:
            raise ValueError(f"q must be (B, {self.n_waypoints}, n_joints), got {tuple(q.shape)}")
        shared = getattr(self.fk, "shared", None)
        if shared is None:
            return self._terms(q)
        with shared():
            return self._terms(q)

    def _terms(self, q: torch.Tensor) -> dict[str, torch.Tensor]:
        from .terms import TorchKinematics

        _, X_OG, X_WO = self.grasp_and_object(q)
        k = TorchKinematics(q=q, X_OG=X_OG, X_WO=X_WO, objective=self)
        zero = q.new_zeros(q.shape[0])
        out = {key: zero for key in ("S_T", "S_G", "S_C", "smooth", "S_O")}
        score = zero
        for t in self.term_list:
            out[t.key] = t.torch(k)
            score = score + t.weight(self.cfg) * out[t.key]
        out["score"] = score
        self._flat_cache = None
        return out

    def grasp_distance(self, X_OG: torch.Tensor) -> torch.Tensor:
        """Smooth minimum (a lower bound) of the distance (m) from G's origin to the object
        points, (B,) for ``X_OG`` (B, 4, 4) (:mod:`~jfto_drake.planning.terms.grasp_on_object`)."""
        from .terms.grasp_on_object import grasp_distance_torch

        return grasp_distance_torch(X_OG, self.grasp_points_O, self.cfg.grasp_contact_softmin_m)

    def collision_points(self, q: torch.Tensor, X_WO: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Robot spheres and carried-object points, (B, T+1, P, 3) in W, with radii (P,) m."""
        B, T1, n_j = q.shape
        c = self.fk.sphere_centers_W(self._flat(q), self.opening).reshape(B, T1, -1, 3)
        radii = torch.as_tensor(self.fk.radii, dtype=torch.float64)
        if self.object_points_O is not None and self.object_points_O.shape[0] > 0:
            p = X_WO[..., None, :3, :3] @ self.object_points_O[:, :, None]
            p = p[..., 0] + X_WO[..., None, :3, 3]
            c = torch.cat([c, p], dim=2)
            radii = torch.cat([radii, radii.new_zeros(self.object_points_O.shape[0])])
        return c, radii

    def score(self, q: torch.Tensor) -> torch.Tensor:
        """(B,) objective to maximise."""
        return self.terms(q)["score"]

    # -- solver interfaces ----------------------------------------------------------
    def flat_cost(self, n_joints: int = 6) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
        """``x (6(T+1),) -> (-score, grad)``: the cost a Drake program minimises: :attr:`numpy_cost`
        when every term has its numpy form, else torch autograd."""
        if self.numpy_cost is not None and n_joints == 6:
            return self.numpy_cost
        return self.torch_flat_cost(n_joints)

    def torch_flat_cost(self, n_joints: int = 6) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
        """:meth:`flat_cost` through torch autograd."""
        T1 = self.n_waypoints

        def value_and_grad(x: np.ndarray) -> tuple[float, np.ndarray]:
            xt = torch.tensor(np.asarray(x, float).reshape(1, T1, n_joints), requires_grad=True)
            with torch.enable_grad():
                v = -self.terms(xt)["score"][0]
                (g,) = torch.autograd.grad(v, xt)
            return float(v.detach()), g.reshape(-1).numpy()

        return value_and_grad

    def evaluate_numpy(self, q: np.ndarray) -> dict[str, float]:
        """Terms at one trajectory ``q`` (T+1, 6) as floats (no gradient)."""
        with torch.no_grad():
            t = self.terms(torch.as_tensor(np.asarray(q, float))[None])
        return {k: float(v[0]) for k, v in t.items()}


class NumpyCost:
    """``x (6(T+1),) -> (-score, grad)`` of an objective whose terms all have numpy forms.

    One FK pass gives every link pose and G's body Jacobian at every waypoint
    (:func:`~jfto_drake.planning.terms.numpy_kinematics`); each term returns its gradient in the
    joints and in the grasp's body twist, and the grasp's part reaches ``q_0`` through ``J_xi``. It
    primes the objective's ``q0_grasp`` with the grasp and ``J_xi``, so the program's constraints on
    ``q_0``, evaluated next at the same point, need no FK of their own. The same function as
    :meth:`JftoObjective.torch_flat_cost` (``tests/test_planning_terms.py``), without autograd.
    """

    def __init__(self, obj: JftoObjective) -> None:
        from jfto_drake.geometry import se3_inverse

        self.obj, self.cfg, self.fk = obj, obj.cfg, obj.fk
        self.T1 = obj.n_waypoints
        self.X_OW = se3_inverse(obj.X_WO_ref0.detach().cpu().numpy())
        self.i6 = list(obj.fk.link_names).index("link6")
        self.opening = float(obj.rsc.opening) if obj.rsc is not None else float(obj.opening)

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        from .terms import numpy_kinematics

        q = np.asarray(x, float).reshape(self.T1, 6)
        k = numpy_kinematics(self.fk, self.X_OW, q, self.opening, self.i6)
        if hasattr(self.obj.q0_grasp, "prime"):
            self.obj.q0_grasp.prime(q[0], k.X_OG, k.J_xi)
        score, g_q, g_xi = 0.0, np.zeros((self.T1, 6)), np.zeros(6)
        for t in self.obj.term_list:
            w = t.weight(self.cfg)
            v, dq, dxi = t.numpy(k)
            score += w * v
            if dq is not None:
                g_q += w * dq
            if dxi is not None:
                g_xi += w * dxi
        g_q[0] += g_xi @ k.J_xi
        return -score, -g_q.reshape(-1)
