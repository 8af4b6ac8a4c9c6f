"""The multi-start sweep on Ray (planning/ray_runner.py) against a local Ray instance.

Ray is the optional extra ``jfto-drake[ray]``; CI installs it (``.ci/run``), so the
comparison with the in-process result runs there. Without Ray it skips and says how to
install it.
"""
from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from jfto_drake.planning.planner import PlannerCfg

from test_planning_pipeline import _starts, toy_context_factory


def test_missing_ray_is_a_clear_error(monkeypatch):
    from jfto_drake.errors import JftoError
    from jfto_drake.planning.ray_runner import solve_on_ray

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(JftoError, match=r"pip install 'jfto-drake\[ray\]'"):
        solve_on_ray("local", toy_context_factory, PlannerCfg(), [])


@pytest.mark.slow
def test_ray_gives_the_serial_result():
    """Two starts on a local Ray instance (2 actors) == the same starts solved in-process."""
    from jfto_drake.planning.planner import _solve_all

    try:
        import ray
    except ImportError:
        pytest.skip("ray is not installed: pip install 'jfto-drake[ray]' (CI installs it in .ci/run)")
    from test_planning_pipeline import make_toy_context

    ctx, q_star, X_OG_true = make_toy_context()
    starts = _starts(q_star, X_OG_true, 2)
    serial = _solve_all(ctx, PlannerCfg(n_starts=2, workers=1), starts, None, None)
    tests_dir = os.path.dirname(os.path.abspath(__file__))
    # the actors import the toy context factory from this directory
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": tests_dir + os.pathsep + os.environ.get("PYTHONPATH", "")}})
    try:
        seen = []
        on_ray = _solve_all(ctx, PlannerCfg(n_starts=2, ray_address="local"), starts, toy_context_factory,
                            lambda done, total, info: seen.append((done, total, info["stage"])))
        assert ray.cluster_resources().get("CPU") == 2
    finally:
        ray.shutdown()
    assert seen == [(1, 2, "solve (ray)"), (2, 2, "solve (ray)")]
    assert [c.start_index for c in on_ray] == [0, 1]
    for a, b in zip(serial, on_ray):
        np.testing.assert_allclose(a.q, b.q, atol=1e-9)
        assert a.objective == pytest.approx(b.objective, rel=1e-9)
        assert a.evaluations == b.evaluations
