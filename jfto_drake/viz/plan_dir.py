"""Everything about one ``jfto plan`` output directory, drawn into a Meshcat.

Used by ``jfto view DIR`` (live, localhost) and by the notebooks. Reads ``plan.npz``,
``report.json`` (task, model cache), ``simulation.json`` when present, and the task's
demonstration set.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from jfto_drake.viz.meshcat_scene import add_density_samples, add_grasp_candidates
from jfto_drake.viz.static import draw_plan


def draw_plan_dir(meshcat, plan_dir: str | Path, piper: Any = None, task: str | None = None,
                  n_density_samples: int = 300, n_grasps: int = 40, seed: int = 0) -> dict[str, Any]:
    """Draw the plan in ``plan_dir`` (and its simulation, density samples, grasp candidates).

    Density samples need the report's ``model_cache`` (a saved FlowDensity); grasp
    candidates need ``jfto_drake.grasp.sample_gpg_grasps``. What could not be drawn is
    listed in the returned ``{"skipped": {...}}`` with the reason.
    """
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.sim.plan_io import PlanFormatError, load_plan, read_plan_json

    d = Path(plan_dir)
    plan = load_plan(d)
    report = read_plan_json(d / "report.json")
    task = task or report.get("task") or plan.task
    demos = DemoSet.load(resolve_task(task)) if task else None
    if piper is None:
        from jfto_drake.robot.piper import Piper

        piper = Piper()
    sim = read_plan_json(d / "simulation.json") or None
    kw: dict[str, Any] = {}
    if demos is not None:
        kw.update(object_mesh=demos.object_mesh, object_points_O=demos.object_points_O,
                  scene_points_W=demos.scene_points_W, X_WO_demos=[x.X_WO for x in demos])
    else:
        from jfto_drake.bench.selfplan import box_points_O

        kw.update(object_points_O=box_points_O())
    if sim is not None:
        try:
            rec = sim["recording"]
            t = np.asarray(rec["t"], dtype=float)
            # simulation.json keeps object positions at every sample and full poses at the waypoints;
            # draw the object at the waypoints' full poses (times of the plan's waypoints).
            X_wp = np.asarray(sim["object_trajectory"]["X_WO"], dtype=float)
            t_wp = np.asarray(sim["object_trajectory"]["t"], dtype=float)
            q_rec = np.asarray(rec["q"], dtype=float)
            if t.ndim != 1 or t_wp.ndim != 1 or X_wp.shape != (len(t_wp), 4, 4) or q_rec.ndim != 2 or not len(q_rec):
                raise ValueError("recording t/q or object_trajectory t/X_WO have inconsistent shapes")
        except (KeyError, TypeError, ValueError) as err:
            raise PlanFormatError(f"file {d / 'simulation.json'}: malformed ({type(err).__name__}: {err}); "
                                  f"run `jfto simulate {d}` again") from None
        rows = np.searchsorted(t, t_wp)
        kw.update(X_WO_sim=X_wp, t_sim=t_wp, q_sim=q_rec[np.clip(rows, 0, len(q_rec) - 1)])
    info = draw_plan(meshcat, piper, plan.q, plan.t, X_OG=plan.X_OG,
                     opening=plan.opening if plan.opening is not None else 0.0, **kw)
    skipped: dict[str, str] = {}
    if demos is not None and n_density_samples > 0:
        try:
            from jfto_drake.density import FlowDensity

            dens = FlowDensity.load(Path(report["model_cache"]) / "density")
            phase = np.repeat(np.linspace(0.0, 1.0, 10), max(n_density_samples // 10, 1))
            X = np.asarray(dens.sample(phase, seed=seed))  # (N, 4, 4), one pose per phase
            add_density_samples(meshcat, X, dens.log_prob(X, phase))
        except Exception as err:  # noqa: BLE001 - optional layer, reported
            skipped["density"] = f"{type(err).__name__}: {err}"
    if demos is not None and n_grasps > 0:
        try:
            from jfto_drake.grasp import sample_gpg_grasps

            X_OG = np.asarray(sample_gpg_grasps(demos.object_points_O, piper.gripper, seed=seed))[:n_grasps]
            X_WO0 = demos[0].X_WO[0]
            add_grasp_candidates(meshcat, X_WO0 @ X_OG)
        except Exception as err:  # noqa: BLE001
            skipped["grasps"] = f"{type(err).__name__}: {err}"
    return {**info, "task": task, "simulation": sim is not None, "skipped": skipped}

