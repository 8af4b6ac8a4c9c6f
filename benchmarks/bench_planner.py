"""Speed and memory of the planner (issue 7 targets), rerunnable on a quiet machine.

Measures, with the learned models already trained (cached; the first run trains them):

1. one SNOPT solve at T = 32 from a fixed initial guess: median over ``--repeats``;
2. a full ``jfto plan`` (multi-start, verification, report) as a subprocess: median
   wall time over ``--repeats`` and its peak resident memory (ru_maxrss of the child);
3. SNOPT vs the paper's Adam on the same start: time for each to come within 1% of
   Adam's final objective, and the ratio.

    .venv/bin/python benchmarks/bench_planner.py [--task cup] [--repeats 5] [--quick]
    .venv/bin/python benchmarks/bench_planner.py --summarize out/plans/*   # per-task table

Prints the numbers and writes ``benchmarks/results/bench_planner.json`` with machine
info (platform, CPU count, load average before/after), versions and the git commit.
Timings taken on a shared machine are only indicative: compare the load average.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="cup")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="small models (fast training)")
    ap.add_argument("--cache", default=None, help="model cache directory")
    ap.add_argument("--collision-spheres", choices=("coarse", "fine"), default="coarse",
                    help="robot spheres of the optimizer's collision cost (ProblemCfg.collision_spheres)")
    ap.add_argument("--skip-plan", action="store_true", help="skip the subprocess `jfto plan` timing")
    ap.add_argument("--log-prob-floor", type=float, default=None,
                    help="ObjectiveCfg.log_prob_floor for the SNOPT/Adam solves (default: the config's)")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_planner.json"))
    ap.add_argument("--summarize", nargs="+", metavar="DIR", default=None,
                    help="only print the per-task table of the report.json under each DIR "
                         "(e.g. the out dirs of `jfto plan --task T --quick` on every task) and exit")
    args = ap.parse_args()
    if args.summarize:
        print(summarize(args.summarize))
        return 0

    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    with threadpool_limits(1):  # one BLAS thread too: 684 s vs 54 s uncapped on 2 cores
        return _main(args)


def _main(args) -> int:
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.planning.adam import AdamCfg
    from dataclasses import replace

    from jfto_drake.planning.models import ModelCfg, load_context
    from jfto_drake.planning.objective import ObjectiveCfg
    from jfto_drake.planning.planner import PlannerCfg, solve_adam_batch, solve_start
    from jfto_drake.planning.problem import ProblemCfg
    from jfto_drake.planning.report import git_commit, machine_info, versions

    out: dict = {"machine": machine_info(), "versions": versions(), "git_commit": git_commit(REPO),
                 "task": args.task, "quick_models": args.quick}
    mcfg = ModelCfg.quick() if args.quick else ModelCfg()
    t0 = time.perf_counter()
    ocfg = ObjectiveCfg() if args.log_prob_floor is None else replace(ObjectiveCfg(), log_prob_floor=args.log_prob_floor)
    out["collision_spheres"] = args.collision_spheres
    out["objective_cfg"] = {"log_prob_floor": ocfg.log_prob_floor, "grasp_contact_weight": ocfg.grasp_contact_weight}
    ctx, info = load_context(resolve_task(args.task), mcfg, ProblemCfg(n_waypoints=33, objective=ocfg,
                                                                   collision_spheres=args.collision_spheres), args.cache)
    out["load_models_s"] = time.perf_counter() - t0
    out["models_trained_now"] = info["trained"]
    print(f"models: {'trained' if info['trained'] else 'loaded'} in {out['load_models_s']:.1f} s ({info['cache_dir']})")

    # 1. one SNOPT solve at T = 32 from the best initial guess
    cfg = PlannerCfg(n_starts=1)
    start = _first_start(ctx, cfg)
    solve_start(ctx, cfg, start, 0)  # warm-up (torch kernels, caches), not timed
    times, evals, objs = [], [], []
    for _ in range(args.repeats):
        c = solve_start(ctx, cfg, start, 0)
        times.append(c.solve_s)
        evals.append(c.evaluations)
        objs.append(c.objective)
    out["snopt_T32"] = {"median_s": statistics.median(times), "times_s": times, "evaluations": evals,
                        "objective": objs, "status": c.solver_status,
                        "per_evaluation_ms": 1e3 * statistics.median(times) / max(1, statistics.median(evals)),
                        "terms": ctx.objective("joint", ref_demo=start.demo).evaluate_numpy(c.q)}
    out["per_evaluation_parts_ms"] = _per_term_ms(ctx, start)
    out["per_evaluation_parts_ms"]["loadavg"] = list(os.getloadavg())
    print("per evaluation (ms):", {k: (round(v, 2) if isinstance(v, float) else v)
                                   for k, v in out["per_evaluation_parts_ms"].items()})
    print(f"SNOPT T=32: median {out['snopt_T32']['median_s']:.3f} s over {args.repeats} "
          f"({statistics.median(evals):.0f} evaluations, {out['snopt_T32']['per_evaluation_ms']:.1f} ms each)")

    # 3. SNOPT vs Adam on the same start
    acfg = PlannerCfg(n_starts=1, solver="adam", adam=AdamCfg(iterations=600))
    a = solve_adam_batch(ctx, acfg, [start])[0]
    target = a.objective
    t_adam = _time_to(a.history, target)
    t_snopt = _time_to(c.history, target)
    out["snopt_vs_adam"] = {"adam_final_objective": target, "adam_solve_s": a.solve_s,
                            "adam_t_within_1pct_s": t_adam, "snopt_objective": c.objective,
                            "snopt_t_to_adam_within_1pct_s": t_snopt,
                            "speedup": (t_adam / t_snopt) if (t_adam and t_snopt) else None}
    print(f"Adam: final {target:.4f} in {a.solve_s:.2f} s (within 1% at {t_adam}); SNOPT final {c.objective:.4f}, "
          f"reaches Adam's within 1% at {t_snopt} s -> speedup {out['snopt_vs_adam']['speedup']}")

    # 2. full `jfto plan` in a subprocess (models cached by now)
    if not args.skip_plan:
        walls, rss, succ, loads = [], [], [], []
        for i in range(args.repeats):
            with tempfile.TemporaryDirectory() as d:
                cmd = [str(REPO / ".venv" / "bin" / "jfto"), "plan", "--task", args.task, "--out", d, "--seed", str(i)]
                if args.quick:
                    cmd.append("--quick")
                if args.cache:
                    cmd += ["--cache", args.cache]
                t = time.perf_counter()
                p = subprocess.run(cmd, capture_output=True, text=True)
                walls.append(time.perf_counter() - t)
                rss.append(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0)  # MiB, max so far
                rep = json.loads((Path(d) / "report.json").read_text()) if p.returncode == 0 else {}
                if p.returncode != 0:
                    print(p.stderr[-2000:], file=sys.stderr)
            succ.append(rep.get("success"))
            loads.append(os.getloadavg()[0])
            print(f"  jfto plan run {i}: {walls[-1]:.2f} s, success {rep.get('success')}, load {loads[-1]:.1f}")
        out["jfto_plan"] = {"median_s": statistics.median(walls), "times_s": walls, "success": succ,
                            "loadavg_1min": loads, "peak_rss_mib": max(rss) if rss else None}
        print(f"jfto plan: median {out['jfto_plan']['median_s']:.2f} s, peak RSS {out['jfto_plan']['peak_rss_mib']:.0f} MiB")
    out["machine"]["loadavg_end"] = list(os.getloadavg())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


def _first_start(ctx, cfg):
    """The best initial guess of the planner's own start generation (seed 0)."""
    from dataclasses import replace

    from jfto_drake.planning.planner import initial_guesses

    return initial_guesses(ctx, replace(cfg, n_starts=1))[0]


def _per_term_ms(ctx, start, repeats: int = 20) -> dict:
    """Milliseconds per value-and-gradient evaluation: the whole cost, and its parts alone."""
    import numpy as np
    import torch

    obj = ctx.objective("joint", ref_demo=start.demo)
    f = obj.flat_cost()
    x = np.asarray(start.q, float).reshape(-1)
    rng = np.random.default_rng(0)

    def timed(fn):
        fn()
        t = time.perf_counter()
        for _ in range(repeats):
            fn()
        return 1e3 * (time.perf_counter() - t) / repeats

    out = {"cost_total": timed(lambda: f(x + 1e-9 * rng.standard_normal(len(x))))}
    T1 = len(start.q)

    def part(fn):
        def run():
            q = torch.tensor(x.reshape(1, T1, 6), requires_grad=True)
            with torch.enable_grad():
                torch.autograd.grad(fn(q).sum(), q, allow_unused=True)
        return timed(run)

    def fk_obj(q):
        with obj.fk.shared() if hasattr(obj.fk, "shared") else _null():
            return obj.grasp_and_object(q)

    out["fk_grasp_and_object"] = part(lambda q: fk_obj(q)[2].sum())
    out["fk_plus_density"] = part(lambda q: ctx.density.log_prob_torch(fk_obj(q)[2].reshape(-1, 4, 4), obj.phase))
    out["fk_q0_plus_grasp_score"] = part(lambda q: obj.grasp_score(fk_obj(q[:, :1])[1]))
    out["fk_q0_plus_collision"] = part(lambda q: obj.collision_term(q, fk_obj(q[:, :1])[1]))
    return out


class _null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def summarize(dirs) -> str:
    """Markdown table of ``report.json`` in each of ``dirs``: success, the first failure,
    the paper's metrics, grasp-to-object distance, solve time and solver status."""
    rows = ["| task | success | failing reason | avg_dist_diff_m | avg_rot_diff_rad | avg_log_density | "
            "grasp_to_object_m | best solve s | all solves s | starts solved | status |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in dirs:
        f = Path(d) / "report.json"
        if not f.is_file():
            rows.append(f"| {Path(d).name} | no report | | | | | | | | | |")
            continue
        r = json.loads(f.read_text())
        m, t = r["metrics"], r["timing"]
        fail = (r["verification"]["failures"] or [""])[0].replace("|", "/")[:90]
        fmt = lambda v, k=4: "nan" if v is None else f"{v:.{k}f}"  # noqa: E731
        rows.append(f"| {r['task']} | {r['success']} | {fail} | {fmt(m.get('avg_dist_diff_m'))} | "
                    f"{fmt(m.get('avg_rot_diff_rad'))} | {fmt(m.get('avg_log_density'), 2)} | "
                    f"{fmt(m.get('grasp_to_object_m'))} | {fmt(t.get('best_solve_s'), 1)} | {fmt(t.get('solve_s'), 1)} | "
                    f"{len(r.get('candidates', []))} | {r['solver_status']} |")
    return "\n".join(rows)


def _time_to(history, target, rel=0.01):
    tol = rel * max(abs(target), 1e-12)
    for t, v in history:
        if v <= target + tol:
            return float(t)
    return None


if __name__ == "__main__":
    sys.exit(main())
