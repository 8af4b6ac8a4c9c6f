"""The paper's Algorithm 1: Adam on a batch of joint trajectories, best candidate selected.

Same objective as the Drake program (:class:`~jfto_drake.planning.objective.JftoObjective`).
Joint limits are kept by projection (clamping after each step); velocity limits, which
Adam cannot hold exactly, enter as a quadratic penalty and the final trajectory is
projected so consecutive waypoints respect ``v_max dt`` (a forward pass clipping each
step; ``q_0`` kept). Candidates are ranked by the objective after projection. Runs on
a GPU when ``device`` says so (the objective's tensors are moved there by the caller).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

from .solvers import SolveStatus


@dataclass
class AdamCfg:
    """Adam settings. ``lr`` rad per step; ``velocity_penalty`` weight of the squared excess
    of |dq| over v_max dt (1/rad^2); stops when the best score improved by less than
    ``rel_tol`` (relative) over ``patience`` iterations, or after ``time_limit_s`` seconds (None:
    no limit; the solver comparison's time cap)."""

    lr: float = 0.01
    iterations: int = 400
    velocity_penalty: float = 1.0e3
    rel_tol: float = 1e-5
    patience: int = 30
    device: str = "cpu"
    time_limit_s: float | None = None

    name = "adam"


@dataclass
class AdamResult:
    """Best trajectory ``q`` (T+1, 6), its cost (-score, comparable to Drake's objective),
    iterations, wall time, per-candidate final costs, and ``history`` ((time s, best cost) per iteration,
    stamped when the iteration's cost is known: after its forward pass, before its backward pass)."""

    q: np.ndarray
    objective: float
    iterations: int
    solve_s: float
    evaluations: int
    candidate_objectives: np.ndarray
    best_index: int
    history: list = field(default_factory=list)
    solver: str = "adam"
    status: SolveStatus = SolveStatus.LIMIT
    note: str = ""
    success: bool = True
    cost_errors: list = field(default_factory=list)

    @property
    def solver_status(self) -> str:
        return f"{self.status.value} ({self.note})" if self.note else self.status.value


def project_velocity(q: torch.Tensor, step_max: torch.Tensor) -> torch.Tensor:
    """Clip each step q_{t+1} - q_t to ``[-step_max, step_max]`` going forward from q_0; (B,T+1,n)."""
    out = [q[:, 0]]
    for t in range(1, q.shape[1]):
        d = torch.maximum(torch.minimum(q[:, t] - out[-1], step_max), -step_max)
        out.append(out[-1] + d)
    return torch.stack(out, dim=1)


def solve_adam(score_fn: Callable[[torch.Tensor], torch.Tensor], q_init: np.ndarray, q_lower: np.ndarray,
               q_upper: np.ndarray, v_max: np.ndarray | None, dt: float, cfg: AdamCfg | None = None,
               progress: Callable | None = None, record: Callable | None = None) -> AdamResult:
    """Maximise ``score_fn(q (B,T+1,n)) -> (B,)`` from ``q_init`` (B,T+1,n) or (T+1,n) with Adam.

    ``record(t_s, q)``, when given, receives the clamped start at t = 0 and every step's clamped
    iterate (a detached copy, (B,T+1,n)) with the seconds since the solve began (the solver
    comparison's iterate log, ``jfto_drake/bench/solver_comparison.py``)."""
    cfg = cfg or AdamCfg()
    dev = torch.device(cfg.device)
    q0 = np.asarray(q_init, float)
    if q0.ndim == 2:
        q0 = q0[None]
    if q0.ndim != 3:
        raise ValueError(f"q_init must be (B, T+1, n) or (T+1, n), got {q0.shape}")
    lo = torch.as_tensor(q_lower, dtype=torch.float64, device=dev)
    hi = torch.as_tensor(q_upper, dtype=torch.float64, device=dev)
    step = None if v_max is None else torch.as_tensor(np.asarray(v_max) * dt, dtype=torch.float64, device=dev)
    q = torch.tensor(q0, dtype=torch.float64, device=dev).clamp(lo, hi).requires_grad_(True)
    opt = torch.optim.Adam([q], lr=cfg.lr)
    history: list = []
    best = np.inf
    since_improve = 0
    t0 = time.perf_counter()
    if record is not None:
        record(0.0, q.detach().clone())
    it, timed_out = 0, False
    for it in range(1, cfg.iterations + 1):
        opt.zero_grad()
        s = score_fn(q)
        loss_b = -s
        if step is not None:
            excess = torch.relu((q[:, 1:] - q[:, :-1]).abs() - step)
            loss_b = loss_b + cfg.velocity_penalty * (excess * excess).sum(dim=(1, 2))
        # the iteration's cost is known here, before its backward pass and step: the history is stamped
        # now, as the Drake solvers' adapter stamps an evaluation when its value is known
        cur = float(loss_b.detach().min())
        t_known = time.perf_counter() - t0
        loss_b.sum().backward()
        opt.step()
        with torch.no_grad():
            q.clamp_(lo, hi)
        if record is not None:
            record(time.perf_counter() - t0, q.detach().clone())
        improved = (not np.isfinite(best)) or cur < best - cfg.rel_tol * max(abs(best), 1.0)
        if improved:
            since_improve = 0
        else:
            since_improve += 1
        best = min(best, cur)
        history.append((t_known, best))
        if progress is not None:
            progress(it, cfg.iterations, {"best_cost": best})
        if since_improve >= cfg.patience:
            break
        if cfg.time_limit_s is not None and time.perf_counter() - t0 >= cfg.time_limit_s:
            timed_out = True
            break
    with torch.no_grad():
        qf = q.detach()
        if step is not None:
            qf = project_velocity(qf, step).clamp(lo, hi)
        final = -score_fn(qf)
    final_np = final.detach().cpu().numpy()
    k = int(np.nanargmin(final_np))
    solve_s = time.perf_counter() - t0
    # the iteration limit, or the patience test (no relative improvement for ``cfg.patience`` steps)
    status = SolveStatus.LIMIT if (it >= cfg.iterations or timed_out) else SolveStatus.CONVERGED
    if not np.all(np.isfinite(qf[k].cpu().numpy())):
        status = SolveStatus.NONFINITE
    return AdamResult(q=qf[k].cpu().numpy(), objective=float(final_np[k]), iterations=it, solve_s=solve_s,
                      evaluations=it * q0.shape[0], candidate_objectives=final_np, best_index=k, history=history,
                      status=status, note=f"adam {it} iterations, batch {q0.shape[0]}")
