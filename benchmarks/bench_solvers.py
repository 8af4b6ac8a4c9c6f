"""The solver comparison: SNOPT, IPOPT, NLopt and the paper's Adam judged by the same thing.

Every solver starts from the same initial guesses of each (task, seed) problem and is measured
by the unpenalised JFTO objective of the points it produced that the planner's verification of
the final problem accepts (``jfto_drake/bench/solver_comparison.py`` says what is recorded and
what counts). Three views: the time to the first verified plan, the best verified objective
within 0.1, 0.3, 1 and 3 s, and the performance profile (tau 1..16), as tables and a figure.

    .venv/bin/python benchmarks/bench_solvers.py [--tasks cup hammer drill saw] [--seeds 3]
        [--starts 4] [--cap-s 6] [--cache DIR] [--out benchmarks/results/solvers]

The same part of ``jfto bench`` is ``jfto bench --parts solvers --solver-tasks ...``. Writes
``OUT/solvers.json`` (machine with the load average before and after, versions, git commit and
status, command, settings, one record per problem, the summary), ``OUT/solvers.md`` (the
tables) and ``OUT/solver_profile.png``; problems already under ``OUT/runs/solvers`` with the same
description are reused (``--no-resume`` reruns them). Timings on a shared machine are only
indicative: compare the load average.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=["cup", "hammer", "drill", "saw"])
    ap.add_argument("--solvers", nargs="+", default=["snopt", "ipopt", "nlopt", "adam"],
                    choices=["snopt", "ipopt", "nlopt", "adam"])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--starts", type=int, default=4, help="starts per problem, of one demonstration (Adam's batch)")
    ap.add_argument("--cap-s", type=float, default=6.0, help="each solver's wall-time cap over its starts (s)")
    ap.add_argument("--waypoints", type=int, default=33)
    ap.add_argument("--quick", action="store_true", help="small models (ModelCfg.quick)")
    ap.add_argument("--cache", default=None, help="model cache directory (default $JFTO_CACHE, else ~/.cache/jfto_drake)")
    ap.add_argument("--no-resume", action="store_true")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "solvers"))
    args = ap.parse_args()

    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    with threadpool_limits(1):  # one torch and one BLAS thread, as `jfto bench`
        return _main(args)


def _main(args) -> int:
    from jfto_drake.bench import harness as B
    from jfto_drake.bench.solver_comparison import comparison_markdown
    from jfto_drake.planning.report import _clean
    from jfto_drake.provenance import git_commit, machine_info, versions
    from jfto_drake.viz.planning_figures import performance_profile_figure

    cfg = B.BenchCfg(tasks=tuple(args.tasks), solver_tasks=tuple(args.tasks), solvers=tuple(args.solvers),
                     seeds=args.seeds, solver_starts=args.starts, solver_cap_s=args.cap_s, n_waypoints=args.waypoints,
                     quick=args.quick, cache_dir=args.cache, resume=not args.no_resume)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"machine": machine_info(), "versions": versions(), "git_commit": git_commit(REPO),
           "git_status_short": _git_status(), "command": " ".join([Path(sys.executable).name] + sys.argv),
           "config": _clean(vars(cfg))}
    t0 = time.perf_counter()
    problems = B.run_solver_comparison(cfg, out, progress=_progress)
    doc["wall_s"] = time.perf_counter() - t0
    doc["machine"]["loadavg_end"] = machine_info()["loadavg"]
    summary = B.solver_summary(problems)
    doc["problems"], doc["summary"] = problems, summary
    (out / "solvers.json").write_text(json.dumps(_clean(doc), indent=1) + "\n", encoding="utf-8")
    performance_profile_figure(summary, out / "solver_profile.png")
    md = "\n".join([f"# Solver comparison ({', '.join(args.tasks)}; {args.seeds} seeds; {args.starts} starts; "
                    f"cap {args.cap_s:g} s per solver)", "",
                    f"- machine: {doc['machine']}", f"- git commit: {doc['git_commit']} ({doc['git_status_short']})",
                    f"- command: {doc['command']}", f"- wall time: {doc['wall_s']:.0f} s", "",
                    comparison_markdown(summary), ""])
    (out / "solvers.md").write_text(md, encoding="utf-8")
    print(md)
    print(f"wrote {out}/solvers.json, solvers.md, solver_profile.png")
    return 0


def _git_status() -> str:
    import subprocess

    try:
        r = subprocess.run(["git", "status", "--short"], cwd=REPO, capture_output=True, text=True, timeout=10)
        return r.stdout.strip().replace("\n", "; ") or "clean"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _progress(done: int, total: int, info: dict) -> None:
    print(f"  {done}/{total} {info.get('task', '')}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
