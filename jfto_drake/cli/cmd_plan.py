"""``jfto plan``: train or load the models, plan one grasp and trajectory, verify, report."""
from __future__ import annotations


#: exit status when no plan verified (``success`` false in report.json)
EXIT_NO_PLAN = 1


def register(sub) -> None:
    p = sub.add_parser("plan", help="plan a grasp and joint trajectory for a task (JFTO)",
                       description="Train or load the task's models, plan one grasp and joint trajectory, verify "
                       "it, write the report. The task is checked first (`jfto data check --cheap`, about a "
                       "second). Exit status: 0 when a plan verified (success true), 1 when none did (success "
                       "false; report.json says why), 2 for bad input, 3 when the check finds the task cannot "
                       "be planned (nothing trained).")
    p.add_argument("--task", required=True, help="benchmark task name or demonstration-set directory")
    p.add_argument("--method", choices=["joint", "sequential", "distance"], default="joint")
    p.add_argument("--solver", choices=["snopt", "ipopt", "nlopt", "adam"], default="snopt")
    p.add_argument("--seed", type=int, default=0,
                   help="an independent run: the starts' order and the training seed of the density, the grasp "
                        "model and the field (each seed has its own models in the cache)")
    p.add_argument("--out", required=True, help="output directory (report.json, plan.npz, scene.html)")
    p.add_argument("--cache", default=None, help="model cache directory (default $JFTO_CACHE, else ~/.cache/jfto_drake)")
    p.add_argument("--starts", type=int, default=4, help="number of initial guesses (multi-start)")
    p.add_argument("--workers", type=int, default=None,
                   help="parallel local processes for the starts (default 1: in-process, the starts solved "
                        "in rank order and the first verified plan wins; N > 1 solves every start)")
    p.add_argument("--ray", default=None, metavar="ADDRESS", help="run the starts on a Ray cluster at ADDRESS")
    p.add_argument("--waypoints", type=int, default=33, help="T + 1 waypoints (default 33: T = 32)")
    p.add_argument("--quick", action="store_true", help="small models (fast training; for smoke runs)")
    p.add_argument("--parameterization", choices=["waypoints", "bspline"], default="waypoints",
                   help="decision variables: the waypoints (default) or B-spline control points")
    p.add_argument("--control-points", type=int, default=10, help="B-spline control points per joint")
    p.add_argument("--iterations", type=int, default=None, metavar="N",
                   help="iteration limit of the solver: SNOPT major iterations (default 50), IPOPT "
                        "iterations (default 300)")
    p.add_argument("--grasp-geometry", choices=["retry", "always", "never"], default="retry",
                   help="the smooth grasp tests in the solves: retry (default: plan without them first, again "
                        "with them when the geometric grasp check rejected every plan or the verified grasp is "
                        "not flush), always, never")
    p.add_argument("--sequential-grasp", choices=["t0", "trajectory"], default="t0",
                   help="--method sequential: rank its grasps by S_G with reachability at t = 0 only (t0, "
                        "default) or by the reach along the demonstration (trajectory, the joint planner's ranking)")
    p.add_argument("--sequential-target", choices=["all", "reference"], default="all",
                   help="--method sequential: its second stage minimises the mean distance to all demonstrations "
                        "(all, default) or the distance to the one demonstration its initial guess follows (reference)")
    p.add_argument("--no-html", action="store_true", help="skip scene.html")
    p.set_defaults(func=run)


#: typical seconds of ``jfto plan``'s work on this project's 2-core CPU machine, the estimate's
#: starting point (StageBars scales the steps not yet run by how fast the run's first steps went
#: against these). Default models: a first ``jfto plan --task cup`` on an empty cache, the
#: machine otherwise idle (``benchmarks/bench_first_plan.py``; docs/decisions.md, the grasp
#: ascent); ``--quick``'s as measured on cup with the two cores shared with other work.
TYPICAL_STEP_S = {"default": {"density": 52.0, "grasp": 107.0}, "quick": {"density": 13.0, "grasp": 365.0},
                  "planning_per_start": 5.0}


def expected_step_s(task: str, model_cfg, cache_dir, n_starts: int) -> list:
    """Expected seconds of each of PLAN_STEPS for this run: 0 for a model the cache holds
    (loaded, not trained), the typical time otherwise; None where the task cannot be resolved.
    When both models train on a machine of two or more cores the grasp model trains beside the
    density (``task_models.load_or_train``): its step is the wait after the density."""
    import os

    from jfto_drake.task_models import ModelCfg, models_to_train
    from jfto_drake.data.registry import resolve_task

    try:
        todo = models_to_train(resolve_task(task), model_cfg, cache_dir)
    except (FileNotFoundError, KeyError, OSError):
        return [None, None, None]
    from dataclasses import replace

    typ = TYPICAL_STEP_S["quick" if replace(model_cfg, seed=0) == ModelCfg.quick() else "default"]
    density = typ["density"] if "density" in todo else 0.0
    grasp = typ["grasp"] if "grasp" in todo else 0.0
    if density and grasp and (os.cpu_count() or 1) >= 2:
        grasp = max(grasp - density, 0.0)
    return [density, grasp, TYPICAL_STEP_S["planning_per_start"] * max(int(n_starts), 1)]


def _num(v, digits: int) -> str:
    """A report number, or n/a where the report could not give it (None)."""
    return "n/a" if v is None else f"{v:.{digits}f}"


def _clearance_lines(m: dict) -> list[str]:
    """The scene clearance: the least, what touches there, and the clearance without the
    carried object's resting contact (the object on its support at the grasp)."""
    d, at = m.get("min_clearance_m"), m.get("min_clearance_at")
    cap = m.get("clearance_capped_m")
    if d is None:
        return ["  min clearance n/a m (the path check gave no clearance)"]
    if at is None:   # nothing within the checker's query distance
        return [f"  min clearance {d:.4f} m: nothing comes closer to the scene than the check's reach "
                f"({_num(cap, 3)} m) along the path"]
    a, b = at["bodies"]
    mover = b if a == "scene" else a
    what = "the carried object" if mover == "carried_object" else f"the arm's {mover}"
    out = f"  min clearance {d:.4f} m (least distance to the scene): {what} at waypoint {at['waypoint']:.1f}"
    e, e_at = m.get("min_clearance_excl_rest_m"), m.get("min_clearance_excl_rest_at")
    rest = e_at != at and mover == "carried_object"
    if rest:
        out += " (the object resting on its support at the grasp, as demonstrated)"
    lines = [out]
    if rest and e is not None:
        if e_at is None:
            lines.append(f"    without that resting contact: nothing within {_num(cap, 3)} m of the scene")
        else:
            a, b = e_at["bodies"]
            mover = b if a == "scene" else a
            what = "the carried object" if mover == "carried_object" else f"the arm's {mover}"
            lines.append(f"    without that resting contact: {e:.4f} m ({what} at waypoint {e_at['waypoint']:.1f})")
    return lines


def summary_lines(rep: dict) -> list[str]:
    """What ``jfto plan`` prints about a report.json dict: each number with what it means."""
    m, v = rep["metrics"], rep["verification"]
    lines = [f"task {rep['task']}  method {rep['method']}  solver {rep['solver']}  seed {rep['seed']}",
             f"  success {rep['success']}  ({rep['solver_status']}; success: every check of the plan passed, "
             "report.json 'verification')"]
    if not rep["success"]:
        for f in v["failures"]:
            lines.append(f"  - {f}")
        if rep.get("unreachable_phases"):
            ph = rep["unreachable_phases"]
            lines.append(f"  - {len(ph)} phases unreachable by IK for every grasp tried (first {ph[:5]})")
    lines.append(f"  avg dist {_num(m.get('avg_dist_diff_m'), 4)} m  avg rot {_num(m.get('avg_rot_diff_rad'), 4)} rad "
                 "(mean position / rotation error of the planned object path against the closest demonstration)")
    tube = m.get("follow_tube_m")
    fol = m.get("follows_demonstration")
    if fol is not None:
        lines.append(f"  follows demonstration {m.get('closest_demonstration')}: {fol} (whether the object stays "
                     f"within {_num(tube, 2)} m of that closest demonstration at every phase: it comes "
                     f"{_num(m.get('max_dist_diff_m'), 3)} m off at most; reported, not a check: a plan along another "
                     "path the density allows still succeeds)")
    lines.append(f"  avg log-density {_num(m.get('avg_log_density'), 3)} (how typical of the demonstrations the "
                 "object path is, under the learned density; higher is closer)")
    lines.append(f"  grasp feasibility {_num(m.get('grasp_feasibility'), 3)} (the grasp model's score, >= 0.5 "
                 f"accepts)  grasp valid {v.get('grasp_valid')} (the geometric check)  grasp-to-object "
                 f"{_num(m.get('grasp_to_object_m'), 4)} m (G to the nearest object point)")
    lines += _clearance_lines(m)
    t = rep["timing"]
    lines.append(f"  total {t['total_s']:.2f} s (solve {t['solve_s']:.2f} s, {t['cost_evaluations']} evaluations)")
    passes = t.get("passes") or []
    if len(passes) > 1:
        why = passes[0].get("unflush") or "no verified plan, a grasp rejected by the geometric check"
        lines.append(f"  planned twice: without the smooth grasp tests ({passes[0]['total_s']:.1f} s; {why}), then "
                     f"with them ({passes[1]['total_s']:.1f} s; "
                     f"{'kept' if passes[1].get('kept', True) else 'not verified, the first kept'})")
    return lines


def run(args) -> int:
    from jfto_drake.cli.checks import check_plan_args

    # arguments, --out, --cache and the task's files, before torch or any model is loaded
    check_plan_args(args)
    import torch
    from threadpoolctl import threadpool_limits

    # one BLAS / torch thread: on the 2-core machine uncapped BLAS threads made the same
    # work 684 s instead of 54 s (``docs/decisions.md``)
    torch.set_num_threads(1)
    with threadpool_limits(1):
        return _run(args)


def _run(args) -> int:
    import time
    from dataclasses import replace

    from jfto_drake import api
    from jfto_drake.cli._common import PLAN_STEPS, StageBars
    from jfto_drake.errors import JftoError
    from jfto_drake.task_models import ModelCfg
    from jfto_drake.planning.bspline import BsplineCfg
    from jfto_drake.planning.planner import PlannerCfg

    from jfto_drake.cli.cmd_data import precheck

    t0 = time.perf_counter()
    if (code := precheck(args.task, args.out)) is not None:   # stop in seconds when it cannot be planned
        return code
    # in-process by default: each spawned worker loads torch, Drake and the models again
    # (seconds on a 2-core machine), and serial solves stop at the first verified plan
    workers = args.workers if args.workers is not None else 1
    limits = {}
    if args.iterations is not None:
        if args.iterations < 1:
            raise JftoError(f"--iterations must be a positive number of iterations, got {args.iterations}")
        from jfto_drake.planning.solvers import IpoptCfg, SnoptCfg

        limits = {"snopt": SnoptCfg(major_iterations_limit=args.iterations), "ipopt": IpoptCfg(max_iter=args.iterations)}
    cfg = PlannerCfg(workers=workers, ray_address=args.ray, parameterization=args.parameterization,
                     grasp_geometry=args.grasp_geometry, sequential_grasp=args.sequential_grasp,
                     sequential_target=args.sequential_target,
                     bspline=BsplineCfg(n_control_points=args.control_points), **limits)
    # the seed trains the models too (Planner does the same replace): the estimate looks up that cache entry
    models = replace(ModelCfg.quick() if args.quick else ModelCfg(), seed=args.seed)
    exp = expected_step_s(args.task, models, args.cache, args.starts)
    steps = StageBars(PLAN_STEPS, exp, t0=t0)
    steps.begin("the task's models are not in the model cache: this run trains them, later runs load them"
                if any(exp[:2]) else None)
    try:
        with steps as progress:
            t_job = time.perf_counter()
            planner = api.Planner(args.task, solver=args.solver, method=args.method, seed=args.seed, quick=models,
                                  cache=args.cache, n_starts=args.starts, waypoints=args.waypoints,
                                  planner_cfg=cfg, progress=progress)
            plan = planner.plan()
            # the job's total: loading (or training) the models and planning
            plan.report["timing"]["total_s"] = time.perf_counter() - t_job
            plan.save(args.out, html=not args.no_html)
    except FileNotFoundError as exc:
        raise JftoError(str(exc)) from exc
    rep = plan.report
    for line in summary_lines(rep):
        print(line)
    print(f"  wrote {args.out}/report.json, plan.npz" + ("" if args.no_html else ", scene.html"))
    return 0 if rep["success"] else EXIT_NO_PLAN
