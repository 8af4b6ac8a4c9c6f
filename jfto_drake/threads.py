"""One compute thread for torch and numpy's BLAS while the planner works.

The planner's torch and BLAS calls are many small operations (batched IK, FK, the costs' gradients);
with several threads each, they spend their time synchronising, and on a machine whose cores are
busy they wait for each other: a first ``Planner.plan()`` on cup took 51-78 s with the default
threads and 22 s with one, on this project's 2-core machine under load (``docs/decisions.md``).
"""
from __future__ import annotations

from contextlib import contextmanager


@contextmanager
def one_thread():
    """Run the block with torch and BLAS on one thread; the caller's settings come back after it."""
    import torch
    from threadpoolctl import threadpool_limits

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(1):
            yield
    finally:
        torch.set_num_threads(before)
