"""End-to-end cost and value of planner settings: ``jfto plan`` per task and seed, one variant at a time.

For each (task, seed) the variants run back to back in a rotating order (so a slow hour of the
machine falls on all of them alike). Each run is one whole planning job as ``jfto plan`` does it
(``run_plan_job``: models from the cache, starts, solves, verification, report), timed from the
job's start to ``report.json``; the models are loaded once per task and process, and that load is
recorded separately (the same for every variant); one untimed job per task runs first. With ``--simulate`` each plan is also run in
the Drake simulation (``jfto simulate``'s function) for the "held" verdict.

    .venv/bin/python benchmarks/bench_solve_path.py --out /tmp/ablation \\
        --variant base: --variant no_lazy:lazy_constraints=False --simulate

A variant is ``NAME:FIELD=VALUE,...`` with PlannerCfg fields (``snopt.FIELD`` for SnoptCfg's);
values are Python literals. Writes ``OUT/runs.jsonl`` (one line per run) and ``OUT/summary.json``
(per variant: median plan time, verified and held counts, median Table I metrics) with the
machine, versions and commit.
"""
from __future__ import annotations

import argparse
import ast
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

TASKS = ("cup", "hammer", "saw", "figure8", "drill", "solder", "metertape", "metertape_multimodal")


def parse_variant(text: str) -> tuple[str, dict]:
    name, _, body = text.partition(":")
    fields = {}
    for item in filter(None, body.split(",")):
        key, _, value = item.partition("=")
        fields[key.strip()] = ast.literal_eval(value.strip())
    return name, fields


def apply_fields(pcfg, fields: dict):
    """``pcfg`` with ``fields`` set; ``a.b`` sets field ``b`` of the nested config ``a``."""
    top = {k: v for k, v in fields.items() if "." not in k}
    nested: dict = {}
    for k, v in fields.items():
        if "." in k:
            outer, inner = k.split(".", 1)
            nested.setdefault(outer, {})[inner] = v
    for outer, inner in nested.items():
        top[outer] = replace(getattr(pcfg, outer), **inner)
    return replace(pcfg, **top)


def machine() -> dict:
    import numpy
    import torch

    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    except OSError:
        commit = None
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")),
               platform.processor()) if Path("/proc/cpuinfo").exists() else platform.processor()
    import pydrake
    import jfto_drake

    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "torch": torch.__version__,
            "numpy": numpy.__version__, "drake": getattr(pydrake, "__version__", "?"), "commit": commit,
            "code": str(Path(jfto_drake.__file__).parent), "load_avg": os.getloadavg()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--variant", action="append", default=[], help="NAME:FIELD=VALUE,... (repeatable)")
    ap.add_argument("--simulate", action="store_true", help="simulate every plan (the held verdict)")
    ap.add_argument("--cache", default=None)
    args = ap.parse_args()
    variants = [parse_variant(v) for v in (args.variant or ["base:"])]

    import torch

    torch.set_num_threads(1)
    from jfto_drake.planning.planner import PlannerCfg
    from jfto_drake.bench.harness import run_name
    from jfto_drake.planning.run import PlanJob, run_plan_job

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    info = machine()
    (out / "machine.json").write_text(json.dumps(info, indent=2) + "\n")
    runs_path = out / "runs.jsonl"
    done = set()
    if runs_path.exists():
        for line in runs_path.read_text().splitlines():
            r = json.loads(line)
            done.add((r["variant"], r["task"], r["seed"]))
    contexts: dict = {}
    for task in args.tasks:
        name_t = run_name(task)
        # one untimed job first: loading the models and the first solve's one-time costs (torch
        # kernels, Drake's first program) would otherwise fall on whichever variant runs first
        run_plan_job(PlanJob(task=task, out_dir=str(out / "plans" / "warmup" / name_t), seed=args.seeds[0],
                             cache_dir=args.cache, planner=PlannerCfg()), context_cache=contexts)
        for seed in args.seeds:
            k = (args.tasks.index(task) * len(args.seeds) + seed) % len(variants)
            for name, fields in variants[k:] + variants[:k]:
                if (name, task, seed) in done:
                    continue
                pdir = out / "plans" / name / f"{name_t}_s{seed}"
                job = PlanJob(task=task, out_dir=str(pdir), seed=seed, cache_dir=args.cache,
                              planner=apply_fields(PlannerCfg(), fields))
                t0 = time.perf_counter()
                rep = run_plan_job(job, context_cache=contexts)
                wall = time.perf_counter() - t0
                m = rep.get("metrics", {})
                row = {"variant": name, "task": task, "seed": seed, "wall_s": wall,
                       "load_models_s": rep["timing"].get("load_models_s"),
                       "plan_s": wall - (rep["timing"].get("load_models_s") or 0.0),
                       "success": bool(rep.get("success")), "passes": len(rep["timing"].get("passes", [])),
                       "objective": rep.get("objective"),
                       **{key: m.get(key) for key in ("avg_dist_diff_m", "avg_rot_diff_rad", "avg_log_density",
                                                      "min_clearance_m", "grasp_human_distance")}}
                if args.simulate:
                    from jfto_drake.sim.job import simulate_dir

                    ts = time.perf_counter()
                    try:
                        sim, _, _ = simulate_dir(pdir)
                        row["held"] = bool(sim.get("held"))
                    except Exception as exc:  # a plan the simulation cannot run is not held; say why
                        row["held"], row["sim_error"] = False, f"{type(exc).__name__}: {exc}"
                    row["sim_s"] = time.perf_counter() - ts
                print(json.dumps(row), flush=True)
                with runs_path.open("a") as f:
                    f.write(json.dumps(row) + "\n")
    rows = [json.loads(line) for line in runs_path.read_text().splitlines()]
    summary = {"machine": info, "variants": {}}
    for name, fields in variants:
        rs = [r for r in rows if r["variant"] == name]
        if not rs:
            continue

        def med(key, only_ok=False):
            xs = [r[key] for r in rs if r.get(key) is not None and (r["success"] or not only_ok)]
            return statistics.median(xs) if xs else None

        summary["variants"][name] = {
            "fields": {k: repr(v) for k, v in fields.items()}, "runs": len(rs),
            "median_plan_s": med("plan_s"), "verified": sum(r["success"] for r in rs),
            "held": sum(bool(r.get("held")) for r in rs) if args.simulate else None,
            "median_avg_dist_diff_m": med("avg_dist_diff_m", True),
            "median_avg_rot_diff_rad": med("avg_rot_diff_rad", True),
            "median_avg_log_density": med("avg_log_density", True)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary["variants"], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
