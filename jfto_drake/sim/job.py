"""``jfto simulate DIR`` as a function: read the plan in DIR, simulate it, write simulation.json.

DIR holds ``plan.npz`` (``jfto plan``) and normally ``report.json`` (its ``task`` names
the demonstration set; ``model_cache`` the learned density, for the log-density metric).
The object is simulated with its mesh's convex pieces when the set has a mesh, and the
scene with the task's fixture meshes when it is a generated benchmark task
(``fixtures.task_fixtures``), else with boxes around the scene cloud's voxels.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np

from jfto_drake.errors import JftoError
from jfto_drake.sim.config import SimCfg
from jfto_drake.sim.fixtures import task_fixtures
from jfto_drake.sim.plan_io import load_plan, read_plan_json
from jfto_drake.sim.run import SimResult, simulate_plan


#: where SimCfg.grip_force_N's default comes from (said in simulation.json's holding_margin)
GRIP_FORCE_DEFAULT_SOURCE = ("the default, SimCfg.grip_force_N: the Piper model's finger effort limit (an "
                             "assumption of models/piper/README.md), where the finger actuators saturate")


def _finite(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def object_physics(demos, cfg: SimCfg, mass_kg: float | None = None) -> tuple[SimCfg, dict]:
    """The object's mass, inertia and pad friction for the simulation, each with its source:
    ``mass_kg`` (``jfto simulate --mass``) first, then the task's ``task.json``
    (``object_mass_kg``, ``object_inertia_kg_m2``, ``object_friction``), else ``cfg``'s
    defaults. Returns (a copy of ``cfg`` with them, {"mass_kg", "mass_source", ...})."""
    from dataclasses import replace

    md = demos.metadata
    out = {}
    if mass_kg is not None:
        if not (math.isfinite(mass_kg) and mass_kg > 0):
            raise JftoError(f"--mass must be a positive mass in kg (e.g. 0.45), got {mass_kg}")
        mass, out["mass_source"] = float(mass_kg), "--mass"
    elif md.object_mass_kg is not None:
        mass, out["mass_source"] = float(md.object_mass_kg), "task.json object_mass_kg"
    else:
        mass, out["mass_source"] = float(cfg.object_mass_kg), \
            "the default, SimCfg.object_mass_kg (task.json gives no object_mass_kg)"
    inertia, out["inertia_source"] = None, "the mesh at uniform density"
    if md.object_inertia_kg_m2 is not None:
        I = np.asarray(md.object_inertia_kg_m2, dtype=float)
        inertia = (I * (mass / float(md.object_mass_kg))).tolist()   # scaled with a --mass override
        out["inertia_source"] = "task.json object_inertia_kg_m2" + (
            f" scaled by {mass / float(md.object_mass_kg):.4g} to --mass" if mass_kg is not None else "")
    if md.object_friction is not None:
        mu, out["friction_source"] = float(md.object_friction), "task.json object_friction"
    else:
        mu, out["friction_source"] = float(cfg.friction), "the default, SimCfg.friction (rubber pads)"
    out.update(mass_kg=mass, inertia_kg_m2=inertia, friction=mu)
    return replace(cfg, object_mass_kg=mass, object_inertia_kg_m2=inertia, friction=mu), out


def simulate_dir(plan_dir: str | Path, task: str | None = None, cfg: SimCfg | None = None, piper: Any = None,
                 progress: Callable | None = None, density: Any = None, mass_kg: float | None = None,
                 grip_force_source: str | None = None) -> tuple[dict, SimResult, Any]:
    """Simulate ``plan_dir/plan.npz``; write ``plan_dir/simulation.json``.

    Args:
        task: task name or demonstration-set directory (default: ``report.json``'s
            ``task_dir``, else its ``task``).
        density: a FlowDensity for ``avg_log_density`` (default: the one in the report's
            ``model_cache``, when present).
        mass_kg: the object's mass (kg), over the task's ``object_mass_kg`` (:func:`object_physics`).
        grip_force_source: where ``cfg.grip_force_N`` came from, for the report (default:
            the SimCfg default, the robot model's finger effort limit).
    Returns:
        (simulation.json content, the SimResult, the DemoSet).
    """
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task

    d = Path(plan_dir)
    plan = load_plan(d)
    report = read_plan_json(d / "report.json")
    # report.json's "task_dir" (the demonstration set the planner read) wins over its name.
    task = task or report.get("task_dir") or report.get("task") or plan.task
    if not task:
        raise JftoError(f"{d} has no report.json naming the task: pass --task NAME_OR_DIR")
    task_dir = resolve_task(task)
    demos = DemoSet.load(task_dir)
    cfg, physics = object_physics(demos, cfg or SimCfg(), mass_kg)
    if piper is None:
        from jfto_drake.robot.piper import Piper

        piper = Piper()
    n = plan.q.shape[0]
    X_WO_demos = np.asarray(demos.resample(n), dtype=float)
    phase = plan.phase if plan.phase is not None else np.asarray(demos.phase_grid(n), dtype=float)
    if plan.opening is None and report.get("opening") is not None:
        plan.opening = float(report["opening"])
    points_O = np.asarray(demos.object_mesh[0]) if demos.object_mesh is not None else demos.object_points_O
    faces_O = np.asarray(demos.object_mesh[1]) if demos.object_mesh is not None else None
    from jfto_drake.collision.windows import detected_contact_phases
    from jfto_drake.data.phases import contact_phases

    declared = "contact_phases" in ((demos.metadata.extra or {}) if demos.metadata is not None else {})
    # the planner's contacts: the declared ones, else those found in the demonstrations
    intended = contact_phases(demos) if declared else detected_contact_phases(demos)[0]
    res = simulate_plan(piper, plan, points_O, demos.scene_points_W, cfg, X_WO_demos=X_WO_demos,
                        progress=progress, object_faces_O=faces_O, fixtures_W=task_fixtures(demos),
                        contact_phases=intended)
    out = res.to_json()
    from jfto_drake.sim.grip import holding_margin

    out["object_physics"] = physics
    out["holding_margin"] = {**holding_margin(cfg.object_mass_kg, cfg.grip_force_N, cfg.friction,
                                              res.tracking.get("grip")),
                             "grip_force_source": grip_force_source or GRIP_FORCE_DEFAULT_SOURCE,
                             "friction_source": physics["friction_source"], "mass_source": physics["mass_source"]}
    out["task"] = report.get("task") or Path(str(task)).name
    out["task_dir"] = str(task_dir)
    out["plan_dir"] = str(d)
    if report.get("metrics"):
        out["report_metrics"] = {k: report["metrics"].get(k) for k in
                                 ("avg_dist_diff_m", "avg_rot_diff_rad", "avg_log_density")}
    if density is None and report.get("model_cache"):
        try:
            from jfto_drake.density import FlowDensity

            density = FlowDensity.load(Path(report["model_cache"]) / "density")
        except Exception as err:  # noqa: BLE001 - the metric is optional; say why it is missing
            out["log_density_error"] = f"{type(err).__name__}: {err}"
    if density is not None:
        X_sim = res.X_WO[res.waypoint_rows]
        out["metrics"]["avg_log_density"] = float(np.mean(density.log_prob(X_sim, phase, exact=True)))
        out["metrics_plan"]["avg_log_density"] = float(np.mean(density.log_prob(res.X_WO_plan, phase, exact=True)))
        out["metrics_difference"]["avg_log_density"] = abs(out["metrics"]["avg_log_density"]
                                                          - out["metrics_plan"]["avg_log_density"])
    else:
        out["metrics"]["avg_log_density"] = None
    md = out["metrics_difference"]
    out["within_target"] = bool(res.held and md.get("avg_dist_diff_m", 1.0) <= 0.01
                                and md.get("avg_rot_diff_rad", 1.0) <= 0.05)
    out["phase"] = np.asarray(phase).tolist()
    (d / "simulation.json").write_text(json.dumps(_finite(out), indent=1) + "\n", encoding="utf-8")
    return out, res, demos
