"""``jfto demo``: the first five minutes.

Plans the ``cup`` task with SNOPT (``jfto plan``, small models unless ``--full``, 2 starts),
simulates the plan (``jfto simulate``),
prints the metrics table and says where the HTML and figures are. Before that it prints
the Piper's reach and the doctor's one-line summary. When planning cannot run in this
checkout (a module missing, no task data), it says so plainly and why, and exits 1.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np


def register(sub) -> None:
    p = sub.add_parser("demo", help="the first five minutes: load a task, show what this installation can do")
    p.add_argument("--task", default="cup", help="task name or demonstration-set directory (default: cup)")
    p.add_argument("--samples", type=int, default=2000,
                   help="random in-limit configurations used to estimate the reach (default: 2000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random configurations")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--out", default="out/demo", help="output directory (default: out/demo)")
    p.add_argument("--full", action="store_true",
                   help="the full-size learned models (default: the small --quick ones, so the demo stays short)")
    p.add_argument("--no-plan", action="store_true", help="only the reach and the doctor summary")
    p.set_defaults(func=run)


def piper_reach(piper: Any, n_samples: int = 2000, seed: int = 0) -> dict[str, float]:
    """Reach of the Piper: distance of G from the shoulder over random in-limit configurations.

    Args:
        piper: a ``jfto_drake.robot.Piper``.
        n_samples: number of configurations drawn uniformly inside ``[q_lower, q_upper]``.
        seed: seed of the ``np.random.Generator``.

    Returns:
        ``{"max_m", "median_m", "n_samples"}``; the shoulder is the origin of ``link2``
        (the joint-2 axis) at the home configuration, in W, metres. Joint 1 rotates
        about the vertical axis through it, so that point does not move.
    """
    if n_samples < 1:
        from jfto_drake.errors import JftoError

        raise JftoError(f"--samples must be at least 1, got {n_samples}")
    rng = np.random.default_rng(seed)
    q_lo = np.asarray(piper.q_lower, dtype=float)
    q_hi = np.asarray(piper.q_upper, dtype=float)
    q = rng.uniform(q_lo, q_hi, size=(n_samples, q_lo.shape[0]))
    poses = piper.link_poses(np.asarray(piper.q_home, dtype=float))
    shoulder_name = "link2" if "link2" in poses else sorted(poses)[min(2, len(poses) - 1)]
    p_WS = np.asarray(poses[shoulder_name])[:3, 3]
    p_WG = np.asarray(piper.X_WG_batch(q))[:, :3, 3]
    d = np.linalg.norm(p_WG - p_WS, axis=1)
    return {"max_m": float(d.max()), "median_m": float(np.median(d)), "n_samples": int(n_samples),
            "shoulder_link": shoulder_name}


def _load_task(name: str) -> dict[str, Any]:
    from jfto_drake.data.registry import resolve_task

    try:
        path = resolve_task(name)
    except Exception as err:  # noqa: BLE001 - reported, not fatal, in the interim demo
        return {"loaded": False, "reason": f"{type(err).__name__}: {err}"}
    if not path.is_dir():
        return {"loaded": False, "reason": f"{path} does not exist (generate it with `jfto data`)"}
    try:
        from jfto_drake.data.demoset import DemoSet
    except ImportError as err:
        return {"loaded": False, "path": str(path), "reason": f"demonstration-set module missing: {err}"}
    demos = DemoSet.load(path)
    return {"loaded": True, "path": str(path), "demonstrations": len(demos),
            "object_points": int(np.asarray(demos.object_points_O).shape[0]),
            "scene_points": int(np.asarray(demos.scene_points_W).shape[0])}


def _plan_and_simulate(args, task_dir) -> dict[str, Any]:
    """Plan ``task_dir`` with SNOPT and simulate it; returns {report, simulation, paths}."""
    import os
    import time
    from pathlib import Path

    import torch

    from jfto_drake import api
    from jfto_drake.task_models import ModelCfg
    from jfto_drake.planning.planner import PlannerCfg
    from jfto_drake.sim.job import simulate_dir
    from jfto_drake.viz.plots import plot_object_errors

    torch.set_num_threads(1)
    out = Path(args.out)
    t0 = time.perf_counter()
    planner = api.Planner(str(task_dir), solver="snopt", seed=args.seed, n_starts=2,
                          quick=ModelCfg() if args.full else ModelCfg.quick(),
                          planner_cfg=PlannerCfg(workers=min(2, os.cpu_count() or 1)))
    plan = planner.plan()
    plan.report["timing"]["total_s"] = time.perf_counter() - t0   # loading the models and planning
    plan.save(out, html=True)
    report = plan.report
    sim, res, demos = simulate_dir(out, str(task_dir))
    png = plot_object_errors(out / "simulation_errors.png", np.asarray(sim["phase"]),
                             np.asarray(demos.resample(len(res.waypoint_rows))),
                             int(sim["metrics"]["closest_demonstration"]), res.X_WO_plan,
                             res.X_WO[res.waypoint_rows], title="cup: plan and simulation")
    return {"report": report, "simulation": sim,
            "paths": {"report": str(out / "report.json"), "scene_html": str(out / "scene.html"),
                      "simulation": str(out / "simulation.json"), "figure": str(png)}}


def run(args) -> int:
    import time

    t0 = time.perf_counter()
    out: dict[str, Any] = {"task": _load_task(args.task)}
    if not out["task"]["loaded"] and not args.no_plan:
        from jfto_drake.data.registry import TASK_NAMES

        if args.task in TASK_NAMES:  # a clone without shipped data: generate the task under out/
            from jfto_drake.data.tasks.generate import generate

            generate(Path(args.out).parent / "tasks", [args.task], seed=0)
            out["task"] = _load_task(str(Path(args.out).parent / "tasks" / args.task))
            out["task"]["generated"] = True
    try:
        from jfto_drake.robot import Piper
    except ImportError as err:
        out["reach"] = {"ok": False, "reason": f"robot module not available: {err}"}
    else:
        out["reach"] = piper_reach(Piper(), args.samples, args.seed)
    from jfto_drake.doctor import report

    out["doctor"] = report()
    rc = 0
    if args.no_plan:
        out["planning"] = "skipped (--no-plan)"
    elif not out["task"]["loaded"]:
        out["planning"] = f"not run: task {args.task} not loaded ({out['task']['reason']})"
        rc = 1
    else:
        try:
            out.update(_plan_and_simulate(args, out["task"]["path"]))
            out["planning"] = "done"
        except (ImportError, AttributeError, FileNotFoundError, NotImplementedError) as err:
            out["planning"] = f"not available in this checkout: {type(err).__name__}: {err}"
            rc = 1
    out["total_s"] = time.perf_counter() - t0
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return rc
    _print(args, out)
    return rc


def _print(args, out: dict[str, Any]) -> None:
    t = out["task"]
    if t["loaded"]:
        print(f"task {args.task}: {t['demonstrations']} demonstrations, {t['object_points']} object points, "
              f"{t['scene_points']} scene points ({t['path']})")
    else:
        print(f"task {args.task}: not loaded ({t['reason']})")
    r = out["reach"]
    if "max_m" in r:
        print(f"Piper reach: max {r['max_m']:.3f} m, median {r['median_m']:.3f} m of G from the shoulder "
              f"({r['n_samples']} random in-limit configurations)")
    else:
        print(f"Piper reach: unknown ({r['reason']})")
    d = out["doctor"]
    print("doctor: " + ", ".join(f"{k}={'yes' if d[k] else 'no'}"
                                 for k in ("snopt", "ipopt", "nlopt", "torch", "open3d", "rendering", "browser")))
    print(f"planning: {out['planning']}")
    if "report" in out:
        rep, sim = out["report"], out["simulation"]
        m, ms = rep["metrics"], sim["metrics"]
        print(f"\nplan ({rep['solver']}, seed {rep['seed']}): success {rep['success']} ({rep['solver_status']}), "
              f"solve {rep['timing']['solve_s']:.1f} s")
        print(f"  {'metric':24s} {'plan':>10s} {'simulated':>10s}")
        for k in ("avg_dist_diff_m", "avg_rot_diff_rad", "avg_log_density"):
            a, b = m.get(k), ms.get(k)
            fa = f"{a:10.4f}" if isinstance(a, (int, float)) else f"{'-':>10s}"
            fb = f"{b:10.4f}" if isinstance(b, (int, float)) else f"{'-':>10s}"
            print(f"  {k:24s} {fa} {fb}")
        for k in ("grasp_feasibility", "min_clearance_m", "joint_limit_violation_rad"):
            if isinstance(m.get(k), (int, float)):
                print(f"  {k:24s} {m[k]:10.4f}")
        print(f"  simulation: held {sim['held']}, slip {sim['slip_m'] * 100:.2f} cm / "
              f"{sim['slip_rad'] * 57.29578:.2f} deg, peak torque {sim['peak_torque_ratio']:.0%} of the limit, "
              f"{len(sim['unexpected_contacts'])} unexpected contact pairs")
        for f in sim["failure_reasons"]:
            print(f"    - {f}")
        p = out["paths"]
        print(f"\nMeshcat scene (open in a browser): {p['scene_html']}")
        print(f"reports: {p['report']}, {p['simulation']}; figure: {p['figure']}")
        print(f"live viewer: jfto view {Path(p['report']).parent}")
    print(f"demo took {out['total_s']:.0f} s")
    sys.stdout.flush()
