"""``jfto bench``: Table I, the solver comparison, the multimodality study, the generalisation suite."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmark tables: joint vs sequential, solvers, multimodality")
    # None: the full benchmark's value (BenchCfg) or, with --quick, the quick one (bench.QUICK)
    p.add_argument("--tasks", nargs="+", default=None, help="Table I tasks (default: the 7 of the paper)")
    p.add_argument("--solver-tasks", nargs="+", default=None,
                   help="tasks of the solver comparison (default: --tasks; with --quick the first of them)")
    p.add_argument("--methods", nargs="+", default=None, choices=["joint", "sequential", "distance"])
    p.add_argument("--solvers", nargs="+", default=None, choices=["snopt", "ipopt", "nlopt", "adam"])
    p.add_argument("--seeds", type=int, default=None, help="seeds per task and method (default 3; --quick 1)")
    p.add_argument("--starts", type=int, default=None, help="Table I: initial guesses per plan (default 4; --quick 1)")
    p.add_argument("--waypoints", type=int, default=None, help="T + 1 waypoints (default 33; --quick 17)")
    p.add_argument("--inits", type=int, default=None, help="multimodality initialisations (default 40; --quick 6)")
    p.add_argument("--multimodal-task", default=None, help="default metertape_multimodal")
    p.add_argument("--inits-w-range", nargs=2, type=float, default=None, metavar=("LO", "HI"),
                   help="multimodality: blend weights of the initialisations drawn from U(LO, HI) "
                        "(default 0.3 0.7: every start outside every demonstrated mode)")
    p.add_argument("--inits-noise", type=float, default=None,
                   help="multimodality: joint noise (rad) added to the blends after t = 0 (default 0.02)")
    p.add_argument("--parts", nargs="+", default=["table1", "solvers", "multimodal"],
                   choices=["table1", "solvers", "multimodal", "generalisation", "first_plan"],
                   help="generalisation: the suite of new tasks (jfto_drake/bench/generalisation.py), planned "
                        "and simulated per task and seed; first_plan (not run by default): each task's first "
                        "`jfto plan` on an empty model cache, timed by stage, with its peak memory "
                        "(OUT/first_plan/report.json)")
    p.add_argument("--generalisation-tasks", default=None, metavar="DIR",
                   help="read the generalisation tasks from DIR (default: build them into OUT/tasks)")
    p.add_argument("--first-plan-baseline", action="append", default=[], metavar="COMMIT",
                   help="first_plan: also run this commit (or source folder) beside this code (repeatable)")
    p.add_argument("--parameterization", choices=["waypoints", "bspline"], default=None,
                   help="the planner's decision variables (default waypoints; Adam always uses waypoints)")
    p.add_argument("--control-points", type=int, default=None, help="B-spline control points per joint (10)")
    p.add_argument("--workers", type=int, default=None, help="local processes per plan for the multi-start (1)")
    p.add_argument("--solver-grasp-geometry", choices=["never", "always"], default=None,
                   help="the solver comparison's smooth grasp tests, one pass so every solver solves the same "
                        "problem: never (default, the plan's first pass) or always")
    p.add_argument("--solver-starts", type=int, default=None,
                   help="solver comparison: starts per problem, of one demonstration (Adam's batch) (default 4; "
                        "--quick 2)")
    p.add_argument("--solver-cap-s", type=float, default=None,
                   help="solver comparison: each solver's wall-time cap over its starts, s (default 6; --quick 3)")
    p.add_argument("--sequential-grasp", choices=["t0", "trajectory"], default=None,
                   help="how the sequential baseline ranks its grasps: t0 (default: S_G with reachability at "
                        "t = 0 only) or trajectory (the joint planner's ranking: reach along the demonstration)")
    p.add_argument("--sequential-target", choices=["all", "reference"], default=None,
                   help="what the sequential baseline's second stage follows: all (default: the mean distance "
                        "to every demonstration) or reference (the one demonstration of its initial guess)")
    p.add_argument("--quick", action="store_true",
                   help="a few-minute version: small models, T = 16, 1 seed, 1 start, 3 tasks, solvers on one, "
                        "6 inits")
    p.add_argument("--no-resume", action="store_true", help="rerun finished runs found under --out")
    p.add_argument("--cache", default=None, help="model cache directory (default $JFTO_CACHE, else ~/.cache/jfto_drake)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=run)


def run(args) -> int:
    from jfto_drake.cli._common import limit_threads

    limit_threads(1)  # one torch and one BLAS thread (see cmd_plan): 684 s vs 54 s uncapped
    return _run(args)


def _git_status_short() -> str:
    import subprocess
    from pathlib import Path

    try:
        r = subprocess.run(["git", "status", "--short"], cwd=Path(__file__).resolve().parents[2],
                           capture_output=True, text=True, timeout=10)
        return r.stdout.strip() or "(clean)"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _run(args) -> int:
    import json
    import sys
    import time
    from pathlib import Path

    from jfto_drake.cli._common import StageBars
    from jfto_drake.bench import harness as B
    from jfto_drake.planning.report import _clean, git_commit, machine_info, versions

    given = {"tasks": args.tasks, "solver_tasks": args.solver_tasks, "methods": args.methods,
             "solvers": args.solvers, "seeds": args.seeds, "n_starts": args.starts, "n_waypoints": args.waypoints,
             "multimodal_inits": args.inits, "multimodal_task": args.multimodal_task,
             "multimodal_w_range": None if args.inits_w_range is None else tuple(args.inits_w_range),
             "multimodal_noise_rad": args.inits_noise, "cache_dir": args.cache,
             "parameterization": args.parameterization, "control_points": args.control_points,
             "workers": args.workers, "resume": False if args.no_resume else None,
             "sequential_grasp": args.sequential_grasp, "sequential_target": args.sequential_target,
             "solver_grasp_geometry": args.solver_grasp_geometry, "solver_starts": args.solver_starts,
             "solver_cap_s": args.solver_cap_s}
    if args.quick:
        cfg = B.BenchCfg.quick_cfg(**given)
    else:
        cfg = B.BenchCfg(**{k: v for k, v in given.items() if v is not None})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = StageBars()

    contexts: dict = {}
    machine = machine_info()
    doc = {"machine": machine, "versions": versions(), "git_commit": git_commit(),
           "git_status_short": _git_status_short(), "command": "jfto " + " ".join(sys.argv[1:]),
           "config": _clean(vars(cfg)), "part_wall_s": {}, "runs": []}
    t1 = s = mm = None
    if "table1" in args.parts:
        t0 = time.perf_counter()
        runs = B.run_table1(cfg, out, progress, contexts)
        doc["part_wall_s"]["table1"] = time.perf_counter() - t0
        doc["runs"] += runs
        t1 = B.table1_summary(runs, cfg.tasks)
        doc["table1"] = t1
    if "solvers" in args.parts:
        t0 = time.perf_counter()
        problems = B.run_solver_comparison(cfg, out, progress, contexts)
        doc["part_wall_s"]["solvers"] = time.perf_counter() - t0
        doc["solver_problems"] = problems
        s = B.solver_summary(problems)
        doc["solvers"] = s
        from jfto_drake.viz.planning_figures import performance_profile_figure

        try:
            performance_profile_figure(s, out / "solver_profile.png")
        except Exception as exc:  # the tables stand without the picture; say so
            doc["solvers"]["figure_error"] = f"{type(exc).__name__}: {exc}"
    if "multimodal" in args.parts:
        t0 = time.perf_counter()
        try:
            mm = B.run_multimodality(cfg, out, progress=progress, contexts=contexts)
        except Exception as exc:  # e.g. the task's models cannot be loaded: the other parts stand
            doc["multimodal"] = {"error": f"{type(exc).__name__}: {exc}"}
        doc["part_wall_s"]["multimodal"] = time.perf_counter() - t0
        if mm is not None:
            doc["multimodal"] = {k: v for k, v in mm.items() if k not in ("scene_points_W",)}
            (out / "multimodal.json").write_text(json.dumps(_clean(mm)) + "\n", encoding="utf-8")
            from jfto_drake.viz.planning_figures import multimodality_figure

            try:
                multimodality_figure(mm, out / "multimodality.png")
            except Exception as exc:  # the numbers stand without the picture; say so
                doc["multimodal"]["figure_error"] = f"{type(exc).__name__}: {exc}"
    gen = None
    if "generalisation" in args.parts:
        from jfto_drake.bench import generalisation as GS

        t0 = time.perf_counter()
        gen = GS.run_generalisation(cfg, out, args.generalisation_tasks, progress, contexts)
        doc["part_wall_s"]["generalisation"] = time.perf_counter() - t0
        doc["generalisation"] = {"rows": gen, "summary": GS.generalisation_summary(gen)}
    if "first_plan" in args.parts:
        t0 = time.perf_counter()
        fp = B.run_first_plan_part(list(args.tasks or ["cup", "hammer"]), out / "first_plan",
                                   args.first_plan_baseline, quick=args.quick)
        doc["part_wall_s"]["first_plan"] = time.perf_counter() - t0
        doc["first_plan"] = fp.get("summary")
    progress.close()
    doc["machine"]["loadavg_end"] = machine_info()["loadavg"]
    (out / "bench.json").write_text(json.dumps(_clean(doc), indent=1) + "\n", encoding="utf-8")
    header = {"command": doc["command"], "git commit": doc["git_commit"],
              "git status --short": doc["git_status_short"].replace("\n", "; "),
              "load average (start / end)": f"{machine.get('loadavg')} / {doc['machine']['loadavg_end']}",
              "wall time per part (s)": {k: round(v, 1) for k, v in doc["part_wall_s"].items()},
              "resumed runs": sum(bool(r.get("resumed")) for r in doc["runs"]),
              "sequential baseline's grasp ranking": cfg.sequential_grasp,
              "sequential baseline's second stage follows": cfg.sequential_target,
              "solver comparison's smooth grasp tests": cfg.solver_grasp_geometry,
              "solver comparison's starts per problem / cap per solver (s)": f"{cfg.solver_starts} / {cfg.solver_cap_s:g}",
              "resumed solver problems": sum(bool(p.get("resumed")) for p in doc.get("solver_problems", []))}
    md = B.tables_markdown(t1, s, mm, machine, header)
    if isinstance(doc.get("multimodal"), dict) and doc["multimodal"].get("error") and mm is None:
        md += f"\n## Multimodality\n\nnot run: {doc['multimodal']['error']}\n"
    if gen is not None:
        md += "\n\n" + GS.generalisation_markdown(gen) + "\n"
    (out / "tables.md").write_text(md + "\n", encoding="utf-8")
    print(md)
    print(f"wrote {out}/bench.json, {out}/tables.md")
    return 0
