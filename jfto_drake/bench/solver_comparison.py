"""The solver comparison: SNOPT, IPOPT, NLopt and the paper's Adam measured by the same thing.

A problem is a (task, seed): the planner's ranked initial guesses that follow one demonstration
(the first guess's, :func:`problem_starts`), so that every start has the same objective and the
same final problem, and every solver starts from the same guesses. The Drake solvers solve the
starts one after another (the planner's program for each, ``waypoint_strategy``); Adam takes them
as one batch (the paper's Algorithm 1). Every solver stops at its own test or at the same
wall-time cap (``cap_s``, over all its starts).

What counts is the same for every solver: the points it produced, stamped with the seconds of
solve time since the problem's first solve began (program building and the starts excluded),

- SNOPT, IPOPT, NLopt: every point Drake evaluates (:class:`DrakeIterateRecorder`, a
  ``MathematicalProgram.AddVisualizationCallback`` that runs at each evaluation). Drake does not
  tell accepted iterates from line-search trial points, so every evaluated point is recorded and
  the verification alone decides: a trial point that verifies is a verified plan the solver held,
  which favours the line-search solvers, never Adam;
- Adam: the clamped start and every step's clamped iterate of each batch member, projected onto
  the velocity limits as Adam's answer is (``project_velocity``): what Adam returns if stopped there.

A point counts when the planner's verification of the final problem accepts it
(``plan_verifier``: the checks and tolerances of a plan), and its value is the unpenalised JFTO
objective ``-JftoObjective.score`` (no velocity, q_0 or user-constraint penalty). The
verification and the objective run after the solves, outside the timed part, and only on the
points a question needs (:class:`JudgedLog`): nothing is recorded in a normal plan.

Three views (:func:`comparison_summary`): the time to the first verified plan; the best verified
objective within the budgets ``BUDGETS_S``; the performance profile (Dolan and More 2002) of the
time to a verified objective within ``SOLVED_REL`` of the best any solver verified on the problem.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

#: solve-time budgets (s) of the best verified objective
BUDGETS_S = (0.1, 0.3, 1.0, 3.0)
#: the performance profile's factors of the best solver's time (table); the figure is dense over 1..16
TAUS = (1.0, 2.0, 4.0, 8.0, 16.0)
#: a problem is solved by a verified objective at most f* + SOLVED_REL max(1, |f*|), f* the best
#: verified objective of any solver on the problem
SOLVED_REL = 0.01
#: times below this (s) count as this in the profile's ratios (the clock's resolution here: the
#: first evaluation of a Drake solve and Adam's start are ~1-10 ms in)
TIME_FLOOR_S = 0.01
SOLVERS = ("snopt", "ipopt", "nlopt", "adam")


# -- recording ---------------------------------------------------------------------------
@dataclass
class IterateLog:
    """The points one solver produced on one problem: ``t_s`` (n,) seconds of solve time since the
    problem's first solve began, ``q`` (n, T+1, n_j) rad, ``start`` (n,) the start each came from;
    ``solve_s`` the solver's whole time, ``statuses`` each solve's status."""

    solver: str
    t_s: np.ndarray
    q: np.ndarray
    start: np.ndarray
    solve_s: float
    statuses: list = field(default_factory=list)

    def until(self, cap_s: float) -> "IterateLog":
        """The points at time <= ``cap_s``: a solver whose own time limit overran the cap (SNOPT's and
        IPOPT's limits are CPU time, NLopt checks its own between evaluations) is judged on the same
        horizon as the others."""
        keep = self.t_s <= cap_s
        return IterateLog(self.solver, self.t_s[keep], self.q[keep], self.start[keep], self.solve_s, self.statuses)


class DrakeIterateRecorder:
    """(seconds since the problem's first solve began, x) of every point a Drake solver evaluates.

    :meth:`attach` adds one visualization callback to a built program (Drake calls it at each
    evaluation of the costs and constraints, line-search trial points included); :meth:`begin`
    starts the clock of that solve, ``offset_s`` the solve time of the problem's earlier starts.
    Consecutive repeats of a point (Drake evaluating it again) are kept once."""

    def __init__(self) -> None:
        self.t: list = []
        self.x: list = []
        self.start: list = []
        self._shape = None
        self._k = 0
        self._offset = 0.0
        self._t0 = time.perf_counter()

    def attach(self, tp, start_index: int, offset_s: float) -> None:
        self._shape, self._k, self._offset = tuple(tp.q_vars.shape), int(start_index), float(offset_s)
        tp.prog.AddVisualizationCallback(self._callback, tp.flat_vars)

    def begin(self) -> None:
        self._t0 = time.perf_counter()

    def _callback(self, x) -> None:
        t = self._offset + time.perf_counter() - self._t0
        x = np.array(x, float).reshape(self._shape)  # flat_vars is q_vars row-major
        if self.x and self.start[-1] == self._k and np.array_equal(self.x[-1], x):
            return
        self.t.append(t)
        self.x.append(x)
        self.start.append(self._k)

    def log(self, solver: str, solve_s: float, statuses: list) -> IterateLog:
        n_j = self._shape[1] if self._shape else 0
        q = np.stack(self.x) if self.x else np.zeros((0, 0, n_j))
        return IterateLog(solver, np.asarray(self.t, float), q, np.asarray(self.start, int), solve_s, statuses)


def _with_time_limit(solver_cfg, left_s: float):
    """``solver_cfg`` with its own wall/CPU-time limit set to ``left_s`` seconds."""
    name = solver_cfg.name
    if name == "snopt":
        return replace(solver_cfg, time_limit_s=float(left_s))
    if name == "ipopt":
        return replace(solver_cfg, max_cpu_time_s=float(left_s))
    if name == "nlopt":
        return replace(solver_cfg, max_time_s=float(left_s))
    raise ValueError(f"no time limit for solver {name!r}")


def run_drake(ctx, cfg, starts: list, cap_s: float) -> IterateLog:
    """Solve ``starts`` one after another with ``cfg.solver`` (the planner's program for each start,
    ``waypoint_strategy``) until ``cap_s`` seconds of solve time are spent, recording every point."""
    from jfto_drake.planning.planner import waypoint_strategy
    from jfto_drake.planning.solvers import solve_program

    rec, elapsed, statuses = DrakeIterateRecorder(), 0.0, []
    for i, s in enumerate(starts):
        left = cap_s - elapsed
        if left <= 0:
            break
        obj = ctx.objective(cfg.method, ref_demo=s.demo)
        strat = waypoint_strategy(ctx, cfg, s, obj)
        strat = replace(strat, solver=_with_time_limit(strat.solver, left))
        tp = strat.build(ctx, cfg, s.q)
        rec.attach(tp, i, elapsed)
        rec.begin()
        t0 = time.perf_counter()
        r = solve_program(tp, strat.solver)
        elapsed += time.perf_counter() - t0
        statuses.append(r.solver_status)
    return rec.log(cfg.solver, elapsed, statuses)


def run_adam(ctx, cfg, starts: list, cap_s: float) -> IterateLog:
    """Adam on all ``starts`` as one batch (they share one demonstration), at most ``cap_s`` seconds,
    recording every step's iterate of every batch member, projected onto the velocity limits."""
    import torch

    from jfto_drake.planning.adam import project_velocity, solve_adam
    from jfto_drake.planning.planner import _adam_score, _limits, user_constraints

    demos = {s.demo for s in starts}
    if len(demos) != 1:
        raise ValueError(f"run_adam needs starts of one demonstration, got demonstrations {sorted(demos)}")
    lo, hi, vmax, _ = _limits(ctx, cfg)
    obj = ctx.objective(cfg.method, ref_demo=starts[0].demo)
    score = user_constraints(ctx, cfg, obj, score=_adam_score(ctx, obj, cfg, starts[0].q[0]))
    pts: list = []
    r = solve_adam(score, np.stack([s.q for s in starts]), lo, hi, vmax, ctx.dt,
                   replace(cfg.adam, time_limit_s=float(cap_s)), record=lambda t, q: pts.append((t, q)))
    step = torch.as_tensor(np.asarray(vmax) * ctx.dt, dtype=torch.float64)
    lo_t, hi_t = torch.as_tensor(lo, dtype=torch.float64), torch.as_tensor(hi, dtype=torch.float64)
    B = len(starts)
    with torch.no_grad():
        Q = torch.cat([project_velocity(q, step).clamp(lo_t, hi_t) for _, q in pts]).numpy()
    t = np.repeat([t for t, _ in pts], B)
    k = np.tile(np.arange(B), len(pts))
    return IterateLog("adam", t, Q, k, r.solve_s, [r.solver_status])


# -- judging -----------------------------------------------------------------------------
class JudgedLog:
    """Questions about one :class:`IterateLog`, answered from its verified points only.

    ``J`` (n,): the unpenalised objective of every point; ``verify(i) -> bool``: the verification of
    point i (memoised; at most ``max_verifications`` per log, beyond which a point counts as not
    verified and ``capped`` says so); ``prefilter(i) -> bool`` an exact necessary condition that
    is cheap (the joint and velocity limits) and skips the expensive checks."""

    def __init__(self, t_s: np.ndarray, J: np.ndarray, verify: Callable[[int], bool],
                 prefilter: Callable[[int], bool] | None = None, max_verifications: int = 200) -> None:
        self.t = np.asarray(t_s, float)
        self.J = np.asarray(J, float)
        self._verify, self._pre = verify, prefilter
        self.max_verifications = int(max_verifications)
        self.verifications = 0
        self.capped = False
        self._memo: dict = {}
        self._order_t = np.argsort(self.t, kind="stable")

    def ok(self, i: int) -> bool:
        i = int(i)
        if i not in self._memo:
            if not np.isfinite(self.J[i]) or (self._pre is not None and not self._pre(i)):
                self._memo[i] = False
            elif self.verifications >= self.max_verifications:
                self.capped = True
                return False
            else:
                self.verifications += 1
                self._memo[i] = bool(self._verify(i))
        return self._memo[i]

    def first_verified_s(self) -> float | None:
        """The time of the first verified point, None if none."""
        return next((float(self.t[i]) for i in self._order_t if self.ok(i)), None)

    def best_within(self, budget_s: float) -> float | None:
        """The least objective of a verified point at time <= ``budget_s``, None if none."""
        idx = [i for i in np.flatnonzero(self.t <= budget_s) if np.isfinite(self.J[i])]
        return next((float(self.J[i]) for i in sorted(idx, key=lambda i: self.J[i]) if self.ok(i)), None)

    def time_to(self, target: float) -> float | None:
        """The time of the first verified point with objective <= ``target``, None if never."""
        return next((float(self.t[i]) for i in self._order_t if self.J[i] <= target and self.ok(i)), None)


def limits_prefilter(q: np.ndarray, q_lower, q_upper, v_max, dt: float, vcfg) -> np.ndarray:
    """(n,) bool: the points ``q`` (n, T+1, n_j) within the verification's joint and velocity
    limits (``verify_plan``'s tests and tolerances), a necessary condition of verifying."""
    q = np.asarray(q, float)
    jl = np.maximum(np.max(np.asarray(q_lower) - q, axis=(1, 2)), np.max(q - np.asarray(q_upper), axis=(1, 2)))
    dq = np.abs(np.diff(q, axis=1)) / (dt * np.asarray(v_max, float))
    vr = dq.max(axis=(1, 2)) if dq.size else np.zeros(len(q))
    return (np.maximum(jl, 0.0) <= vcfg.joint_tol_rad) & (vr <= 1.0 + vcfg.velocity_tol) & \
        np.all(np.isfinite(q), axis=(1, 2))


def judge_log(log: IterateLog, ctx, cfg, demo: int, verifier: Callable | None = None,
              max_verifications: int = 200) -> JudgedLog:
    """A :class:`JudgedLog` of ``log`` on the planning context: the unpenalised objective of ``cfg.method``
    at demonstration ``demo`` and the planner's verification (``plan_verifier``)."""
    import torch

    from jfto_drake.planning.planner import _limits, plan_verifier

    obj = ctx.objective(cfg.method, ref_demo=demo)
    J = np.full(len(log.q), np.inf)
    with torch.no_grad():
        for a in range(0, len(log.q), 128):
            J[a:a + 128] = -obj.score(torch.as_tensor(log.q[a:a + 128])).numpy()
    check = verifier or plan_verifier(ctx, cfg)
    lo, hi, vmax, _ = _limits(ctx, cfg)
    pre = limits_prefilter(log.q, lo, hi, vmax, ctx.dt, cfg.verify) if len(log.q) else np.zeros(0, bool)
    return JudgedLog(log.t_s, J, lambda i: bool(check(log.q[i], demo).success), lambda i: bool(pre[i]),
                     max_verifications)


def solved_target(f_star: float | None, rel: float = SOLVED_REL) -> float | None:
    """The objective that counts as solving a problem whose best verified objective is ``f_star``."""
    return None if f_star is None else float(f_star + rel * max(1.0, abs(f_star)))


def problem_record(judged: dict, logs: dict, budgets=BUDGETS_S, rel: float = SOLVED_REL) -> dict:
    """Per solver of one problem: first verified time, best verified objective per budget and over the
    whole run, time to the solved target; ``f_star``, the best verified objective of any solver."""
    per = {}
    for s, jl in judged.items():
        per[s] = {"first_verified_s": jl.first_verified_s(),
                  "best_within": {str(b): jl.best_within(b) for b in budgets},
                  "best_verified": jl.best_within(np.inf), "solve_s": float(logs[s].solve_s),
                  "points": int(len(jl.t)), "statuses": list(logs[s].statuses)}
    finals = [d["best_verified"] for d in per.values() if d["best_verified"] is not None]
    f_star = min(finals) if finals else None
    target = solved_target(f_star, rel)
    for s, jl in judged.items():
        per[s]["t_solved_s"] = None if target is None else jl.time_to(target)
        per[s]["verifications"] = jl.verifications
        per[s]["verification_capped"] = jl.capped
    return {"f_star": f_star, "solved_target": target, "solvers": per}


# -- the views ---------------------------------------------------------------------------
def performance_profile(times: dict, taus=TAUS, floor_s: float = TIME_FLOOR_S) -> dict:
    """solver -> [share of problems with t_ps <= tau min_s t_ps for tau in taus].

    ``times``: solver -> list over the same problems of its time to solve (None: not solved);
    times below ``floor_s`` count as ``floor_s``. A problem no solver solved counts against all."""
    solvers = list(times)
    if not solvers:
        return {}
    n = len(times[solvers[0]])
    if any(len(times[s]) != n for s in solvers):
        raise ValueError("performance_profile: every solver needs a time (or None) for each problem")
    T = np.array([[np.inf if times[s][p] is None else max(float(times[s][p]), floor_s) for s in solvers]
                  for p in range(n)], float).reshape(n, len(solvers))
    best = T.min(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        R = np.where(np.isfinite(best), T / best, np.inf)
    return {s: [float(np.mean(R[:, j] <= tau)) if n else float("nan") for tau in taus]
            for j, s in enumerate(solvers)}


def comparison_summary(problems: list[dict], solvers=SOLVERS, budgets=BUDGETS_S, taus=TAUS) -> dict:
    """The three views over ``problems`` (:func:`problem_record` dicts with ``task`` and ``seed``).

    ``first_verified``: per solver the median time over the problems where it verified a point,
    how many, and the median with a missing one counted as never (inf); ``budgets``: per solver
    and budget how many problems had a verified point by then and the median gap of its best
    verified objective to the problem's ``f_star``; ``profile``: :func:`performance_profile` of
    ``t_solved_s`` at ``taus`` and on a dense grid for the figure."""
    probs = [p for p in problems if not p.get("error")]
    solvers = [s for s in solvers if any(s in p["solvers"] for p in probs)]
    n = len(probs)
    out: dict = {"n_problems": n, "errors": [p["error"] for p in problems if p.get("error")],
                 "budgets_s": list(budgets), "taus": list(taus), "solved_rel": SOLVED_REL,
                 "time_floor_s": TIME_FLOOR_S, "first_verified": {}, "budgets": {},
                 "cap_s": min((float(p["cap_s"]) for p in probs if p.get("cap_s") is not None), default=None)}
    for s in solvers:
        ts = [p["solvers"].get(s, {}).get("first_verified_s") for p in probs]
        got = [t for t in ts if t is not None]
        all_t = [np.inf if t is None else t for t in ts]
        out["first_verified"][s] = {"median_s": float(np.median(got)) if got else None, "n": len(got),
                                    "of": n, "median_all_s": float(np.median(all_t)) if all_t else None}
        b: dict = {}
        for B in budgets:
            gaps = []
            for p in probs:
                v = p["solvers"].get(s, {}).get("best_within", {}).get(str(B))
                if v is not None and p["f_star"] is not None:
                    gaps.append(v - p["f_star"])
            b[str(B)] = {"n": len(gaps), "of": n, "median_gap": float(np.median(gaps)) if gaps else None}
        out["budgets"][s] = b
    times = {s: [p["solvers"].get(s, {}).get("t_solved_s") for p in probs] for s in solvers}
    out["profile"] = performance_profile(times, taus)
    grid = np.exp(np.linspace(0.0, np.log(16.0), 81))
    out["profile_curve"] = {"tau": grid.tolist(), **{f"rho_{s}": v for s, v in performance_profile(times, grid).items()}}
    return out


def _g(x, fmt) -> str:
    return "-" if x is None or not np.isfinite(x) else format(x, fmt)


def _budget_head(b: float, cap_s: float | None) -> str:
    """A budget's column head; a budget past the solvers' cap shows the cap's values and says so."""
    return f"{b:g} s" if cap_s is None or b <= cap_s else f"{b:g} s (past the {cap_s:g} s cap)"


def comparison_markdown(summary: dict) -> str:
    """The three views as markdown tables."""
    n = summary["n_problems"]
    sv = list(summary["first_verified"])
    L = [f"### Time to the first verified plan ({n} problems: tasks x seeds)", "",
         "| solver | median (s), where found | found | median (s), missing = never |", "| --- | --- | --- | --- |"]
    for s in sv:
        d = summary["first_verified"][s]
        L.append(f"| {s} | {_g(d['median_s'], '.3f')} | {d['n']}/{d['of']} | {_g(d['median_all_s'], '.3f')} |")
    bs = summary["budgets_s"]
    L += ["", "### Best verified objective within a budget of solve time", "",
          "Per cell: problems with a verified plan by then / all, and the median gap of the best verified "
          "objective to the best any solver verified on the problem (objective units, lower is better).", "",
          "| solver | " + " | ".join(_budget_head(b, summary.get("cap_s")) for b in bs) + " |",
          "| --- |" + " --- |" * len(bs)]
    for s in sv:
        cells = [f"{d['n']}/{d['of']}, {_g(d['median_gap'], '.3f')}" for d in (summary["budgets"][s][str(b)] for b in bs)]
        L.append(f"| {s} | " + " | ".join(cells) + " |")
    taus = summary["taus"]
    L += ["", f"### Performance profile (time to a verified objective within {100 * summary['solved_rel']:g}% "
              "of the best any solver verified)", "",
          "Share of problems each solver solves within tau times the fastest solver's time "
          f"(times below {summary['time_floor_s']:g} s count as {summary['time_floor_s']:g} s).", "",
          "| solver | " + " | ".join(f"tau {t:g}" for t in taus) + " |", "| --- |" + " --- |" * len(taus)]
    for s in sv:
        L.append(f"| {s} | " + " | ".join(_g(x, ".2f") for x in summary["profile"][s]) + " |")
    if summary.get("errors"):
        L += ["", f"{len(summary['errors'])} problems failed to run: {summary['errors']}"]
    return "\n".join(L)


# -- running ---------------------------------------------------------------------------
def problem_starts(ctx, cfg, n_starts: int) -> list:
    """Up to ``n_starts`` of the planner's ranked initial guesses (``initial_guesses``) that follow the
    demonstration of its first one: every start then has the same objective and problem."""
    from jfto_drake.planning.planner import initial_guesses

    starts = initial_guesses(ctx, replace(cfg, n_starts=4 * n_starts))
    if not starts:
        return []
    return [s for s in starts if s.demo == starts[0].demo][:n_starts]


def run_problem(ctx, task: str, seed: int, solvers=SOLVERS, n_starts: int = 4, cap_s: float = 10.0,
                method: str = "joint", grasp_geometry: str = "never", max_verifications: int = 200,
                progress: Callable | None = None, starts: list | None = None, path_checker: Callable | None = None,
                grasp_checker: Callable | None = None) -> dict:
    """Every solver on one (task, seed) from the same starts -> :func:`problem_record` with
    ``task``, ``seed``, ``n_starts``, ``demo``, ``cap_s`` and each solver's settings. ``starts``
    (of one demonstration) replace :func:`problem_starts`; ``path_checker`` and ``grasp_checker``
    the verification's default checks (``plan``'s arguments)."""
    from jfto_drake.planning.planner import PlannerCfg, plan_verifier

    base = PlannerCfg(method=method, seed=seed, n_starts=n_starts, grasp_geometry=grasp_geometry, workers=1)
    starts = problem_starts(ctx, base, n_starts) if starts is None else list(starts)[:n_starts]
    if not starts:
        raise RuntimeError(f"{task} seed {seed}: the planner found no initial guess")
    demo = starts[0].demo
    verifier = plan_verifier(ctx, base, path_checker, grasp_checker)
    logs, judged, settings = {}, {}, {}
    for s in solvers:
        cfg = replace(base, solver=s)
        settings[s] = repr(cfg.solver_cfg())
        log = run_adam(ctx, cfg, starts, cap_s) if s == "adam" else run_drake(ctx, cfg, starts, cap_s)
        logs[s] = log.until(cap_s)
        judged[s] = judge_log(logs[s], ctx, cfg, demo, verifier, max_verifications)
        if progress:
            progress(s)
    rec = problem_record(judged, logs)
    rec.update(task=task, seed=int(seed), n_starts=len(starts), demo=int(demo), cap_s=float(cap_s),
               settings=settings, method=method, grasp_geometry=grasp_geometry)
    return rec


def load_problem(path: Path, desc: dict) -> dict | None:
    """The saved record of a problem whose description matches ``desc`` (resume), else None."""
    try:
        saved = json.loads(Path(path).read_text())
        return saved["record"] if saved.get("desc") == desc else None
    except (OSError, ValueError, KeyError):
        return None
