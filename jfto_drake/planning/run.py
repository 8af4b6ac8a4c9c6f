"""One whole planning job, for the bench (``jfto plan`` and the notebooks go through
``jfto_drake.api``: ``Planner.plan`` and ``Plan.save`` write the same report.json and plan.npz).

``run_plan_job`` loads or trains the models, plans, verifies and writes
``report.json`` and ``plan.npz`` into ``out_dir``. The Meshcat page is written by a
``scene_writer(path, ctx, result)`` the caller passes (the CLI passes the viz one:
planning does not import viz). Never crashes on an unreachable task: the report says
which phases were unreachable and ``success`` is False.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

from jfto_drake.task_models import ContextFactory, ModelCfg, load_context
from .planner import PlannerCfg, plan
from .problem import ProblemCfg
from .report import build_report, density_smoothing, write_outputs


@dataclass
class PlanJob:
    """A ``jfto plan`` invocation."""

    task: str
    out_dir: str
    method: str = "joint"
    solver: str = "snopt"
    seed: int = 0
    cache_dir: str | None = None
    planner: PlannerCfg = field(default_factory=PlannerCfg)
    problem: ProblemCfg = field(default_factory=ProblemCfg)
    models: ModelCfg = field(default_factory=ModelCfg)


def run_plan_job(job: PlanJob, progress: Callable | None = None, scene_writer: Callable | None = None,
                 context_cache: dict | None = None) -> dict:
    """Run ``job``; returns the report dict (also written to ``out_dir/report.json``).

    ``context_cache`` (dict) lets a caller (the bench) reuse loaded contexts per task.
    """
    from jfto_drake.data.registry import resolve_task

    t0 = time.perf_counter()
    task_dir = resolve_task(job.task)
    pcfg = replace(job.planner, method=job.method, solver=job.solver, seed=job.seed)
    job = replace(job, models=replace(job.models, seed=int(job.seed)))   # a seed is an independent run: it trains its own models
    key = (str(task_dir), repr(job.models), repr(job.problem))
    if context_cache is not None and key in context_cache:
        ctx, info = context_cache[key]
        info = dict(info, trained=False, stages_s=None)   # loaded before, by another job
    else:
        ctx, info = load_context(task_dir, job.models, job.problem, job.cache_dir, progress)
        if context_cache is not None:
            context_cache[key] = (ctx, info)
    t_load = time.perf_counter() - t0
    factory = ContextFactory(str(task_dir), job.models, job.problem, job.cache_dir) \
        if (pcfg.workers > 1 or pcfg.ray_address) else None
    result = plan(ctx, pcfg, ctx_factory=factory, progress=progress)
    name = job.task if not Path(job.task).is_dir() else Path(job.task).name
    report = build_report(result, name, job.method, job.solver, job.seed,
                          extra_timing={"load_models_s": t_load, "models_trained": info["trained"],
                                        "load_stages_s": info.get("stages_s")})
    report["model_cache"] = info["cache_dir"]
    report["density_smoothing"] = density_smoothing(getattr(ctx, "density", None))
    report["task_dir"] = str(Path(task_dir).resolve())
    windows = ctx.collision_windows() if hasattr(ctx, "collision_windows") else None
    if windows is not None:  # the lift-off window and the contact phases, and where each came from
        report["collision_windows"] = windows.to_dict()
    paths = write_outputs(job.out_dir, report, result)
    if scene_writer is not None:
        try:
            scene_writer(Path(job.out_dir) / "scene.html", ctx, result)
        except Exception as exc:  # the plan stands without its picture; say so
            report["scene_html_error"] = f"{type(exc).__name__}: {exc}"
    report["timing"]["total_s"] = time.perf_counter() - t0
    import json

    paths["report"].write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return report
