"""jfto-drake: Joint Flow Trajectory Optimization for the AgileX Piper, in Drake.

Heavy dependencies (pydrake, torch, open3d) load lazily: ``import jfto_drake`` is light,
and every name below imports its module on first use.

The planning API (``jfto_drake.api``)::

    import jfto_drake as jfto

    task = jfto.load_task("cup")
    planner = jfto.Planner(task, solver="snopt", seed=0, quick=True)
    planner.constrain(jfto.ObjectUpright(until_phase=0.4, tol_rad=0.15))
    plan = planner.plan()              # plan.success, plan.metrics, plan.report, plan.q, plan.X_OG
    plan.show(); plan.save("out/cup"); sim = plan.simulate(jfto.SimCfg(grip_force_N=10.0))

Your own task (``data/README.md``): ``jfto.read_mesh(file, scale)`` and ``jfto.mesh_points(mesh)``
for the object, ``jfto.Demonstration(t, X_WO)`` per demonstration, ``jfto.DemoSet(demos,
points, scene, object_mesh=mesh, metadata=jfto.TaskMetadata(name=...)).save(dir)``, then
``task = jfto.load_task(dir)`` and ``task.check(figure="check.png")`` (``jfto data check``).

User constraints (``jfto_drake.constraints``): ``ObjectOrientationCone``, ``ObjectUpright``,
``ObjectInBox``, ``ObjectOutsideBox``, ``GripperInBox``, ``GripperOutsideBox``, ``PoseAtPhase``,
``FinalConfiguration``, ``InitialConfiguration``, ``JointBounds``, ``Obstacles``, ``AvoidBox`` and
``DrakeHook`` (your own pydrake constraints on the program).
"""
from __future__ import annotations

__version__ = "0.1.0"

_LAZY = {
    "DemoSet": ("jfto_drake.data.demoset", "DemoSet"),
    "Demonstration": ("jfto_drake.data.demoset", "Demonstration"),
    "TaskMetadata": ("jfto_drake.data.demoset", "TaskMetadata"),
    "read_mesh": ("jfto_drake.data.mesh_file", "read_mesh"),
    "mesh_points": ("jfto_drake.data.mesh_file", "mesh_points"),
    "SimCfg": ("jfto_drake.sim.config", "SimCfg"),
    "FlowDensity": ("jfto_drake.density", "FlowDensity"),
    "load_task": ("jfto_drake.api", "load_task"),
    "Task": ("jfto_drake.api", "Task"),
    "Planner": ("jfto_drake.api", "Planner"),
    "Plan": ("jfto_drake.api", "Plan"),
    **{n: ("jfto_drake.constraints", n) for n in (
        "UserConstraint", "ObjectOrientationCone", "ObjectUpright", "ObjectInBox", "ObjectOutsideBox",
        "GripperInBox", "GripperOutsideBox", "PoseAtPhase", "FinalConfiguration", "InitialConfiguration",
        "JointBounds", "Obstacles", "AvoidBox", "DrakeHook", "ProgramContext", "ConstraintError")},
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jfto_drake' has no attribute {name!r}")


__all__ = ["__version__", *_LAZY]
