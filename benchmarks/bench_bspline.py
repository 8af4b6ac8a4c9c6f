"""Waypoints vs the B-spline parameterisation, rerunnable on a quiet machine.

For each task: the planner's best initial guess (seed 0), then one SNOPT solve per
parameterisation from that same start through ``plan(..., starts=[start])`` (so the
verification and metrics are the planner's own): solve time, cost evaluations, final
objective (-score at the waypoints, comparable across parameterisations), verified
success, the paper's metrics.

    .venv/bin/python benchmarks/bench_bspline.py [--tasks cup metertape drill] [--control-points 8 12]
                                                 [--waypoints 33] [--quick] [--repeats 1]

Prints a table and writes ``benchmarks/results/bench_bspline.json`` (machine, load
average before/after, versions, git commit). Timings on a shared machine are only
indicative: compare the load average.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=["cup", "metertape", "drill"])
    ap.add_argument("--control-points", nargs="+", type=int, default=[8, 12])
    ap.add_argument("--waypoints", type=int, default=33)
    ap.add_argument("--repeats", type=int, default=1, help="solves per configuration (median time)")
    ap.add_argument("--quick", action="store_true", help="small models (fast training)")
    ap.add_argument("--cache", default=None, help="model cache directory")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_bspline.json"))
    args = ap.parse_args()

    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    with threadpool_limits(1):
        return _main(args)


def _main(args) -> int:
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.planning.bspline import BsplineCfg
    from jfto_drake.task_models import ModelCfg, load_context
    from jfto_drake.planning.planner import PlannerCfg, plan
    from jfto_drake.planning.problem import ProblemCfg
    from jfto_drake.planning.report import _clean, git_commit, machine_info, versions

    sys.path.insert(0, str(REPO / "benchmarks"))
    from bench_planner import _first_start

    out = {"machine": machine_info(), "versions": versions(), "git_commit": git_commit(REPO),
           "quick_models": args.quick, "waypoints": args.waypoints, "rows": []}
    mcfg = ModelCfg.quick() if args.quick else ModelCfg()
    configs = [("waypoints", None)] + [("bspline", n) for n in args.control_points]
    for task in args.tasks:
        try:
            ctx, _ = load_context(resolve_task(task), mcfg, ProblemCfg(n_waypoints=args.waypoints), args.cache)
            start = _first_start(ctx, PlannerCfg(n_starts=1))
        except Exception as exc:  # one broken task is recorded, not fatal
            out["rows"].append({"task": task, "error": f"{type(exc).__name__}: {exc}"})
            print(f"{task}: {type(exc).__name__}: {exc}")
            continue
        for param, n in configs:
            cfg = PlannerCfg(n_starts=1, parameterization=param, bspline=BsplineCfg(n or 10))
            times, res = [], None
            try:
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    res = plan(ctx, cfg, starts=[start])
                    times.append(res.best.solve_s)
                    wall = time.perf_counter() - t0
            except Exception as exc:
                out["rows"].append({"task": task, "parameterization": param, "control_points": n,
                                    "error": f"{type(exc).__name__}: {exc}"})
                print(f"{task} {param} {n}: {type(exc).__name__}: {exc}")
                continue
            m = res.metrics
            row = {"task": task, "parameterization": param, "control_points": n,
                   "n_variables": 6 * (n if n else args.waypoints), "solve_s": statistics.median(times),
                   "solve_times_s": times, "plan_wall_s": wall, "evaluations": res.best.evaluations,
                   "objective": res.best.objective, "solver_status": res.best.solver_status,
                   "verified": bool(res.success), "failures": res.best.verification.failures,
                   "avg_dist_diff_m": m["avg_dist_diff_m"], "avg_rot_diff_rad": m["avg_rot_diff_rad"],
                   "avg_log_density": m["avg_log_density"], "loadavg": list(os.getloadavg())}
            out["rows"].append(row)
            print(f"{task:10s} {param:9s} N={str(n or '-'):3s} solve {row['solve_s']:7.2f} s  "
                  f"evals {row['evaluations']:4d}  objective {row['objective']:9.4f}  verified {row['verified']}  "
                  f"dist {row['avg_dist_diff_m']:.4f} m  rot {row['avg_rot_diff_rad']:.4f} rad  "
                  f"logp {row['avg_log_density']:.2f}  ({row['solver_status']})  load {row['loadavg'][0]:.1f}",
                  flush=True)
    out["machine"]["loadavg_end"] = list(os.getloadavg())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(_clean(out), indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
