"""The benchmark: Table I, the solver comparison, the multimodality study.

Library code (no printing, no plotting): each function returns plain dicts and the CLI
(`jfto bench`) writes ``bench.json``, ``tables.md`` and the figures. Progress goes
through ``progress(done, total, info)``.

Robust and resumable: every run is one ``jfto plan`` job in ``out/runs/<name>/``; a run
that raises becomes a failed record (``error``, ``error.json``) and the bench goes on;
a finished run leaves ``report.json`` beside ``bench_job.json`` (what was asked: task
content hash, method, solver, seed and every config), and a later bench over the same
``out`` reuses it when ``bench_job.json`` matches exactly (``resume``; failed runs are
retried). Table I runs live in ``out/runs/table1/``, the multimodality rows in
``out/runs/multimodal/``. The solver comparison (``solver_comparison.py``) is no plan job: one
record per (task, seed) problem in ``out/runs/solvers/<task>-<seed>.json``, resumed the same way,
on waypoints whatever ``parameterization`` says (Adam's only parameterization).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

#: The paper's Table I (joint vs sequential), for reference beside our numbers.
PAPER_TABLE_I = {
    "joint": {
        "avg_dist_diff_m": dict(hammer=0.0108, cup=0.0150, saw=0.0137, figure8=0.0116, drill=0.0181, solder=0.0169, metertape=0.0270),
        "avg_rot_diff_rad": dict(hammer=0.2572, cup=0.3180, saw=0.2160, figure8=0.1787, drill=0.4543, solder=0.3647, metertape=0.1686),
        "avg_log_density": dict(hammer=7.0973, cup=6.2451, saw=7.2066, figure8=7.4351, drill=7.0655, solder=6.0329, metertape=6.8647),
    },
    "sequential": {
        "avg_dist_diff_m": dict(hammer=0.0171, cup=0.0110, saw=0.0123, figure8=0.0080, drill=0.0087, solder=0.0296, metertape=0.0253),
        "avg_rot_diff_rad": dict(hammer=0.5748, cup=0.4075, saw=0.4263, figure8=0.2758, drill=0.3968, solder=0.8603, metertape=0.1518),
        "avg_log_density": dict(hammer=1.4823, cup=-2.7326, saw=1.6412, figure8=6.5238, drill=5.7580, solder=-1.6030, metertape=5.7239),
    },
}
TABLE_TASKS = ("hammer", "cup", "saw", "figure8", "drill", "solder", "metertape")
METRICS = ("avg_dist_diff_m", "avg_rot_diff_rad", "avg_log_density")
PARTS = ("table1", "solvers", "multimodal", "generalisation", "first_plan")   # first_plan: jfto_drake.bench.first_plan
#: blend weights of the multimodality initialisations, U(lo, hi): every start outside every mode's tube
MULTIMODAL_W_RANGE = (0.3, 0.7)
#: joint noise (rad) added to the multimodality blends after t = 0
MULTIMODAL_NOISE_RAD = 0.02


#: the ``--quick`` version: small models, T = 16, one seed and one start, Table I on three
#: tasks, the solver comparison on the first, 6 multimodality inits (about 5 min at load ~6
#: on the 2-core machine; see benchmarks/README.md)
QUICK = dict(tasks=("drill", "cup", "metertape"), solver_tasks=("drill",), seeds=1, n_starts=1, n_waypoints=17,
             multimodal_inits=6, quick=True, solver_starts=2, solver_cap_s=3.0)


@dataclass
class BenchCfg:
    """What to run (the defaults are the full benchmark; :meth:`quick_cfg` the few-minute one).

    tasks: Table I tasks; solver_tasks: tasks of the solver comparison (None: ``tasks``).
    quick: small models (``ModelCfg.quick``).
    parameterization / control_points: the planner's decision variables (``PlannerCfg``).
    workers: local processes per plan for the multi-start (1: in-process).
    multimodal_w_range / multimodal_noise_rad: the multimodality initialisations' blend
        weights U(lo, hi) and joint noise (rad) (``multimodal_inits``).
    resume: reuse finished runs under the same ``out`` whose job description (configs, task
        content and the package's source) matches.
    sequential_grasp: how the sequential baseline ranks its grasps (``PlannerCfg.sequential_grasp``).
    sequential_target: what its second stage follows (``PlannerCfg.sequential_target``).
    solver_grasp_geometry: ``PlannerCfg.grasp_geometry`` of the solver comparison: one pass, so that
        every solver solves the same problem ("never": the plan's first pass, as
        ``benchmarks/bench_planner.py``; "always": with the smooth grasp tests). With "retry" a
        solver's second pass depended on its first result, and SNOPT's and Adam's kept plans came
        from different problems (metertape).
    solver_starts / solver_cap_s: the solver comparison's starts per problem (of one demonstration,
        Adam's batch) and each solver's wall-time cap over them (s).
    """

    tasks: tuple = TABLE_TASKS
    methods: tuple = ("joint", "sequential")
    solvers: tuple = ("snopt", "ipopt", "nlopt", "adam")
    solver_tasks: tuple | None = None
    seeds: int = 3
    n_starts: int = 4
    n_waypoints: int = 33
    multimodal_inits: int = 40
    multimodal_task: str = "metertape_multimodal"
    multimodal_w_range: tuple = MULTIMODAL_W_RANGE
    multimodal_noise_rad: float = MULTIMODAL_NOISE_RAD
    quick: bool = False
    cache_dir: str | None = None
    parameterization: str = "waypoints"
    control_points: int = 10
    workers: int = 1
    resume: bool = True
    sequential_grasp: str = "t0"
    sequential_target: str = "all"
    solver_grasp_geometry: str = "never"
    solver_starts: int = 4
    solver_cap_s: float = 6.0

    def __post_init__(self) -> None:
        from jfto_drake.errors import JftoError

        if not (np.isfinite(self.solver_cap_s) and self.solver_cap_s > 0):
            raise JftoError(f"BenchCfg.solver_cap_s must be a positive number of seconds, got {self.solver_cap_s}")
        for k in ("seeds", "n_starts", "multimodal_inits", "workers", "solver_starts"):
            if int(getattr(self, k)) < (0 if k == "multimodal_inits" else 1):
                raise JftoError(f"BenchCfg.{k} must be >= 1, got {getattr(self, k)}")
        lo, hi = (float(x) for x in self.multimodal_w_range)
        if not (0.0 <= lo <= hi <= 1.0):
            raise JftoError(f"BenchCfg.multimodal_w_range must be (lo, hi) with 0 <= lo <= hi <= 1, got "
                            f"{self.multimodal_w_range}")
        self.multimodal_w_range = (lo, hi)
        if not (np.isfinite(self.multimodal_noise_rad) and self.multimodal_noise_rad >= 0):
            raise JftoError(f"BenchCfg.multimodal_noise_rad must be >= 0, got {self.multimodal_noise_rad}")
        if self.n_waypoints < 3:
            raise JftoError(f"BenchCfg.n_waypoints must be >= 3, got {self.n_waypoints}")
        if self.solver_grasp_geometry not in ("never", "always"):
            raise JftoError(f"BenchCfg.solver_grasp_geometry must be 'never' or 'always' (one pass, the same problem "
                            f"for every solver), got {self.solver_grasp_geometry!r}")
        self.tasks, self.methods, self.solvers = tuple(self.tasks), tuple(self.methods), tuple(self.solvers)
        if self.solver_tasks is not None:
            self.solver_tasks = tuple(self.solver_tasks)

    @classmethod
    def quick_cfg(cls, **overrides) -> "BenchCfg":
        """The ``--quick`` version (``QUICK``), with explicit ``overrides`` (None: keep quick's)."""
        given = {k: v for k, v in overrides.items() if v is not None}
        if "tasks" in given and "solver_tasks" not in given:
            given["solver_tasks"] = tuple(given["tasks"])[:1]
        return cls(**{**QUICK, **given})


def _mean_std(xs: list) -> tuple[float, float]:
    a = np.asarray([x for x in xs if x is not None and np.isfinite(x)], float)
    if a.size == 0:
        return float("nan"), float("nan")
    return float(a.mean()), float(a.std())


# -- running one job, robustly and resumably -------------------------------------------
def _task_hash(task: str, memo: dict) -> str:
    if task not in memo:
        from jfto_drake.data.registry import resolve_task

        from jfto_drake.task_models import task_content_hash

        try:
            memo[task] = task_content_hash(resolve_task(task))
        except Exception as exc:  # an unknown task fails in its run, with the runner's message
            memo[task] = f"unresolved: {type(exc).__name__}"
    return memo[task]


def run_name(task: str) -> str:
    """The name a task's runs take under the bench's output folder: a registry name as it is, a task
    folder by its last component (an absolute path joined to the folder would replace it, and the
    runs would land beside the task)."""
    return Path(task).name


def _job(task, out_dir, method, solver, seed, cfg: BenchCfg, n_starts=None, grasp_geometry: str = "retry"):
    from jfto_drake.planning.bspline import BsplineCfg
    from jfto_drake.task_models import ModelCfg
    from jfto_drake.planning.planner import PlannerCfg
    from jfto_drake.planning.problem import ProblemCfg
    from jfto_drake.planning.run import PlanJob

    # Adam always runs on waypoints (it optimises the trajectory tensor itself)
    planner = PlannerCfg(n_starts=n_starts or cfg.n_starts, workers=cfg.workers,
                         parameterization=cfg.parameterization if solver != "adam" else "waypoints",
                         bspline=BsplineCfg(n_control_points=cfg.control_points),
                         sequential_grasp=cfg.sequential_grasp, sequential_target=cfg.sequential_target,
                         grasp_geometry=grasp_geometry)
    return PlanJob(task=task, out_dir=str(out_dir), method=method, solver=solver, seed=seed, cache_dir=cfg.cache_dir,
                   planner=planner, problem=ProblemCfg(n_waypoints=cfg.n_waypoints),
                   models=replace(ModelCfg.quick() if cfg.quick else ModelCfg(), seed=int(seed)))


_CODE_HASH: list = []


def code_hash() -> str:
    """sha256 (16 hex) over the source of every ``jfto_drake`` module: a resumed run must
    come from the same code (computed once per process)."""
    if not _CODE_HASH:
        import hashlib

        root = Path(__file__).resolve().parents[1]
        h = hashlib.sha256()
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
        _CODE_HASH.append(h.hexdigest()[:16])
    return _CODE_HASH[0]


def job_description(job, task_hash: str) -> dict:
    """What identifies a run's result (``bench_job.json``): everything but where it is written,
    plus the task's content hash and the package's source hash."""
    return {"task": job.task, "task_hash": task_hash, "code_hash": code_hash(), "method": job.method,
            "solver": job.solver, "seed": int(job.seed), "planner": repr(job.planner), "problem": repr(job.problem),
            "models": repr(job.models)}


def _failed(job, exc: BaseException) -> dict:
    return {"task": job.task, "method": job.method, "solver": job.solver, "seed": job.seed, "success": False,
            "solver_status": f"error: {type(exc).__name__}: {exc}", "metrics": {}, "timing": {},
            "versions": {}, "error": f"{type(exc).__name__}: {exc}"}


def run_job(job, contexts: dict, runner: Callable | None = None, resume: bool = True,
            hashes: dict | None = None) -> dict:
    """Run one ``PlanJob`` (or reuse its finished result) -> its report dict.

    ``runner(job, context_cache=...)`` defaults to ``run_plan_job``. Never raises for a
    failing run (``Exception``): the record has ``success`` False and ``error``.
    """
    if runner is None:
        from jfto_drake.planning.run import run_plan_job as runner
    d = Path(job.out_dir)
    desc = job_description(job, _task_hash(job.task, {} if hashes is None else hashes))
    rp, jp = d / "report.json", d / "bench_job.json"
    if resume and rp.is_file() and jp.is_file():
        try:
            if json.loads(jp.read_text()) == desc:
                rep = json.loads(rp.read_text())
                rep["resumed"] = True
                return rep
        except (OSError, ValueError):
            pass  # unreadable leftovers: run again
    jp.unlink(missing_ok=True)
    try:
        rep = runner(job, context_cache=contexts)
    except Exception as exc:
        rep = _failed(job, exc)
        d.mkdir(parents=True, exist_ok=True)
        (d / "error.json").write_text(json.dumps({"job": desc, "error": rep["error"]}, indent=1) + "\n")
        return rep
    d.mkdir(parents=True, exist_ok=True)
    (d / "error.json").unlink(missing_ok=True)
    jp.write_text(json.dumps(desc, indent=1) + "\n")
    return rep


# -- Table I ----------------------------------------------------------------------------
def run_table1(cfg: BenchCfg, out_dir, progress: Callable | None = None, contexts: dict | None = None,
               runner: Callable | None = None) -> list[dict]:
    """Every (task, method, seed) with SNOPT -> list of reports (failed runs included)."""
    contexts = {} if contexts is None else contexts
    hashes: dict = {}
    runs, total, k = [], len(cfg.tasks) * len(cfg.methods) * cfg.seeds, 0
    if progress:
        progress(0, total, {"stage": "table I"})
    for task in cfg.tasks:
        for method in cfg.methods:
            for seed in range(cfg.seeds):
                d = Path(out_dir) / "runs" / "table1" / f"{run_name(task)}-{method}-snopt-{seed}"
                job = _job(task, d, method, "snopt", seed, cfg)
                runs.append(run_job(job, contexts, runner, cfg.resume, hashes))
                k += 1
                if progress:
                    progress(k, total, {"stage": "table I", "task": task, "method": method})
    return runs


def table1_summary(runs: list[dict], tasks=TABLE_TASKS) -> dict:
    """task -> method -> metric -> (mean, std, n), success rate, errors; and the joint-vs-
    sequential comparisons (``None`` where a side has no finished run)."""
    out: dict = {}
    for task in tasks:
        out[task] = {}
        for method in ("joint", "sequential"):
            all_rs = [r for r in runs if r["task"] == task and r["method"] == method]
            rs = [r for r in all_rs if r.get("metrics")]
            d = {m: (*_mean_std([r["metrics"].get(m) for r in rs]), len(rs)) for m in METRICS}
            d["success_rate"] = float(np.mean([bool(r["success"]) for r in all_rs])) if all_rs else float("nan")
            d["n_runs"] = len(all_rs)
            d["errors"] = [r["error"] for r in all_rs if r.get("error")]
            out[task][method] = d
        j, s = out[task]["joint"], out[task]["sequential"]

        def cmp(m, better):
            a, b = j[m][0], s[m][0]
            return None if not (np.isfinite(a) and np.isfinite(b)) else bool(better(a, b))

        out[task]["joint_better_rot"] = cmp("avg_rot_diff_rad", lambda a, b: a < b)
        out[task]["joint_better_logp"] = cmp("avg_log_density", lambda a, b: a > b)
        out[task]["joint_dist_within_2cm"] = None if not np.isfinite(j["avg_dist_diff_m"][0]) \
            else bool(j["avg_dist_diff_m"][0] <= 0.02)
    return out


# -- solver comparison --------------------------------------------------------------------
def solver_problem_description(task: str, seed: int, cfg: BenchCfg, task_hash: str) -> dict:
    """What identifies a solver-comparison problem's record (its resume key)."""
    from jfto_drake.task_models import ModelCfg
    from jfto_drake.planning.problem import ProblemCfg

    return {"task": task, "task_hash": task_hash, "code_hash": code_hash(), "seed": int(seed),
            "solvers": list(cfg.solvers), "n_starts": int(cfg.solver_starts), "cap_s": float(cfg.solver_cap_s),
            "grasp_geometry": cfg.solver_grasp_geometry, "problem": repr(ProblemCfg(n_waypoints=cfg.n_waypoints)),
            "models": repr(ModelCfg.quick() if cfg.quick else ModelCfg())}


def solver_context(task: str, cfg: BenchCfg, contexts: dict):
    """The planning context of ``task`` with the bench's models and waypoints (loaded once per process)."""
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.task_models import ModelCfg, load_context
    from jfto_drake.planning.problem import ProblemCfg

    mcfg, pcfg = (ModelCfg.quick() if cfg.quick else ModelCfg()), ProblemCfg(n_waypoints=cfg.n_waypoints)
    task_dir = resolve_task(task)
    key = (str(task_dir), repr(mcfg), repr(pcfg))
    if key not in contexts:
        contexts[key] = load_context(task_dir, mcfg, pcfg, cfg.cache_dir)
    return contexts[key][0]


def run_solver_comparison(cfg: BenchCfg, out_dir, progress=None, contexts: dict | None = None,
                          run_problem: Callable | None = None) -> list[dict]:
    """Every task x seed of the solver comparison (``jfto_drake/bench/solver_comparison.py``): each
    solver from the same ``cfg.solver_starts`` starts within ``cfg.solver_cap_s`` seconds, judged by
    the verified unpenalised objective of its iterates -> one record per problem (a problem that
    raises is a record with ``error``). Records live in ``out/runs/solvers/<task>-<seed>.json`` and
    are reused when their description matches (``cfg.resume``)."""
    from jfto_drake.bench import solver_comparison as SC

    run_problem = run_problem or SC.run_problem
    contexts = {} if contexts is None else contexts
    hashes: dict = {}
    tasks = cfg.tasks if cfg.solver_tasks is None else cfg.solver_tasks
    d = Path(out_dir) / "runs" / "solvers"
    d.mkdir(parents=True, exist_ok=True)
    out, total, k = [], len(tasks) * cfg.seeds, 0
    if progress:
        progress(0, total, {"stage": "solvers"})
    for task in tasks:
        for seed in range(cfg.seeds):
            desc = solver_problem_description(task, seed, cfg, _task_hash(task, hashes))
            f = d / f"{run_name(task)}-{seed}.json"
            rec = SC.load_problem(f, desc) if cfg.resume else None
            if rec is not None:
                rec = dict(rec, resumed=True)
            else:
                try:
                    rec = run_problem(solver_context(task, cfg, contexts), task, seed, solvers=cfg.solvers,
                                      n_starts=cfg.solver_starts, cap_s=cfg.solver_cap_s,
                                      grasp_geometry=cfg.solver_grasp_geometry)
                    f.write_text(json.dumps({"desc": desc, "record": _json_safe(rec)}) + "\n")
                except Exception as exc:  # one failed problem is recorded, not fatal (and retried on resume)
                    rec = {"task": task, "seed": seed, "error": f"{type(exc).__name__}: {exc}"}
            out.append(rec)
            k += 1
            if progress:
                progress(k, total, {"stage": "solvers", "task": task})
    return out


def solver_summary(problems: list[dict]) -> dict:
    """The comparison's three views over the problems (``solver_comparison.comparison_summary``)."""
    from jfto_drake.bench.solver_comparison import comparison_summary

    return comparison_summary(problems)


# -- multimodality --------------------------------------------------------------------------
#: the density of the study under ``--quick``: the quick one (300 flow iterations, hidden 64,
#: 300 distillation steps on 1024 points) is unimodal on metertape_multimodal (exact and fast
#: log p peak *between* the front and behind demonstrations: 16.0 mid-way vs 14.7 / 15.3 at
#: the demos, phase 0.5), so "flow" was as mean-seeking as "distance"; these options give a
#: dip of ~6 (exact) / ~5 (fast) nats mid-way (fit 29 s at load ~5). The full study uses
#: the default density (2500 iterations, hidden 128, 4000 steps on 8192 points).
MULTIMODAL_QUICK_DENSITY = {"n_iters": 2500, "hidden": 128, "fast_iters": 1500, "fast_points": 4096}
#: SNOPT's major step limit in the study: with SNOPT's default (2) the first line searches
#: left the data (S_T -4474 and -48735 at the end of two mid-blend solves, info 13 / 32)
MULTIMODAL_MAJOR_STEP_LIMIT = 0.05
#: SNOPT's major iterations in the study: its blended starts climb far (50 majors left 17 of 20
#: flow plans in a demonstrated mode where 100 left 19; ``docs/decisions.md``)
MULTIMODAL_MAJOR_ITERATIONS = 150

#: the smoothness weight of the study's objective (both methods; the default is 0.01): at
#: 0.01 a flow plan from w = 0.555 ended with every waypoint within 0.3-6.7 cm of *some*
#: demonstration but alternating front / behind between waypoints (through the obstacle,
#: 16 cm from every single demonstration); at 1.0 the same start ended behind, verified
#: (the demonstrations' own smoothness is ~0.3-0.7 rad^2, so the term costs an in-mode path ~0.5)
MULTIMODAL_SMOOTH_WEIGHT = 1.0


def multimodal_problem_cfg(cfg: "BenchCfg"):
    """The study's ``ProblemCfg``: the bench's waypoints, ``MULTIMODAL_SMOOTH_WEIGHT``."""
    from jfto_drake.planning.objective import ObjectiveCfg
    from jfto_drake.planning.problem import ProblemCfg

    return ProblemCfg(n_waypoints=cfg.n_waypoints,
                      objective=replace(ObjectiveCfg(), smooth_weight=MULTIMODAL_SMOOTH_WEIGHT))


def multimodal_model_cfg(quick: bool):
    """The study's ``ModelCfg``: ``--quick``: the quick grasp model and field with
    ``MULTIMODAL_QUICK_DENSITY``; else the default models."""
    from jfto_drake.task_models import ModelCfg

    if not quick:
        return ModelCfg()
    q = ModelCfg.quick()
    return replace(q, density=dict(MULTIMODAL_QUICK_DENSITY))


def multimodal_planner_cfg(method: str, cfg: "BenchCfg"):
    """The study's ``PlannerCfg`` for ``method`` (joint or distance): one start, SNOPT with
    ``MULTIMODAL_MAJOR_STEP_LIMIT`` and ``MULTIMODAL_MAJOR_ITERATIONS``, the bench's parameterization."""
    from jfto_drake.planning.bspline import BsplineCfg
    from jfto_drake.planning.planner import PlannerCfg
    from jfto_drake.planning.solvers import SnoptCfg

    return PlannerCfg(method=method, n_starts=1, parameterization=cfg.parameterization,
                      bspline=BsplineCfg(n_control_points=cfg.control_points),
                      snopt=SnoptCfg(major_step_limit=MULTIMODAL_MAJOR_STEP_LIMIT,
                                     major_iterations_limit=MULTIMODAL_MAJOR_ITERATIONS))

def both_modes_grasp(ctx, a: int, b: int, n_grasps: int = 16) -> tuple:
    """The grasp of the multimodality study: among the planner's ``n_grasps`` best initial
    guesses (``planner.initial_guesses``: distinct grasps, ranked by reach, validity, velocity
    limits, clearance at the grasp), the one whose worse collision score S_C along the two
    demonstrations ``a`` and ``b`` (batched IK along each, warm-started from the guess's q_0)
    is smallest, among those whose IK reaches every waypoint of both within 1 cm (else all).

    So both strategies are open to the robot with the grasp, and the study tests which mode
    the objective picks, not which the grasp allows: with the planner's single best start
    on metertape_multimodal the arm crossed the obstacle along the behind demonstration
    (clearance -2.9 cm mid-path). Returns ``(Start, info)``, info ``{"s_c": (G, 2),
    "reach_err_m": (G, 2), "chosen": int}``.
    """
    import torch

    from jfto_drake.planning.planner import PlannerCfg, initial_guesses
    from jfto_drake.planning.starts import batched_ik

    D = ctx.X_WO_demos
    p = ctx.piper
    starts = initial_guesses(ctx, PlannerCfg(n_starts=n_grasps))
    X_OG = np.stack([s.X_OG for s in starts])                               # (G, 4, 4)
    G_, T1 = len(starts), D.shape[1]
    s_c, err = np.zeros((G_, 2)), np.zeros((G_, 2))
    rsc = ctx.robot_scene_collision()
    for j, k in enumerate((a, b)):
        targets = D[k][None] @ X_OG[:, None]                                # (G, T1, 4, 4)
        q = np.zeros((G_, T1, 6))
        e = np.zeros((G_, T1))
        prev = np.stack([s.q[0] for s in starts])
        for t in range(T1):
            q[:, t], e[:, t], _ = batched_ik(ctx.fk, targets[:, t], prev, p.q_lower, p.q_upper,
                                             iters=40 if t == 0 else 15)
            prev = q[:, t]
        err[:, j] = e.max(1)
        if rsc is not None:
            with torch.no_grad():
                s_c[:, j] = rsc.score_torch(torch.as_tensor(q), torch.as_tensor(X_OG)).numpy()
    ok = np.all(err <= 0.01, axis=1)
    worst = np.where(ok, s_c.max(1), np.inf) if ok.any() else s_c.max(1)
    i = int(np.argmin(worst))
    return starts[i], {"s_c": s_c, "reach_err_m": err, "chosen": i}


def multimodal_inits(ctx, n: int, seed: int = 0, noise_rad: float = MULTIMODAL_NOISE_RAD,
                     weights: np.ndarray | None = None, grasp: str = "both_modes",
                     w_range: tuple = MULTIMODAL_W_RANGE) -> tuple[list, dict]:
    """``n`` initial guesses along blends of two demonstrations of different strategies.

    The pair (a, b) farthest apart mid-way; for each init ``w`` ~ U(``w_range``) (or the
    given ``weights``): object positions ``(1 - w) p_a + w p_b`` with the rotations of the
    nearer demo, the gripper at the grasp ``X_OG`` of ``grasp``: "both_modes"
    (:func:`both_modes_grasp`, default) or "best_start" (the planner's best start), batched
    damped-least-squares IK warm-started from that start's ``q_0`` along the path (t = 0 at
    the reference demo's start pose), plus N(0, ``noise_rad``) joint noise after t = 0 (q_0,
    so the grasp, kept). With the default range (0.3, 0.7) every blend starts outside the
    5 cm tube of every demonstration of metertape_multimodal (5.1 to 10.1 cm from the nearest path),
    so ending in a mode is the objective's doing. Returns ``[(w, Start)]`` and
    ``{"demo_pair", "X_OG", "ik_pos_err_m"}`` (max IK position error per init, m).
    """
    if not (0.0 <= w_range[0] <= w_range[1] <= 1.0):
        raise ValueError(f"multimodal_inits: w_range must satisfy 0 <= lo <= hi <= 1, got {w_range}")
    from jfto_drake.planning.starts import Start, batched_ik, make_starts_batched

    D = ctx.X_WO_demos
    mid = D.shape[1] // 2
    dd = np.linalg.norm(D[:, None, mid, :3, 3] - D[None, :, mid, :3, 3], axis=-1)
    a, b = (int(i) for i in np.unravel_index(np.argmax(dd), dd.shape))
    p = ctx.piper
    if grasp == "both_modes":
        s0, _ = both_modes_grasp(ctx, a, b)
    elif grasp == "best_start":
        s0 = make_starts_batched(ctx.fk, p.q_lower, p.q_upper, p.q_home, D, ctx.X_OG_candidates, 1)[0]
    else:
        raise ValueError(f"multimodal_inits: grasp must be 'both_modes' or 'best_start', got {grasp!r}")
    rng = np.random.default_rng(seed)
    w = rng.uniform(w_range[0], w_range[1], size=n)
    if weights is not None:
        w = np.asarray(weights, float).reshape(-1)
    X = np.where((w < 0.5)[:, None, None, None], D[a][None], D[b][None]).copy()    # (n, T1, 4, 4)
    X[:, :, :3, 3] = (1 - w)[:, None, None] * D[a, :, :3, 3] + w[:, None, None] * D[b, :, :3, 3]
    ref = np.where(w < 0.5, a, b)
    X[:, 0] = D[ref, 0]  # start exactly at the reference demo's start: the grasp is the start's X_OG
    targets = X @ s0.X_OG
    T1 = D.shape[1]
    q = np.zeros((n, T1, 6))
    err = np.zeros((n, T1))
    prev = np.tile(s0.q[0], (n, 1))
    for t in range(T1):
        q[:, t], err[:, t], _ = batched_ik(ctx.fk, targets[:, t], prev, p.q_lower, p.q_upper,
                                           iters=40 if t == 0 else 15)
        prev = q[:, t]
    # noise after t = 0 only: noise on q_0 moves the grasp off the object (the grasp constraints
    # then start violated and SNOPT wandered off: info 13 with objectives in the thousands)
    q[:, 1:] = np.clip(q[:, 1:] + rng.normal(scale=noise_rad, size=q[:, 1:].shape), p.q_lower, p.q_upper)
    inits = [(float(w[i]), Start(q=q[i], X_OG=s0.X_OG, demo=int(ref[i]), grasp_index=s0.grasp_index,
                                 reached=err[i] <= 0.01, source="multimodal_blend")) for i in range(n)]
    return inits, {"demo_pair": [a, b], "X_OG": s0.X_OG, "ik_pos_err_m": err.max(1)}


def _demo_mode(ctx, pair) -> np.ndarray:
    """(n_demo,) 0 or 1: which demo of ``pair`` each demonstration is nearer mid-way (its strategy)."""
    D = ctx.X_WO_demos
    mid = D.shape[1] // 2
    pa, pb = D[pair[0], mid, :3, 3], D[pair[1], mid, :3, 3]
    return (np.linalg.norm(D[:, mid, :3, 3] - pb, axis=1) < np.linalg.norm(D[:, mid, :3, 3] - pa, axis=1)).astype(int)


def demo_mode_labels(ctx, pair) -> list[str]:
    """(n_demo,) strategy of each demonstration: the task's labels (``task.json`` extra
    ``demonstrations[i].mode``, e.g. "front" / "behind") where every demo has one, else the
    nearer of ``pair`` mid-way (``_demo_mode``, "0" / "1")."""
    meta = getattr(getattr(ctx, "demos", None), "metadata", None)
    ds = (getattr(meta, "extra", None) or {}).get("demonstrations") or []
    n = len(ctx.X_WO_demos)
    if len(ds) == n and all(isinstance(d, dict) and d.get("mode") for d in ds):
        return [str(d["mode"]) for d in ds]
    return [str(int(m)) for m in _demo_mode(ctx, pair)]


def densify_path(x: np.ndarray, n_sub: int) -> np.ndarray:
    """Paths (..., T, 3) with each segment linearly split ``n_sub`` times: (..., n_sub (T - 1) + 1, 3)."""
    x = np.asarray(x, float)
    s = np.linspace(0.0, 1.0, n_sub, endpoint=False)[:, None]
    seg = x[..., :-1, None, :] * (1 - s) + x[..., 1:, None, :] * s
    return np.concatenate([seg.reshape(*x.shape[:-2], -1, 3), x[..., -1:, :]], axis=-2)


def path_deviation(p: np.ndarray, Q: np.ndarray, upsample: int = 8) -> np.ndarray:
    """(n,) m: the symmetric Hausdorff distance between the path p (T, 3) and each path Q[i]
    (T', 3), both as polylines densified ``upsample`` times. It ignores timing: two people who
    trace the same path at different speeds are 0 apart."""
    P, D = densify_path(p, upsample), densify_path(Q, upsample)        # (M, 3), (n, M', 3)
    d = np.linalg.norm(P[None, :, None] - D[:, None], axis=-1)            # (n, M, M')
    return np.maximum(d.min(2).max(1), d.min(1).max(1))


def classify_mode(p_WO: np.ndarray, p_WO_demos: np.ndarray, labels, tube_m: float) -> dict:
    """Which demonstrated mode an object path is in.

    p_WO (T+1, 3) m, p_WO_demos (n, T+1, 3) m on the same phase grid, labels (n,) the
    demos' strategies. The path is *in mode m* when its path deviation (``path_deviation``,
    timing ignored: people's timing differs by more than the tube) from at least one
    demonstration labelled m is within ``tube_m`` (the nearest demo decides). Returns
    ``mode`` (label or None), ``nearest_demo``, ``nearest_mode`` (the nearest demo's label,
    also when outside every tube) and ``max_dev_m`` (the smallest deviation, m).
    """
    p = np.asarray(p_WO, float)
    Dp = np.asarray(p_WO_demos, float)
    if p.ndim != 2 or p.shape[1] != 3 or Dp.shape[1:] != p.shape:
        raise ValueError(f"classify_mode: p_WO (T+1, 3) and p_WO_demos (n, T+1, 3) on one grid, got {p.shape} "
                         f"and {Dp.shape}")
    dev = path_deviation(p, Dp)
    k = int(np.argmin(dev))
    inside = bool(dev[k] <= tube_m)
    return {"mode": str(labels[k]) if inside else None, "nearest_demo": k, "nearest_mode": str(labels[k]),
            "max_dev_m": float(dev[k])}


def obstacle_box(task: str) -> np.ndarray | None:
    """(2, 3) axis-aligned bounds (min, max) in W of the task's fixture named "obstacle"
    (``jfto_drake.data.scenes.make_scene``), None when the task has none."""
    from jfto_drake.data.scenes import make_scene

    try:
        scene = make_scene(task)
    except Exception:  # an unknown scene: no obstacle test (the dense collision check still counts)
        return None
    for f in scene.fixtures:
        if f.name == "obstacle":
            V = np.asarray(f.mesh[0] if isinstance(f.mesh, tuple) else f.mesh.vertices, float)
            return np.stack([V.min(0), V.max(0)])
    return None


def path_through_box(p_WO: np.ndarray, box: np.ndarray | None, n_sub: int = 10) -> bool:
    """True when the object's origin path (T+1, 3), linearly densified ``n_sub`` times per
    segment, enters the box (2, 3) (a path that cuts through the obstacle)."""
    if box is None:
        return False
    dense = densify_path(p_WO, n_sub)
    return bool(np.any(np.all((dense >= box[0]) & (dense <= box[1]), axis=1)))


def multimodal_summary(rows: list[dict]) -> dict:
    """Shares over the finished rows: inside a demonstrated mode (``in_mode``: the object path
    within the tube of a demo of that mode, ``classify_mode``; rows without it fall back to
    ``follows_demonstration``), cutting through the obstacle (``through_obstacle``: the object's
    path enters the obstacle's box; missing -> counted as not), colliding (the dense check
    found any collision: obstacle, table or self), verified; per-mode counts of the in-mode
    plans; errors counted apart."""
    done = [r for r in rows if not r.get("error")]
    share = (lambda f: float(np.mean([bool(f(r)) for r in done])) if done else float("nan"))  # noqa: E731
    in_mode = (lambda r: r["in_mode"] if "in_mode" in r else r["follows_demonstration"])  # noqa: E731
    modes: dict = {}
    for r in done:
        if in_mode(r):
            m = str(r.get("mode_label", r.get("mode")))
            modes[m] = modes.get(m, 0) + 1
    n_done = max(len(done), 1)
    return {"in_mode_share": share(in_mode), "through_obstacle_share": share(lambda r: r.get("through_obstacle", False)),
            "in_mode_share_by_strategy": {m: c / n_done for m, c in modes.items()},
            "started_in_mode": sum(r.get("start_mode") is not None for r in done),
            "collision_share": share(lambda r: r["in_collision"]),
            "success_share": share(lambda r: r["success"]), "n": len(done),
            "errors": [r["error"] for r in rows if r.get("error")], "in_mode_by_strategy": modes}


def run_multimodality(cfg: BenchCfg, out_dir, task: str | None = None, progress=None,
                      contexts: dict | None = None) -> dict:
    """Flow (joint) vs distance on ``task`` over ``cfg.multimodal_inits`` initialisations
    (``multimodal_inits``: blends w ~ U(``cfg.multimodal_w_range``) of the two demonstrations
    farthest apart mid-way, at the grasp of ``both_modes_grasp``, joint noise
    ``cfg.multimodal_noise_rad``); one SNOPT plan per init and method from that init alone,
    with the study's configs (``multimodal_model_cfg``, ``multimodal_problem_cfg``,
    ``multimodal_planner_cfg``; the same for both methods). Per method: the shares of
    ``multimodal_summary`` and each plan's object path (the figure); per row also the
    start's own mode (``start_mode``, ``start_max_dev_m``)."""
    from jfto_drake.task_models import load_context, task_content_hash
    from jfto_drake.planning.planner import PlannerCfg, plan
    from jfto_drake.data.registry import resolve_task

    task = task or cfg.multimodal_task
    task_dir = resolve_task(task)
    mcfg, pcfg = multimodal_model_cfg(cfg.quick), multimodal_problem_cfg(cfg)
    key = (str(task_dir), repr(mcfg), repr(pcfg))
    if contexts is not None and key in contexts:
        ctx = contexts[key][0]
    else:
        ctx, info = load_context(task_dir, mcfg, pcfg, cfg.cache_dir)
        if contexts is not None:
            contexts[key] = (ctx, info)
    inits, meta = multimodal_inits(ctx, cfg.multimodal_inits, seed=0, noise_rad=cfg.multimodal_noise_rad,
                                   w_range=tuple(cfg.multimodal_w_range))
    demo_mode = _demo_mode(ctx, meta["demo_pair"])
    D = ctx.X_WO_demos
    labels, tube, box = demo_mode_labels(ctx, meta["demo_pair"]), PlannerCfg().verify.follow_tube_m, obstacle_box(task)
    out = {"task": task, "demo_labels": labels, "obstacle_box_W": None if box is None else box.tolist(),
           "demo_classified": [classify_mode(D[i, :, :3, 3], D[:, :, :3, 3], labels, tube)["mode"]
                               for i in range(len(D))], "demo_pair": meta["demo_pair"], "methods": {}, "X_WO_demos": D[:, :, :3, 3].tolist(),
           "demo_strategy": demo_mode.tolist(), "init_ik_max_pos_err_m": meta["ik_pos_err_m"].tolist()}
    rows_dir = Path(out_dir) / "runs" / "multimodal"
    rows_dir.mkdir(parents=True, exist_ok=True)
    base = {"task_hash": task_content_hash(task_dir), "code_hash": code_hash(), "models": repr(mcfg),
            "problem": repr(pcfg),
            "parameterization": cfg.parameterization, "control_points": cfg.control_points}
    total, k = 2 * len(inits), 0
    if progress:
        progress(0, total, {"stage": "multimodality"})
    for method in ("joint", "distance"):
        rows = []
        pl = multimodal_planner_cfg(method, cfg)
        for i, (w, s) in enumerate(inits):
            desc = dict(base, method=method, init=i, w=w, q_init_sum=float(np.sum(s.q)), planner=repr(pl))
            f = rows_dir / f"{method}-{i:03d}.json"
            row = None
            if cfg.resume and f.is_file():
                try:
                    saved = json.loads(f.read_text())
                    row = saved["row"] if saved.get("desc") == desc else None
                except (OSError, ValueError, KeyError):
                    row = None
            if row is None:
                t0 = time.perf_counter()
                try:
                    r = plan(ctx, pl, starts=[s])
                    start = _start_mode(ctx, method, s, D[:, :, :3, 3], labels, tube)
                    row = {"w": w, **start, "follows_demonstration": bool(r.metrics["follows_demonstration"]),
                           "closest_demonstration": int(r.metrics["closest_demonstration"]),
                           "mode": int(demo_mode[int(r.metrics["closest_demonstration"])]),
                           **_mode_fields(r.X_WO[:, :3, 3], D[:, :, :3, 3], labels, tube, box),
                           "max_dist_diff_m": r.metrics["max_dist_diff_m"],
                           "in_collision": bool(r.best.verification.in_collision),
                           "min_clearance_m": r.metrics["min_clearance_m"], "success": bool(r.success),
                           "objective": r.best.objective, "solver_status": r.best.solver_status,
                           "p_WO": r.X_WO[:, :3, 3].tolist(), "time_s": time.perf_counter() - t0}
                    f.write_text(json.dumps({"desc": desc, "row": _json_safe(row)}) + "\n")
                except Exception as exc:  # one failed init is recorded, not fatal (and retried on resume)
                    row = {"w": w, "error": f"{type(exc).__name__}: {exc}", "time_s": time.perf_counter() - t0}
            rows.append(row)
            k += 1
            if progress:
                progress(k, total, {"stage": "multimodality", "method": method})
        out["methods"][method] = {**multimodal_summary(rows), "plans": rows}
    out["scene_points_W"] = ctx.demos.scene_points_W[:: max(1, len(ctx.demos.scene_points_W) // 3000)].tolist()
    out["follow_tube_m"] = PlannerCfg().verify.follow_tube_m
    return out


def _start_mode(ctx, method, s, p_WO_demos, labels, tube_m) -> dict:
    """The initialisation's own mode fields: ``start_mode`` (None: outside every tube) and
    ``start_max_dev_m`` of the object path the start ``s`` carries (its grasp at q_0)."""
    import torch

    obj = ctx.objective(method, ref_demo=s.demo)
    with torch.no_grad():
        p = obj.grasp_and_object(torch.as_tensor(np.asarray(s.q, float))[None])[2][0, :, :3, 3].numpy()
    c = classify_mode(p, p_WO_demos, labels, tube_m)
    return {"start_mode": c["mode"], "start_max_dev_m": c["max_dev_m"]}


def _mode_fields(p_WO, p_WO_demos, labels, tube_m, box) -> dict:
    """A plan row's mode fields: ``in_mode``, ``mode_label``, ``nearest_mode``, ``mode_max_dev_m``,
    ``through_obstacle`` (``classify_mode``, ``path_through_box``)."""
    c = classify_mode(p_WO, p_WO_demos, labels, tube_m)
    return {"in_mode": c["mode"] is not None, "mode_label": c["mode"], "nearest_mode": c["nearest_mode"],
            "mode_max_dev_m": c["max_dev_m"], "through_obstacle": path_through_box(p_WO, box)}


def _json_safe(x):
    from jfto_drake.planning.report import _clean

    return _clean(x)


# -- tables.md ------------------------------------------------------------------------------
def _f(x, fmt=".4f") -> str:
    return "nan" if x is None or not np.isfinite(x) else format(x, fmt)


def tables_markdown(table1: dict | None, solvers: dict | None, multimodal: dict | None, machine: dict,
                    header: dict | None = None) -> str:
    """``tables.md``: the three tables, with the paper's Table I beside ours."""
    L = ["# jfto bench", "", f"Machine: {machine}", ""]
    for k, v in (header or {}).items():
        L.append(f"- {k}: {v}")
    if header:
        L.append("")
    if table1:
        L += ["## Table I: joint vs sequential (mean ± std over seeds; paper in brackets)", "",
              "| task | method | avg dist diff (m) | avg rot diff (rad) | avg log density | verified success | runs |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
        for task, d in table1.items():
            for method in ("joint", "sequential"):
                if d[method].get("n_runs", 1) == 0:
                    continue  # not asked for
                cells = []
                for m in METRICS:
                    mu, sd, n = d[method][m]
                    paper = PAPER_TABLE_I[method][m].get(task)
                    cells.append(f"{_f(mu)} ± {_f(sd)} [{paper if paper is not None else '-'}]")
                e = len(d[method].get("errors", []))
                L.append(f"| {task} | {method} | " + " | ".join(cells) +
                         f" | {_f(d[method]['success_rate'], '.2f')} | {d[method].get('n_runs', '-')}"
                         + (f" ({e} failed to run)" if e else "") + " |")
        cmp = [d for d in table1.values() if d["joint_better_rot"] is not None]
        wins_r = sum(bool(d["joint_better_rot"]) for d in cmp)
        wins_l = sum(bool(d["joint_better_logp"]) for d in table1.values() if d["joint_better_logp"] is not None)
        n_l = sum(d["joint_better_logp"] is not None for d in table1.values())
        within = [d["joint_dist_within_2cm"] for d in table1.values() if d["joint_dist_within_2cm"] is not None]
        L += ["", f"Joint beats sequential on rotation error on {wins_r}/{len(cmp)} tasks, on log-density on "
                  f"{wins_l}/{n_l}; the joint method's position error is within 2 cm on "
                  f"{sum(within)}/{len(within)} (tasks with finished runs on both sides).", ""]
    if solvers:
        from jfto_drake.bench.solver_comparison import comparison_markdown

        L += ["## Solver comparison (joint method; verified iterates, unpenalised objective)", "",
              comparison_markdown(solvers), ""]
    if multimodal:
        n = len(multimodal["methods"]["joint"]["plans"])
        L += [f"## Multimodality ({multimodal['task']}, {n} initialisations)", "",
              "| objective | inside a demonstrated mode | object path through the obstacle | collides (dense check) | "
              "verified success | in-mode plans per strategy | finished | started inside a mode |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for m, name in (("joint", "flow (JFTO)"), ("distance", "distance-based")):
            d = multimodal["methods"][m]
            L.append(f"| {name} | {_f(d['in_mode_share'], '.2f')} | {_f(d.get('through_obstacle_share'), '.2f')} | "
                     f"{_f(d['collision_share'], '.2f')} | "
                     f"{_f(d['success_share'], '.2f')} | {d.get('in_mode_by_strategy', {})} | "
                     f"{d.get('n', n)}/{n} | {d.get('started_in_mode', '-')} |")
        L.append("")
    return "\n".join(L)


def run_first_plan_part(tasks, out_dir, baselines=(), simulate: bool = False, quick: bool = False) -> dict:
    """The first-plan benchmark (:func:`jfto_drake.bench.first_plan.run_first_plan`) into ``out_dir``:
    each task's first ``jfto plan`` on an empty model cache, with this code and each baseline."""
    from jfto_drake.bench.first_plan import markdown, run_first_plan

    doc = run_first_plan(tasks, out_dir, baselines, simulate, ["--quick"] if quick else [])
    (Path(out_dir) / "first_plan.md").write_text(markdown(doc) + "\n", encoding="utf-8")
    return doc
