"""The multi-start sweep on a Ray cluster (``jfto plan --ray ADDRESS``; ``pip install jfto-drake[ray]``).

Each Ray actor builds its own planning context once from a picklable
:class:`~jfto_drake.task_models.ContextFactory` (loading the cached models) and
solves the starts it is given, exactly as a local worker process would.
"""
from __future__ import annotations

from typing import Callable

from jfto_drake.errors import JftoError


def _ray():
    try:
        import ray
    except ImportError as exc:
        raise JftoError("--ray needs Ray: pip install 'jfto-drake[ray]' (or 'ray[default]')") from exc
    return ray


def solve_on_ray(address: str, ctx_factory: Callable, cfg, starts: list, progress: Callable | None = None,
                 n_actors: int | None = None) -> list:
    """Solve ``starts`` on Ray at ``address`` ("auto", "local" or "ray://host:port") -> Candidates in order."""
    ray = _ray()
    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=None, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)

    @ray.remote(num_cpus=1)
    class _Solver:
        def __init__(self, factory):
            import torch

            torch.set_num_threads(1)
            self.ctx = factory()

        def solve(self, c, start, index):
            from jfto_drake.planning.planner import solve_start

            return solve_start(self.ctx, c, start, index)

    n = len(starts)
    k = max(1, min(n, n_actors or int(ray.cluster_resources().get("CPU", 1))))
    actors = [_Solver.remote(ctx_factory) for _ in range(k)]
    refs = [actors[i % k].solve.remote(cfg, s, i) for i, s in enumerate(starts)]
    out = []
    for i, r in enumerate(refs):
        out.append(ray.get(r))
        if progress:
            progress(i + 1, n, {"stage": "solve (ray)"})
    return out
