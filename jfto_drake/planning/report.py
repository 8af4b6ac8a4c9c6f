"""``report.json`` and ``plan.npz`` for a :class:`~jfto_drake.planning.planner.PlanResult`.

Fields follow docs/architecture.md ("report.json"); extras are welcome and documented here:
``verification`` (every check and why it failed), ``user_constraints`` (each user
constraint: name, satisfied, worst violation, the phases where it is broken), ``terms`` (objective terms at the
plan), ``candidates`` (per start: objective, status, verified), ``unreachable_phases``
(phases no initial guess could reach by IK), ``cost_errors`` (caught exceptions).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

# One source for provenance (the old copy read pydrake.__version__, which the wheel lacks).
from jfto_drake.provenance import git_commit, machine_info, versions  # noqa: F401  (re-exported)


def _clean(x: Any) -> Any:
    """JSON-safe: numpy scalars/arrays to Python, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def density_smoothing(density) -> dict:
    """The density's training kernel for report.json (``FlowDensity.smoothing``: how it was chosen,
    per-axis standard deviations in m and rad); {} for a density that does not record one."""
    return _clean(dict(getattr(density, "smoothing", None) or {}))


def build_report(result, task: str, method: str, solver: str, seed: int, extra_timing: dict | None = None) -> dict:
    """The report dictionary of one plan (see the module docstring)."""
    best = result.best
    timing = {"total_s": result.timing["total_s"], "solve_s": result.timing["solve_s"],
              "cost_evaluations": result.timing["cost_evaluations"]}
    timing.update({k: v for k, v in result.timing.items() if k not in timing})
    if extra_timing:
        timing.update(extra_timing)
    rep = {
        "task": task, "method": method, "solver": solver, "seed": int(seed),
        "success": bool(result.success),
        "solver_status": best.solver_status,
        "solver_end": best.status.value,
        "metrics": dict(result.metrics),
        "timing": timing,
        "versions": versions(),
        "verification": best.verification.to_dict(),
        "user_constraints": list(getattr(best.verification, "user_constraints", [])),
        "terms": result.terms,
        # verified: True / False, or None when not checked (a better candidate verified first)
        "candidates": [{"start": c.start_index, "demo": c.demo, "objective": c.objective,
                        "solver_status": c.solver_status,
                        "solver_end": c.status.value,
                        "verified": None if c.verification is None else bool(c.verification.success),
                        "failures": [] if c.verification is None else c.verification.failures,
                        "solve_s": c.solve_s, "evaluations": c.evaluations}
                       for c in result.candidates],
        "starts": result.starts_info,
        "unreachable_phases": result.unreachable_phases,
        "cost_errors": sorted({e.message for c in result.candidates for e in c.cost_errors}),
        "objective": best.objective,
        # (seconds into the chosen candidate's solve, cost) per evaluation, at most ~2000 points
        "history": [list(h) for h in best.history[:: max(1, len(best.history) // 2000)]],
    }
    return _clean(rep)


def write_outputs(out_dir: str | Path, report: dict, result) -> dict[str, Path]:
    """Write ``report.json`` and ``plan.npz`` (q, t_s, X_OG, X_WO, opening (m), phase (T+1,)) under ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rp = out / "report.json"
    rp.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    pp = out / "plan.npz"
    phase = result.phase if result.phase is not None else np.linspace(0.0, 1.0, len(result.q))
    np.savez(pp, q=result.q, t_s=result.t_s, X_OG=result.X_OG, X_WO=result.X_WO,
             opening=np.asarray(float(result.opening)), phase=np.asarray(phase, float))
    return {"report": rp, "plan": pp}
