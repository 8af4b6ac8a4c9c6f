"""Hard-constraint forms for the Drake program.

* :class:`SceneClearanceConstraint`: clearance of every sphere (and carried-object
  point) at every waypoint >= ``margin`` (+ the expected contacts' offsets): value (T+1, P) and Jacobian (T+1, P, 6)
  w.r.t. the joint angles, vectorised (one batched torch FK with forward-mode AD for
  the point Jacobians, chained with the field gradient). :meth:`add_to` adds it to a
  ``MathematicalProgram`` as ONE constraint over all waypoint variables, with the
  block-diagonal structure used when forming the AutoDiff output. The grasp X_OG is
  held fixed here (the S_C cost differentiates through it).
* :func:`add_self_collision_constraints`: Drake's ``MinimumDistanceLowerBoundConstraint``
  over the Piper's collision geometry (parent-child links and the two fingers are
  filtered by the model), one per waypoint, over the 6 arm angles with the fingers
  held at ``opening``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from jfto_drake.collision.solid import SceneCloudError

if TYPE_CHECKING:  # pragma: no cover
    from jfto_drake.collision.robot_terms import RobotSceneCollision


class SceneClearanceConstraint:
    """clearance(q)_tp = d(x_tp(q)) - r_p - margin >= 0 for every active point.

    Args:
        terms: a :class:`RobotSceneCollision` (robot, field, object, opening).
        X_OG: (4, 4) fixed grasp, with an object.
        margin: required clearance, m (default: the terms' margin).
    """

    def __init__(self, terms: "RobotSceneCollision", X_OG: np.ndarray | None = None,
                 margin: float | None = None) -> None:
        self.terms = terms
        self.X_OG = None if X_OG is None else np.asarray(X_OG, dtype=np.float64)
        self.margin = terms.cfg.margin if margin is None else float(margin)

    def value_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q (T+1, 6) rad -> clearance - margin - offset (T+1, P) m, Jacobian (T+1, P, 6) m/rad,
        active (T+1, P).

        The offsets are those of S_C's expected contacts
        (:meth:`RobotSceneCollision.points_and_offsets_W`: at lift-off an object point may not
        go below its own t = 0 clearance, and so on), held constant. Inactive points get
        value +1 and a zero Jacobian.
        """
        import torch
        import torch.autograd.forward_ad as fwAD

        q = np.asarray(q, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 6:
            raise SceneCloudError(f"q must be (T+1, 6) joint angles, got {q.shape}")
        T1 = len(q)
        fk = self.terms.fk
        qt = torch.as_tensor(q, dtype=fk.dtype, device=fk.device)
        # 6 tangents at once: block j of the batch carries d/dq_j at every waypoint
        q_rep = qt.repeat(6, 1)  # (6 (T+1), 6)
        tangent = torch.eye(6, dtype=fk.dtype, device=fk.device).repeat_interleave(T1, dim=0)
        X_OG = None if self.X_OG is None else torch.as_tensor(self.X_OG, dtype=fk.dtype, device=fk.device)
        with torch.no_grad(), fwAD.dual_level():
            dual = fwAD.make_dual(q_rep, tangent)
            pts, radii, _ = self.terms.points_W(dual[None], X_OG)
            x, dx = fwAD.unpack_dual(pts[0])
            x = x.detach()
        x0 = x[:T1]  # (T+1, P, 3)
        _, _, active, off = self.terms.points_and_offsets_W(qt[None], X_OG)
        d, g = self.terms.field.distance_and_gradient(x0.reshape(-1, 3).cpu().numpy())
        P = x0.shape[1]
        c = d.reshape(T1, P) - radii.cpu().numpy() - self.margin - off[0].cpu().numpy()
        dxn = dx.reshape(6, T1, P, 3).cpu().numpy()
        J = np.einsum("tpk,jtpk->tpj", g.reshape(T1, P, 3), dxn)
        act = active[0].cpu().numpy()
        c = np.where(act, c, 1.0)
        J = J * act[..., None]
        return c, J, act

    def add_to(self, prog, q_vars: np.ndarray, description: str = "scene_clearance"):  # noqa: ANN001, ANN201
        """Add to ``prog`` as one constraint over ``q_vars`` (T+1, 6) of decision variables."""
        from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff

        q_vars = np.asarray(q_vars)
        if q_vars.ndim != 2 or q_vars.shape[1] != 6:
            raise SceneCloudError(f"q_vars must be a (T+1, 6) array of decision variables, got {q_vars.shape}")
        T1 = len(q_vars)
        P = int(self.terms.radii.numel())

        def f(x):  # noqa: ANN001, ANN202
            if x.dtype == object and isinstance(x.flat[0], AutoDiffXd):
                xv = ExtractValue(x).reshape(T1, 6)
                dx = ExtractGradient(x).reshape(T1, 6, -1)
                c, J, _ = self.value_and_jacobian(xv)
                grad = np.einsum("tpj,tjn->tpn", J, dx).reshape(T1 * P, -1)
                return InitializeAutoDiff(c.reshape(-1), grad).reshape(-1)
            c, _, _ = self.value_and_jacobian(np.asarray(x, dtype=float).reshape(T1, 6))
            return c.reshape(-1)

        binding = prog.AddConstraint(f, lb=np.zeros(T1 * P), ub=np.full(T1 * P, np.inf), vars=q_vars.reshape(-1),
                                     description=description)
        return binding


class SelfCollision:
    """Drake's own self-collision distance for the Piper's arm angles.

    Args:
        piper: a :class:`jfto_drake.robot.Piper`.
        min_distance: lower bound on the distance between non-filtered link pairs, m.
        opening: finger opening held fixed, m.
        influence_distance_offset: passed to ``MinimumDistanceLowerBoundConstraint``, m.
    """

    def __init__(self, piper, min_distance: float = 0.0, opening: float = 0.0,
                 influence_distance_offset: float = 0.01) -> None:  # noqa: ANN001
        from pydrake.multibody.inverse_kinematics import MinimumDistanceLowerBoundConstraint

        builder, plant, sg, model = piper.build_diagram(time_step=0.0)
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant, self.model, self.piper = plant, model, piper
        self._plant_ctx = plant.GetMyMutableContextFromRoot(self.context)
        self.opening = float(opening)
        self.constraint = MinimumDistanceLowerBoundConstraint(
            plant, float(min_distance), self._plant_ctx, None, float(influence_distance_offset))
        self._full0 = piper.full_positions(np.zeros(6), self.opening)
        self._arm_index = np.array([plant.GetJointByName(n, model).position_start() for n in piper.arm_joint_names])

    def _full(self, q6):  # noqa: ANN001, ANN202
        """Embed arm angles (float or AutoDiffXd) into the plant's position vector."""
        from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff

        q6 = np.asarray(q6).reshape(6)
        if q6.dtype == object and isinstance(q6[0], AutoDiffXd):
            v, g = ExtractValue(q6).reshape(6), ExtractGradient(q6)
            full_v = self._full0.copy()
            full_v[self._arm_index] = v
            full_g = np.zeros((len(full_v), g.shape[1]))
            full_g[self._arm_index] = g
            return InitializeAutoDiff(full_v, full_g).reshape(-1)
        full = self._full0.copy()
        full[self._arm_index] = q6.astype(float)
        return full

    def eval(self, q6):  # noqa: ANN001, ANN201
        """The constraint's value (<= 1 means satisfied, see Drake's docs) for arm angles (6,)."""
        return self.constraint.Eval(self._full(q6))

    def add_to(self, prog, q_vars: np.ndarray, description: str = "self_collision") -> list:  # noqa: ANN001
        """One constraint per waypoint row of ``q_vars`` (T+1, 6)."""
        q_vars = np.asarray(q_vars).reshape(-1, 6)
        lb, ub = self.constraint.lower_bound(), self.constraint.upper_bound()
        out = []
        for t, row in enumerate(q_vars):
            out.append(prog.AddConstraint(self.eval, lb=lb, ub=ub, vars=row, description=f"{description}[{t}]"))
        return out


def add_self_collision_constraints(prog, q_vars: np.ndarray, piper, min_distance: float = 0.0,
                                   opening: float = 0.0) -> tuple[SelfCollision, list]:  # noqa: ANN001
    """Add Drake's self-collision lower bound at every waypoint; returns (checker, bindings)."""
    sc = SelfCollision(piper, min_distance=min_distance, opening=opening)
    return sc, sc.add_to(prog, q_vars)
