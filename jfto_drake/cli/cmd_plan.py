"""``jfto plan``: train or load the models, plan one grasp and trajectory, verify, report."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("plan", help="plan a grasp and joint trajectory for a task (JFTO)")
    p.add_argument("--task", required=True, help="benchmark task name or demonstration-set directory")
    p.add_argument("--method", choices=["joint", "sequential", "distance"], default="joint")
    p.add_argument("--solver", choices=["snopt", "ipopt", "nlopt", "adam"], default="snopt")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="output directory (report.json, plan.npz, scene.html)")
    p.add_argument("--cache", default=None, help="model cache directory (default ~/.cache/jfto_drake)")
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
                   help="iteration limit of the solver: SNOPT major iterations per block (default 50; "
                        "SNOPT goes on in up to 3 blocks while its cost still falls), IPOPT iterations "
                        "(default 300)")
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


def _scene_writer(path, ctx, result) -> None:
    from jfto_drake.viz import static_plan_html

    static_plan_html(path, ctx.piper, result.q, result.t_s, X_OG=result.X_OG,
                     object_mesh=ctx.demos.object_mesh, object_points_O=ctx.demos.object_points_O,
                     scene_points_W=ctx.demos.scene_points_W, X_WO_demos=[d.X_WO for d in ctx.demos],
                     opening=ctx.opening)


def run(args) -> int:
    from jfto_drake.cli.checks import check_plan_args

    # arguments, --out, --cache and the task's files, before torch or any model is loaded
    check_plan_args(args)
    import torch
    from threadpoolctl import threadpool_limits

    # one BLAS / torch thread: on the 2-core machine uncapped BLAS threads made the same
    # work 684 s instead of 54 s (grasp-engineer measurement)
    torch.set_num_threads(1)
    with threadpool_limits(1):
        return _run(args)


def _run(args) -> int:
    import os

    from jfto_drake.cli._common import StageBars
    from jfto_drake.errors import JftoError
    from jfto_drake.planning.models import ModelCfg
    from jfto_drake.planning.bspline import BsplineCfg
    from jfto_drake.planning.planner import PlannerCfg
    from jfto_drake.planning.problem import ProblemCfg
    from jfto_drake.planning.run import PlanJob, run_plan_job

    # in-process by default: each spawned worker loads torch, Drake and the models again
    # (seconds on a 2-core machine), and serial solves stop at the first verified plan
    workers = args.workers if args.workers is not None else 1
    limits = {}
    if args.iterations is not None:
        if args.iterations < 1:
            raise JftoError(f"--iterations must be a positive number of iterations, got {args.iterations}")
        from jfto_drake.planning.solvers import IpoptCfg, SnoptCfg

        limits = {"snopt": SnoptCfg(major_iterations_limit=args.iterations), "ipopt": IpoptCfg(max_iter=args.iterations)}
    job = PlanJob(task=args.task, out_dir=args.out, method=args.method, solver=args.solver, seed=args.seed,
                  cache_dir=args.cache,
                  planner=PlannerCfg(n_starts=args.starts, workers=workers, ray_address=args.ray,
                                     parameterization=args.parameterization, grasp_geometry=args.grasp_geometry,
                                     sequential_grasp=args.sequential_grasp,
                                     sequential_target=args.sequential_target,
                                     bspline=BsplineCfg(n_control_points=args.control_points), **limits),
                  problem=ProblemCfg(n_waypoints=args.waypoints),
                  models=ModelCfg.quick() if args.quick else ModelCfg())
    try:
        with StageBars() as progress:
            rep = run_plan_job(job, progress=progress, scene_writer=None if args.no_html else _scene_writer)
    except FileNotFoundError as exc:
        raise JftoError(str(exc)) from exc
    m = rep["metrics"]
    print(f"task {rep['task']}  method {rep['method']}  solver {rep['solver']}  seed {rep['seed']}")
    print(f"  success {rep['success']}  ({rep['solver_status']})")
    if not rep["success"]:
        for f in rep["verification"]["failures"]:
            print(f"  - {f}")
        if rep.get("unreachable_phases"):
            ph = rep["unreachable_phases"]
            print(f"  - {len(ph)} phases unreachable by IK for every grasp tried (first {ph[:5]})")
    def f(key, digits):  # a metric the report could not give (None) prints as n/a
        v = m.get(key)
        return "n/a" if v is None else f"{v:.{digits}f}"

    print(f"  avg dist {f('avg_dist_diff_m', 4)} m  avg rot {f('avg_rot_diff_rad', 4)} rad  "
          f"avg log-density {f('avg_log_density', 3)}")
    print(f"  grasp feasibility {f('grasp_feasibility', 3)}  grasp valid {rep['verification'].get('grasp_valid')}"
          f"  grasp-to-object {f('grasp_to_object_m', 4)} m  min clearance {f('min_clearance_m', 4)} m")
    t = rep["timing"]
    print(f"  total {t['total_s']:.2f} s (solve {t['solve_s']:.2f} s, {t['cost_evaluations']} evaluations)")
    passes = t.get("passes") or []
    if len(passes) > 1:
        why = passes[0].get("unflush") or "no verified plan, a grasp rejected by the geometric check"
        print(f"  planned twice: without the smooth grasp tests ({passes[0]['total_s']:.1f} s; {why}), then with "
              f"them ({passes[1]['total_s']:.1f} s; {'kept' if passes[1].get('kept', True) else 'not verified, the first kept'})")
    print(f"  wrote {args.out}/report.json, plan.npz" + ("" if args.no_html else ", scene.html"))
    return 0
