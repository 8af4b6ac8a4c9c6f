"""The ``grasp_geometry`` constraint: the smooth grasp tests at X_OG(q_0).

The tests (``GraspGeometry``: no object point in the open fingers or palm, pads centred, enough
points between the pads, friction-cone contacts, pads flush and contacts opposite) as bounds on
their values, so the solved grasp passes the verification's geometric check and not only the
classifier. Torch: ``values``; numpy: ``values_and_jacobian`` (forward mode). Adam's form:
``1e5 penalty`` (the tests' own quadratic excess).
"""
from __future__ import annotations

from .base import Q0Constraint
from .grasp_on_object import ON_OBJECT_PENALTY


class GraspTests(Q0Constraint):
    name = "grasp_geometry"

    def __init__(self, geometry) -> None:
        self.geometry = geometry
        self.lo, self.hi = geometry.bounds()

    def torch(self, X_OG, q0):
        return self.geometry.values(X_OG)

    def numpy(self, q0_grasp):
        if not hasattr(self.geometry, "values_and_jacobian"):
            return None
        geometry = self.geometry

        def value_and_jac(q0):
            X_OG, J_xi = q0_grasp(q0)
            v, J = geometry.values_and_jacobian(X_OG)
            return v, J @ J_xi

        return value_and_jac

    def penalty(self, X_OG, q0):
        return ON_OBJECT_PENALTY * self.geometry.penalty(X_OG)
