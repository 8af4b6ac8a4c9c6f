"""The first ``jfto plan`` on a task never seen: wall time to ``report.json``, its stages, peak memory.

For each task and each code (this checkout and, with ``baselines``, other commits or source
folders run beside it in the same interpreter: ``benchmarks/run_at_commit.py``'s way), one
``jfto plan --task T --no-html`` runs as a subprocess on an empty model cache of its own
(``OUT/cache/<code>/<task>``), so everything a new user waits for is counted: imports, the
density and grasp trainings, the grasp candidates, the plan. The codes run in a rotating
order per task (a slow minute of the machine falls on each alike). Per run it records:

- ``wall_s``: from the process's start to its exit (``report.json`` is its last write);
- ``stages_s``: the report's ``timing.load_stages_s`` (density, grasp fit stages, candidates,
  validity, context; absent in codes that do not write it) and the plan's ``plan_s``
  (``total_s - load_models_s``);
- ``peak_rss_mb``: the largest sum of the resident memory of the process and all its
  children (psutil, sampled every 0.2 s), and ``ru_maxrss_mb``, the kernel's largest single
  child (``resource.getrusage(RUSAGE_CHILDREN)``);
- ``verified`` (the report's ``success``), with ``simulate`` the ``held`` verdict of the
  Drake simulation, and the Table I metrics.

``report.json`` holds the machine, versions, commit and load average, every run and a summary
per code: median and worst wall time, the share verified (and held), the median metrics.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
METRICS = ("avg_dist_diff_m", "avg_rot_diff_rad", "avg_log_density", "min_clearance_m", "grasp_human_distance")
TARGET = {"median_s": 90.0, "worst_s": 150.0, "peak_rss_mb": 2048.0}

#: runs ``jfto`` from the source folder ``src`` (an editable install of another checkout bypassed;
#: the imported package's path is checked), as ``benchmarks/run_at_commit.py`` does
_RUNNER = """
import sys
sys.meta_path = [f for f in sys.meta_path
                 if "editable" not in getattr(f, "__module__", "") and "editable" not in repr(f).lower()]
sys.path.insert(0, {src!r})
import jfto_drake
if not jfto_drake.__file__.startswith({src!r}):
    sys.exit(f"bench first_plan: imported jfto_drake from {{jfto_drake.__file__}}, not from {src!r}")
from jfto_drake.cli.main import main
sys.argv = ["jfto"] + sys.argv[1:]
sys.exit(main())
"""


def code_source(ref: str) -> tuple[str, Path]:
    """(name, source folder) of a baseline: a folder holding ``jfto_drake/`` as is, else a commit
    of this repository checked out once as a git worktree (``benchmarks/run_at_commit.py``)."""
    p = Path(ref)
    if (p / "jfto_drake" / "__init__.py").is_file():
        return p.resolve().name, p.resolve()
    import importlib.util

    f = ROOT / "benchmarks" / "run_at_commit.py"
    if not f.is_file():
        raise FileNotFoundError(f"baseline {ref!r}: not a folder with jfto_drake/, and {f} (which checks out "
                                "commits) is missing; pass a source folder instead")
    spec = importlib.util.spec_from_file_location("run_at_commit", f)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return ref, mod.worktree(ref)


def _tree_rss(proc) -> int:
    """Bytes resident in ``proc`` (a psutil.Process) and all its children now (0 when it is gone)."""
    import psutil

    total = 0
    try:
        procs = [proc] + proc.children(recursive=True)
    except psutil.Error:
        return 0
    for p in procs:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            pass
    return total


def run_one(src: Path, task: str, out_dir: Path, cache_dir: Path, extra_args=(), nice: int = 0,
            timeout_s: float = 3600.0) -> dict:
    """One ``jfto plan`` with the code in ``src`` on an empty cache -> the run's row."""
    import resource

    try:
        import psutil
    except ImportError:  # peak memory then from getrusage alone
        psutil = None
    import shutil

    for d in (out_dir, cache_dir):
        if d.exists():
            shutil.rmtree(d)
    cache_dir.mkdir(parents=True)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-c", _RUNNER.format(src=str(src)), "plan", "--task", task, "--out", str(out_dir),
           "--cache", str(cache_dir), "--no-html", *extra_args]
    env = dict(os.environ, JFTO_CACHE=str(cache_dir), PYTHONUNBUFFERED="1")
    log = out_dir.parent / f"{out_dir.name}.log"
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env,
                                preexec_fn=(lambda: os.nice(nice)) if nice else None)
        ps = psutil.Process(proc.pid) if psutil is not None else None
        peak = 0
        while proc.poll() is None:
            if ps is not None:
                peak = max(peak, _tree_rss(ps))
            if time.perf_counter() - t0 > timeout_s:
                proc.kill()
            time.sleep(0.2)
    wall = time.perf_counter() - t0
    ru = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0   # KiB -> MiB, the largest child so far
    row = {"task": task, "src": str(src), "wall_s": wall, "returncode": proc.returncode,
           "peak_rss_mb": peak / 2**20 if ps is not None else None, "ru_maxrss_mb": ru, "log": str(log)}
    rep_f = out_dir / "report.json"
    if not rep_f.is_file():
        row["error"] = f"no report.json (exit code {proc.returncode}; see {log})"
        return row
    rep = json.loads(rep_f.read_text())
    tm = rep.get("timing", {})
    stages = dict(tm.get("load_stages_s") or {})
    if tm.get("total_s") is not None and tm.get("load_models_s") is not None:
        stages["plan_s"] = tm["total_s"] - tm["load_models_s"]
    stages["load_models_s"] = tm.get("load_models_s")
    stages["job_total_s"] = tm.get("total_s")
    stages["before_job_s"] = wall - (tm.get("total_s") or 0.0)   # imports, the task's pre-check, exit
    m = rep.get("metrics", {}) or {}
    row.update(verified=bool(rep.get("success")), models_trained=tm.get("models_trained"), stages_s=stages,
               **{k: m.get(k) for k in METRICS})
    return row


def simulate(out_dir: Path) -> dict:
    """The plan run in the Drake simulation (``jfto simulate``'s function): ``held`` and why not."""
    from jfto_drake.sim.job import simulate_dir

    t = time.perf_counter()
    try:
        sim, _, _ = simulate_dir(out_dir)
        res = {"held": bool(sim.get("held"))}
    except Exception as exc:  # a plan the simulation cannot run is not held; say why
        res = {"held": False, "sim_error": f"{type(exc).__name__}: {exc}"}
    res["sim_s"] = time.perf_counter() - t
    return res


def summarise(rows: list[dict]) -> dict:
    """Per code: runs, median and worst wall time, peak memory, verified (held) counts, median metrics."""
    out = {}
    for code in dict.fromkeys(r["code"] for r in rows):
        rs = [r for r in rows if r["code"] == code]
        walls = [r["wall_s"] for r in rs]
        ok = [r for r in rs if r.get("verified")]

        def med(key, group=ok):
            xs = [r[key] for r in group if r.get(key) is not None]
            return statistics.median(xs) if xs else None

        s = {"runs": len(rs), "median_wall_s": statistics.median(walls), "worst_wall_s": max(walls),
             "peak_rss_mb": max((r.get("peak_rss_mb") or 0.0) for r in rs),
             "verified": len(ok), "held": sum(bool(r.get("held")) for r in rs) if any("held" in r for r in rs) else None,
             "wall_s_by_task": {r["task"]: round(r["wall_s"], 1) for r in rs},
             **{f"median_{k}": med(k) for k in METRICS}}
        s["meets_target"] = (s["median_wall_s"] <= TARGET["median_s"] and s["worst_wall_s"] <= TARGET["worst_s"]
                             and s["peak_rss_mb"] <= TARGET["peak_rss_mb"])
        out[code] = s
    return out


def machine() -> dict:
    """CPU, cores, load average, versions, the commit and ``git status --short`` of this checkout."""
    from jfto_drake.planning.report import git_commit, machine_info, versions

    try:
        status = subprocess.run(["git", "status", "--short"], cwd=ROOT, capture_output=True, text=True,
                                timeout=10).stdout.strip() or "(clean)"
    except (OSError, subprocess.SubprocessError):
        status = "unknown"
    info = machine_info()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        info["cpu"] = next((ln.split(":", 1)[1].strip() for ln in cpuinfo.read_text().splitlines()
                            if ln.startswith("model name")), None)
    return {"machine": info, "versions": versions(), "git_commit": git_commit(), "git_status_short": status}


def run_first_plan(tasks, out, baselines=(), simulate_plans: bool = False, extra_args=(), nice: int = 0,
                   say=print) -> dict:
    """Every task with this checkout's code and each of ``baselines``; writes and returns ``OUT/report.json``."""
    from jfto_drake.bench.harness import run_name
    from jfto_drake.provenance import git_commit

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    codes = [("this", ROOT)] + [code_source(b) for b in baselines]
    doc = {**machine(), "command": " ".join(sys.argv), "tasks": list(tasks),
           "codes": {name: {"src": str(src), "commit": git_commit(src)} for name, src in codes}, "target": TARGET,
           "runs": []}
    for i, task in enumerate(tasks):
        order = codes[i % len(codes):] + codes[:i % len(codes)]
        for name, src in order:
            tag = name.replace("/", "_")
            say(f"first plan: {task} with {name} ({src}), load {os.getloadavg()[0]:.2f}")
            load0 = os.getloadavg()
            sub = run_name(task)
            row = run_one(src, task, out / "plans" / tag / sub, out / "cache" / tag / sub, extra_args, nice)
            row.update(code=name, load_avg_start=load0, load_avg_end=os.getloadavg())
            if simulate_plans and row.get("verified"):
                row.update(simulate(out / "plans" / tag / sub))
            say(f"  {task} [{name}]: {row['wall_s']:.1f} s, verified {row.get('verified')}, "
                f"peak {row.get('peak_rss_mb') or 0:.0f} MB" + (f", {row['error']}" if "error" in row else ""))
            doc["runs"].append(row)
            doc["summary"] = summarise(doc["runs"])
            (out / "report.json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
    doc["load_avg_end"] = os.getloadavg()
    (out / "report.json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
    return doc


def markdown(doc: dict) -> str:
    """A table per code and task: wall time, the main stages, peak memory, verified."""
    lines = [f"First `jfto plan` on an empty model cache (commit {doc.get('git_commit')}, "
             f"{doc['machine'].get('cpu', '?')}, {doc['machine'].get('cpu_count', '?')} cores)", "",
             "| code | task | wall s | density s | grasp fit s | candidates s | plan s | peak MB | verified | held |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc["runs"]:
        st = r.get("stages_s") or {}
        gf = sum((st.get("grasp_fit_stages") or {}).values()) or None

        def f(x):
            return "-" if x is None else f"{x:.1f}"
        lines.append(f"| {r['code']} | {r['task']} | {r['wall_s']:.1f} | {f(st.get('density'))} | {f(gf)} | "
                     f"{f((st.get('grasp_candidates') or 0) + (st.get('candidate_validity') or 0) or None)} | "
                     f"{f(st.get('plan_s'))} | {f(r.get('peak_rss_mb'))} | {r.get('verified')} | {r.get('held', '-')} |")
    lines.append("")
    for code, s in (doc.get("summary") or {}).items():
        lines.append(f"- {code}: median {s['median_wall_s']:.1f} s, worst {s['worst_wall_s']:.1f} s, "
                     f"peak {s['peak_rss_mb']:.0f} MB, verified {s['verified']}/{s['runs']}, "
                     f"target met: {s['meets_target']}")
    return "\n".join(lines)
