"""The JFTO objective's terms and the constraints on the grasp, one module each.

Every module holds one term's (or constraint's) torch form (for Adam, the reports and the
torch route of the Drake program), its numpy value-and-gradient form (the Drake program's
default route) and, where it has one, its constraint form, side by side:

- :mod:`.trajectory`: S_T, the flow log-density of the carried object (or the distance
  baseline's mean SE(3) distance to the demonstrations);
- :mod:`.grasp_score`: S_G, the classifier and the human-grasp similarity; the
  ``grasp_feasibility`` constraint (the classifier's logit floor);
- :mod:`.collision`: S_C, the collision score; the ``grasp_clearance`` and
  ``scene_clearance`` constraints;
- :mod:`.grasp_on_object`: S_O, G's origin on the object; the ``grasp_on_object`` constraint;
- :mod:`.smoothness`: the squared joint steps;
- :mod:`.grasp_tests`: the ``grasp_geometry`` constraint (the smooth grasp tests).

:class:`~jfto_drake.planning.objective.JftoObjective` sums the terms (torch), its
:class:`~jfto_drake.planning.objective.NumpyCost` sums their numpy forms (the Drake cost), the
planner adds the constraints to the Drake program and their penalties to Adam's score, and the
report lists the terms by their keys. ``tests/test_planning_terms.py`` ties each numpy form
to its torch form (values and gradients).
"""
from .base import Q0Constraint, Term
from .kinematics import NumpyKinematics, Q0Grasp, TorchKinematics, numpy_kinematics

__all__ = ["Term", "Q0Constraint", "TorchKinematics", "NumpyKinematics", "numpy_kinematics", "Q0Grasp"]
