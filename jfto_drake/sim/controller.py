"""The controller: the plant's implicit PD on every actuator plus inverse-dynamics feedforward.

``ReferenceController`` outputs the desired state ``[q_d, v_d]`` of the actuated joints
(in actuator order; wired to the plant's desired-state port, whose PD SAP integrates
implicitly) and the feedforward actuation ``u_ff`` = inverse dynamics of the robot alone
along the reference, plus the joint damping at the reference velocity. From the start
of the plan on (the fingers have closed), the inverse dynamics includes the payload: the
object's spatial inertia welded to G at the planned grasp ``X_GO`` (a controller that
knows its payload, as a gravity-compensated arm is configured with one); before it, the
robot alone. The plant clamps PD + feedforward at each actuator's effort limit.
"""
from __future__ import annotations

import numpy as np


def make_controller(world, piper, reference, cfg, X_GO=None, M_OOo=None):
    """A LeafSystem with outputs ``x_desired`` (2 n_act,) and ``u_ff`` (n_act,).

    ``X_GO`` (4, 4), ``M_OOo`` (Drake SpatialInertia of the object about O in O): the
    payload added to the feedforward once the plan starts; None: no payload."""
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import MultibodyForces
    from pydrake.systems.framework import BasicVector, LeafSystem

    ctrl_plant = MultibodyPlant(0.0)
    ctrl_model = piper.add_to_plant(ctrl_plant)
    payload = None
    if X_GO is not None and M_OOo is not None:
        from pydrake.math import RigidTransform
        from pydrake.multibody.tree import SpatialInertia

        link6 = ctrl_plant.GetBodyByName("link6", ctrl_model)
        q_h = np.asarray(piper.q_home, dtype=float)
        X_6G = np.linalg.inv(piper.link_poses(q_h)["link6"]) @ np.asarray(piper.X_WG(q_h), dtype=float)
        payload = ctrl_plant.AddRigidBody("payload", ctrl_model, SpatialInertia.Zero())
        ctrl_plant.WeldFrames(link6.body_frame(), payload.body_frame(), RigidTransform(X_6G @ np.asarray(X_GO)))
    ctrl_plant.Finalize()
    ctrl_ctx = ctrl_plant.CreateDefaultContext()
    payload_on = [False]
    forces = MultibodyForces(ctrl_plant)
    ctrl_arm = [ctrl_plant.GetJointByName(j.name(), ctrl_model) for j in world.arm_joints]
    ctrl_fingers = [ctrl_plant.GetJointByName(j.name(), ctrl_model) for j in world.finger_joints]
    arm_names = [j.name() for j in world.arm_joints]
    finger_names = [j.name() for j in world.finger_joints]
    finger_sign = [(-1.0 if float(j.position_upper_limits()[0]) <= 0.0 else 1.0) for j in world.finger_joints]
    order = []  # per actuator: ("arm", k) or ("finger", k)
    for act in world.actuators:
        n = act.joint().name()
        order.append(("arm", arm_names.index(n)) if n in arm_names else ("finger", finger_names.index(n)))
    n_act = len(order)
    damping = cfg.arm_damping

    class ReferenceController(LeafSystem):
        def __init__(self) -> None:
            super().__init__()
            self._cache_t = None
            self._cache = None
            self.DeclareVectorOutputPort("x_desired", BasicVector(2 * n_act), self._calc_xd)
            self.DeclareVectorOutputPort("u_ff", BasicVector(n_act), self._calc_ff)

        def _eval(self, t: float):
            if self._cache_t != t:
                want = payload is not None and t >= reference.t_exec0
                if want != payload_on[0]:
                    from pydrake.multibody.tree import SpatialInertia

                    payload.SetSpatialInertiaInBodyFrame(ctrl_ctx, M_OOo if want else SpatialInertia.Zero())
                    payload_on[0] = want
                q, v, a, width = reference.at(t)
                fq = [s * width / 2.0 for s in finger_sign]
                rate = reference.opening_rate(t) if hasattr(reference, "opening_rate") else 0.0
                fv = [s * rate / 2.0 for s in finger_sign]
                for k, j in enumerate(ctrl_arm):
                    j.set_angle(ctrl_ctx, float(q[k]))
                    j.set_angular_rate(ctrl_ctx, float(v[k]))
                for k, j in enumerate(ctrl_fingers):
                    j.set_translation(ctrl_ctx, float(fq[k]))
                    j.set_translation_rate(ctrl_ctx, 0.0)
                vdot = np.zeros(ctrl_plant.num_velocities())
                for k, j in enumerate(ctrl_arm):
                    vdot[j.velocity_start()] = a[k]
                forces.SetZero()
                tau = ctrl_plant.CalcInverseDynamics(ctrl_ctx, vdot, forces)
                tau_arm = np.array([tau[j.velocity_start()] for j in ctrl_arm]) + damping * np.asarray(v)
                self._cache_t, self._cache = t, (q, v, fq, fv, tau_arm)
            return self._cache

        def _calc_xd(self, context, output) -> None:
            q, v, fq, fv, _ = self._eval(context.get_time())
            x = np.zeros(2 * n_act)
            for i, (kind, k) in enumerate(order):
                x[i] = q[k] if kind == "arm" else fq[k]
                x[n_act + i] = v[k] if kind == "arm" else fv[k]
            output.SetFromVector(x)

        def _calc_ff(self, context, output) -> None:
            *_, tau_arm = self._eval(context.get_time())
            u = np.zeros(n_act)
            for i, (kind, k) in enumerate(order):
                if kind == "arm":
                    u[i] = tau_arm[k]
            output.SetFromVector(u)

    return ReferenceController()
