"""``PlannerCfg.grasp_geometry``: "retry" plans without the smooth grasp tests first and again with them
only when the geometric grasp check rejected the first pass's plans."""
from __future__ import annotations

from types import SimpleNamespace

import pytest

from jfto_drake.planning import planner as PL
from jfto_drake.planning.planner import PlannerCfg, PlannerConfigError
from jfto_drake.planning.verify import Verification


def _result(success: bool, failures: list[str], t: float, seat: float = 0.5, tilt: float = 1.0):
    v = Verification(success=success, joint_limit_violation_rad=0.0, max_velocity_ratio=0.5, min_clearance_m=0.01,
                     in_collision=False, self_collision=False, collision_where="", grasp_feasibility=0.9,
                     failures=failures, grasp_seat_rotation_deg=seat, grasp_flush_tilt_deg=tilt)
    c = SimpleNamespace(verification=v)
    return SimpleNamespace(success=success, candidates=[c], best=c,
                           timing={"total_s": t, "starts_s": t / 4, "solve_s": t / 2, "verify_s": 0.1,
                                   "cost_evaluations": 10})


class _FakePasses:
    """``plan_passes`` with a fake pass: records each pass's ``grasp_geometry`` and returns the queued results."""

    def __init__(self):
        self.calls, self.queue = [], []
        self.ctx = SimpleNamespace(grasp_geometry=lambda: object())

    def run_pass(self, cfg):
        self.calls.append(cfg.grasp_geometry)
        return self.queue.pop(0)

    def plan(self, cfg):
        return PL.plan_passes(self.run_pass, self.ctx, cfg)


@pytest.fixture
def fake():
    f = _FakePasses()
    return f, f.calls, f.queue


GEOM = "grasp rejected by the geometric check: failed off_centre (centre 0.0061 m)"


def test_retry_skips_the_second_pass_when_the_first_verifies(fake):
    planner, calls, queue = fake
    queue.append(_result(True, [], 2.0))
    r = planner.plan(PlannerCfg())
    assert calls == ["never"]
    assert [p["grasp_geometry"] for p in r.timing["passes"]] == [False]


def test_retry_runs_the_second_pass_only_after_a_geometric_rejection(fake):
    planner, calls, queue = fake
    queue += [_result(False, ["collision: min clearance -0.01 m at link6"], 2.0)]
    r = planner.plan(PlannerCfg())
    assert calls == ["never"] and not r.success          # a collision is not what the grasp tests fix
    queue += [_result(False, [GEOM], 2.0), _result(True, [], 3.0)]
    r = planner.plan(PlannerCfg())
    assert calls[1:] == ["never", "always"] and r.success
    assert [(p["grasp_geometry"], p["success"]) for p in r.timing["passes"]] == [(False, False), (True, True)]
    assert r.timing["solve_s"] == pytest.approx(1.0 + 1.5) and r.timing["cost_evaluations"] == 20


def test_always_and_never_run_one_pass_and_bad_modes_are_refused(fake):
    planner, calls, queue = fake
    queue += [_result(False, [GEOM], 1.0), _result(False, [GEOM], 1.0)]
    planner.plan(PlannerCfg(grasp_geometry="always"))
    planner.plan(PlannerCfg(grasp_geometry="never"))
    assert calls == ["always", "never"]
    with pytest.raises(PlannerConfigError, match="grasp_geometry must be one of"):
        PlannerCfg(grasp_geometry="sometimes")


def test_never_leaves_the_grasp_geometry_constraint_out():
    class Ctx:
        def grasp_geometry(self):
            raise AssertionError("asked for the grasp tests under 'never'")

    assert PL._grasp_geometry(Ctx(), PlannerCfg(grasp_geometry="never")) is None


def test_retry_plans_again_when_the_first_grasp_is_not_flush_and_keeps_a_verified_plan(fake):
    planner, calls, queue = fake
    first = _result(True, [], 2.0, seat=10.0, tilt=90.0)         # verified, but closing turns it 10 deg
    second = _result(True, [], 3.0)
    queue += [first, second]
    r = planner.plan(PlannerCfg())
    assert calls == ["never", "always"] and r is second
    assert "seats the object by 10.0 deg (> 3)" in r.timing["passes"][0]["unflush"]
    assert "tilts 90.0 deg" in r.timing["passes"][0]["unflush"] and r.timing["passes"][1]["kept"]
    # the second pass does not verify: the first pass's verified plan stays
    first, second = _result(True, [], 2.0, tilt=12.0), _result(False, [GEOM], 3.0)
    queue += [first, second]
    r = planner.plan(PlannerCfg())
    assert r is first and r.success and not r.timing["passes"][1]["kept"]
    # within the tolerances (and unmeasured: NaN) the first pass is kept
    queue += [_result(True, [], 2.0, seat=2.9, tilt=9.9), _result(True, [], 2.0, seat=float("nan"), tilt=float("nan"))]
    planner.plan(PlannerCfg())
    planner.plan(PlannerCfg())
    assert calls[4:] == ["never", "never"]
