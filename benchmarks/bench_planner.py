"""Speed and memory of the planner against its targets, rerunnable on a quiet machine.

Measures, with the learned models already trained (cached; the first run trains them):

1. one SNOPT solve at T = 32 from a fixed initial guess: median over ``--repeats``;
2. a full ``jfto plan`` (multi-start, verification, report) as a subprocess: median
   wall time over ``--repeats`` and its peak resident memory (ru_maxrss of the child);
The solver comparison (every solver judged by the verified, unpenalised objective of its
iterates) is ``benchmarks/bench_solvers.py`` and ``jfto bench --parts solvers``.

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
    ap.add_argument("--grasp-geometry", nargs="*", default=[], metavar="FIELD=VALUE",
                    help="GraspGeometryCfg fields for the in-process solves, e.g. flush=false")
    ap.add_argument("--solve-grasp-geometry", choices=("never", "always"), default="never",
                    help="the smooth grasp tests in the in-process solves and Adam: never (default: what the "
                         "plan's first pass solves, PlannerCfg.grasp_geometry='retry') or always")
    ap.add_argument("--torch-q0", action="store_true",
                    help="the q_0 constraints and the Drake cost through torch autograd instead of numpy "
                         "(ProblemCfg.gradients='torch'), for an A/B in-process")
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
    from dataclasses import replace

    from jfto_drake.task_models import ModelCfg, load_context
    from jfto_drake.planning.objective import ObjectiveCfg
    from jfto_drake.planning.planner import PlannerCfg, solve_start
    from jfto_drake.planning.problem import ProblemCfg
    from jfto_drake.planning.report import git_commit, machine_info, versions

    out: dict = {"machine": machine_info(), "versions": versions(), "git_commit": git_commit(REPO),
                 "task": args.task, "quick_models": args.quick,
                 "git_status_short": _git_status(), "solve_grasp_geometry": args.solve_grasp_geometry,
                 "torch_q0": args.torch_q0}
    mcfg = ModelCfg.quick() if args.quick else ModelCfg()
    t0 = time.perf_counter()
    ocfg = ObjectiveCfg() if args.log_prob_floor is None else replace(ObjectiveCfg(), log_prob_floor=args.log_prob_floor)
    out["collision_spheres"] = args.collision_spheres
    out["objective_cfg"] = {"log_prob_floor": ocfg.log_prob_floor, "grasp_contact_weight": ocfg.grasp_contact_weight}
    gcfg = _grasp_geometry_cfg(args.grasp_geometry)
    out["grasp_geometry_overrides"] = list(args.grasp_geometry)
    ctx, info = load_context(resolve_task(args.task), mcfg, ProblemCfg(n_waypoints=33, objective=ocfg,
                                                                   collision_spheres=args.collision_spheres,
                                                                   grasp_geometry=gcfg,
                                                                   gradients="torch" if args.torch_q0 else "numpy"),
                                args.cache)
    out["load_models_s"] = time.perf_counter() - t0
    out["models_trained_now"] = info["trained"]
    print(f"models: {'trained' if info['trained'] else 'loaded'} in {out['load_models_s']:.1f} s ({info['cache_dir']})")

    # 1. one SNOPT solve at T = 32 from the best initial guess
    cfg = PlannerCfg(n_starts=1, grasp_geometry=args.solve_grasp_geometry)
    start = _first_start(ctx, cfg)
    solve_start(ctx, cfg, start, 0)  # warm-up (torch kernels, caches), not timed
    times, cpus, evals, objs = [], [], [], []
    for _ in range(args.repeats):
        tc = time.process_time()
        c = solve_start(ctx, cfg, start, 0)
        cpus.append(time.process_time() - tc)
        times.append(c.solve_s)
        evals.append(c.evaluations)
        objs.append(c.objective)
    out["snopt_T32"] = {"median_s": statistics.median(times), "times_s": times, "evaluations": evals,
                        "median_cpu_s": statistics.median(cpus), "cpu_s": cpus,
                        "objective": objs, "status": c.solver_status,
                        "per_evaluation_ms": 1e3 * statistics.median(times) / max(1, statistics.median(evals)),
                        "per_evaluation_cpu_ms": 1e3 * statistics.median(cpus) / max(1, statistics.median(evals)),
                        "terms": ctx.objective("joint", ref_demo=start.demo).evaluate_numpy(c.q)}
    out["snopt_T32"]["breakdown_cpu_ms"] = _solve_breakdown(ctx, cfg, start)
    print("SNOPT per evaluation, CPU ms:", {k: round(v, 2) for k, v in out["snopt_T32"]["breakdown_cpu_ms"].items()})
    out["per_evaluation_parts_ms"] = _per_term_ms(ctx, start)
    out["per_evaluation_parts_ms"]["loadavg"] = list(os.getloadavg())
    out["per_evaluation_parts_ms"]["clock"] = "process_time"
    print("per evaluation (ms):", {k: (round(v, 2) if isinstance(v, float) else v)
                                   for k, v in out["per_evaluation_parts_ms"].items()})
    print(f"SNOPT T=32: median {out['snopt_T32']['median_s']:.3f} s wall, {out['snopt_T32']['median_cpu_s']:.3f} s "
          f"CPU over {args.repeats} ({statistics.median(evals):.0f} evaluations, "
          f"{out['snopt_T32']['per_evaluation_ms']:.1f} ms wall, {out['snopt_T32']['per_evaluation_cpu_ms']:.1f} ms CPU each)")

    # 2. full `jfto plan` in a subprocess (models cached by now)
    if not args.skip_plan:
        walls, cpus, rss, succ, loads, timings = [], [], [], [], [], []
        for i in range(args.repeats):
            with tempfile.TemporaryDirectory() as d:
                cmd = [str(REPO / ".venv" / "bin" / "jfto"), "plan", "--task", args.task, "--out", d, "--seed", str(i)]
                if args.quick:
                    cmd.append("--quick")
                if args.cache:
                    cmd += ["--cache", args.cache]
                t = time.perf_counter()
                ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                p = subprocess.run(cmd, capture_output=True, text=True)
                walls.append(time.perf_counter() - t)
                ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpus.append(ru1.ru_utime + ru1.ru_stime - ru0.ru_utime - ru0.ru_stime)
                rss.append(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0)  # MiB, max so far
                rep = json.loads((Path(d) / "report.json").read_text()) if p.returncode == 0 else {}
                if p.returncode != 0:
                    print(p.stderr[-2000:], file=sys.stderr)
            succ.append(rep.get("success"))
            timings.append(rep.get("timing"))
            loads.append(os.getloadavg()[0])
            print(f"  jfto plan run {i}: {walls[-1]:.2f} s wall, {cpus[-1]:.2f} s CPU, success {rep.get('success')}, "
                  f"load {loads[-1]:.1f}, report timing {rep.get('timing')}")
        out["jfto_plan"] = {"median_s": statistics.median(walls), "times_s": walls, "success": succ,
                            "median_cpu_s": statistics.median(cpus), "cpu_s": cpus, "report_timing": timings,
                            "loadavg_1min": loads, "peak_rss_mib": max(rss) if rss else None}
        print(f"jfto plan: median {out['jfto_plan']['median_s']:.2f} s wall ({out['jfto_plan']['median_cpu_s']:.2f} s "
              f"CPU), peak RSS {out['jfto_plan']['peak_rss_mib']:.0f} MiB")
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


def _grasp_geometry_cfg(items: list[str]):
    """``GraspGeometryCfg`` with ``FIELD=VALUE`` overrides (bool, int, float or str by the field's default)."""
    from dataclasses import fields, replace

    from jfto_drake.grasp.grasp_geometry import GraspGeometryCfg

    base = GraspGeometryCfg()
    kinds = {f.name: type(getattr(base, f.name)) for f in fields(base)}
    kw = {}
    for it in items:
        k, sep, v = it.partition("=")
        if not sep or k not in kinds:
            raise SystemExit(f"--grasp-geometry: expected FIELD=VALUE with FIELD one of {sorted(kinds)}, got {it!r}")
        t = kinds[k]
        kw[k] = (v.lower() in ("1", "true", "yes", "on")) if t is bool else (v if t in (str, type(None)) else t(v))
    return replace(base, **kw)


def _git_status() -> list[str]:
    try:
        r = subprocess.run(["git", "status", "--short"], cwd=REPO, capture_output=True, text=True, timeout=30)
        return r.stdout.splitlines()
    except Exception as exc:  # no git: say so
        return [f"unavailable: {exc}"]


def _solve_breakdown(ctx, cfg, start) -> dict:
    """CPU milliseconds (``time.process_time``, this process) per cost evaluation of one SNOPT
    solve, split by the program's Python costs and constraints (by name: their value and
    gradient/Jacobian, cache hits included) and the rest (``snopt_and_drake``: SNOPT itself,
    Drake's AutoDiffXd conversions and the Python call overhead)."""
    from collections import defaultdict

    from jfto_drake.planning import adapter as A
    from jfto_drake.planning import program as PR
    from jfto_drake.planning.planner import solve_start

    acc: dict = defaultdict(float)
    originals = (A.TorchCostAdapter.evaluate, PR.VectorConstraintAdapter.evaluate)

    def timed(orig):
        def evaluate(self, x):
            t = time.process_time()
            try:
                return orig(self, x)
            finally:
                acc[self.name] += time.process_time() - t
        return evaluate

    A.TorchCostAdapter.evaluate, PR.VectorConstraintAdapter.evaluate = (timed(f) for f in originals)
    try:
        t = time.process_time()
        c = solve_start(ctx, cfg, start, 0)
        total = time.process_time() - t
    finally:
        A.TorchCostAdapter.evaluate, PR.VectorConstraintAdapter.evaluate = originals
    n = max(1, c.evaluations)
    out = {k: 1e3 * v / n for k, v in acc.items()}
    out["snopt_and_drake"] = 1e3 * (total - sum(acc.values())) / n
    out["total"] = 1e3 * total / n
    out["evaluations"] = float(c.evaluations)
    return out


def _per_term_ms(ctx, start, repeats: int = 20) -> dict:
    """Milliseconds per value-and-gradient evaluation: the whole cost, and its parts alone."""
    import numpy as np
    import torch

    obj = ctx.objective("joint", ref_demo=start.demo)
    f = obj.flat_cost()
    x = np.asarray(start.q, float).reshape(-1)
    rng = np.random.default_rng(0)

    def timed(fn):  # CPU time of this process (the working measure on a shared machine)
        fn()
        t = time.process_time()
        for _ in range(repeats):
            fn()
        return 1e3 * (time.process_time() - t) / repeats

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


if __name__ == "__main__":
    sys.exit(main())
