"""``jfto plan``'s progress lines: named steps with times and an estimate of the whole run,
and one bar per stage counting that stage alone (a fake stage sequence, nothing trained)."""
from __future__ import annotations

import io
import os


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _density_fit(bars, clock, n_flow=2500, n_fast=4000, s_flow=0.01, s_fast=0.02):
    """The callbacks of FlowDensity.fit: flow matching, then distillation counting on from
    n_flow + 1 of the whole fit, every 50 iterations (as density/flow.py and fast.py)."""
    total = n_flow + n_fast
    for it in range(n_flow):
        clock.t += s_flow
        if it % 50 == 0 or it == n_flow - 1:
            bars(it + 1, total, {"stage": "flow matching", "stage_done": it + 1, "stage_total": n_flow})
    for it in range(n_fast):
        clock.t += s_fast
        if it % 50 == 0 or it == n_fast - 1:
            bars(n_flow + it + 1, total, {"stage": "distillation", "stage_done": it + 1, "stage_total": n_fast})


def test_stage_bars_name_the_steps_time_them_and_estimate_the_whole():
    from jfto_drake.cli._common import PLAN_STEPS, StageBars

    clock, out = FakeClock(), io.StringIO()
    # expected: density 100 s, grasp model 50 s, planning 30 s (3.0 min)
    bars = StageBars(PLAN_STEPS, [100.0, 50.0, 30.0], file=out, clock=clock)
    bars.begin()
    _density_fit(bars, clock)                          # 25 s of flow matching, 80 s of distillation
    bars(0, 0, {"stage": "grasp dataset"})
    clock.t += 40.0
    for e in range(1, 11):                             # 10 epochs of 1 s
        clock.t += 1.0
        bars(e, 10, {"loss": 0.1})
    bars(0, 0, {"stage": "grasp candidates"})
    clock.t += 5.0
    for i in range(1, 5):                              # 4 solves of 10 s
        clock.t += 10.0
        bars(i, 4, {"stage": "solve"})
    ends = {st: (b.n, b.total) for st, b in bars._bars.items()}
    bars.close()
    lines = out.getvalue().splitlines()
    # each stage's bar counts its own iterations: distillation runs 1..4000 of 4000, not 2501..6500
    # of the fit (a bar born at 2501 showed 2e8 it/s)
    assert ends["flow matching"] == (2500, 2500) and ends["distillation"] == (4000, 4000)
    assert ends["train"] == (10, 10) and ends["solve"] == (4, 4)
    assert lines == [
        "[  0.0 s] 3 steps: training the density, training the grasp model, planning; about 3.0 min in all, "
        "an estimate",
        "[  0.0 s] training the density (1 of 3) ... (about 3.0 min left in all, an estimate)",
        # 250 iterations in 2.5 s: the fit's other 6249 in 62 s; the density then runs at 0.65 of
        # its expected 100 s, so the other steps' 80 s become 52 s: 114 s
        "[  2.5 s]   flow matching: 251/2500 after 2.5 s of training the density, which needs about 62 s "
        "more at this rate, the whole run about 1.9 min",
        # distillation's own rate, 0.02 s an iteration: 3599 more in 72 s
        "[ 33.0 s]   distillation: 401/4000 after 33.0 s of training the density, which needs about 72 s "
        "more at this rate, the whole run about 2.6 min",
        "[105.0 s] training the density: done in 105.0 s",
        # 105 s for an expected 100: the remaining 80 s scale by 1.05
        "[105.0 s] training the grasp model (2 of 3) ... (about 84 s left in all, an estimate)",
        "[149.0 s]   train: 4/10 after 44.0 s of training the grasp model, which needs about 6 s more at "
        "this rate, the whole run about 37 s",
        "[155.0 s] training the grasp model: done in 50.0 s",
        "[155.0 s] planning (3 of 3) ... (about 31 s left in all, an estimate)",
        "[180.0 s]   solve: 2/4 after 25.0 s of planning, which needs about 20 s more at this rate, "
        "the whole run about 20 s",
        "[200.0 s] planning: done in 45.0 s",
    ]


def test_stage_bars_skip_cached_steps_and_say_nothing_without_steps():
    from jfto_drake.cli._common import PLAN_STEPS, StageBars

    clock, out = FakeClock(), io.StringIO()
    clock.t = 1.5                                        # the task check ran first
    bars = StageBars(PLAN_STEPS, [0.0, 0.0, 60.0], file=out, clock=clock, t0=0.0)   # both models cached
    bars.begin("the models are in the cache")
    bars(0, 0, {"stage": "grasp candidates"})
    clock.t += 30.0
    bars.close()
    assert out.getvalue().splitlines() == [
        "[  1.5 s] 1 step: planning; about 60 s in all, an estimate; the models are in the cache",
        "[  1.5 s] planning (3 of 3) ... (about 60 s left in all, an estimate)",
        "[ 31.5 s] planning: done in 30.0 s"]
    quiet = io.StringIO()
    plain = StageBars(file=quiet, clock=clock)          # ``jfto bench``: bars only, no step lines
    plain(3, 10, {"stage": "table I"})
    assert plain._bars["table I"].n == 3
    plain.close()
    assert quiet.getvalue() == ""


def test_expected_steps_skip_the_models_the_cache_holds(tmp_path):
    """A first run expects both trainings; with the density's cache entry only the grasp
    model's; with both only planning (4 initial guesses at the typical 5 s each)."""
    from jfto_drake.cli.cmd_plan import TYPICAL_STEP_S, expected_step_s
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.task_models import ModelCfg, cache_key, grasp_cache_key, models_to_train

    cfg, task = ModelCfg.quick(), resolve_task("cup")
    assert models_to_train(task, cfg, tmp_path) == ["density", "grasp"]
    q = TYPICAL_STEP_S["quick"]
    # both to train: on two or more cores the grasp model trains beside the density
    two = q["grasp"] - q["density"] if (os.cpu_count() or 1) >= 2 else q["grasp"]
    assert expected_step_s("cup", cfg, tmp_path, 4) == [q["density"], two, 20.0]
    d = tmp_path / cache_key(task, cfg)
    (d / "density").mkdir(parents=True)
    (d / "key.json").write_text("{}")
    assert models_to_train(task, cfg, tmp_path) == ["grasp"]
    assert expected_step_s("cup", cfg, tmp_path, 1) == [0.0, q["grasp"], 5.0]   # the grasp fit alone
    (d / grasp_cache_key(cfg)).mkdir()
    (d / grasp_cache_key(cfg) / "key.json").write_text("{}")
    assert models_to_train(task, cfg, tmp_path) == []
    assert expected_step_s("cup", cfg, tmp_path, 2) == [0.0, 0.0, 10.0]
    dft = TYPICAL_STEP_S["default"]
    assert expected_step_s("cup", ModelCfg(), tmp_path, 4)[0] == dft["density"]
    assert expected_step_s(str(tmp_path / "no_such_task"), cfg, tmp_path, 4) == [None, None, None]


def test_a_stage_with_its_own_estimate_says_it_once_known():
    """The grasp model's fit reports its own time left (``left_s``: None until a mining round has
    been timed); the bars say it once it is known, never an epoch-rate estimate instead."""
    from jfto_drake.cli._common import PLAN_STEPS, StageBars

    clock, out = FakeClock(), io.StringIO()
    bars = StageBars(PLAN_STEPS, [0.0, 60.0, 30.0], file=out, clock=clock)   # the density cached
    bars(0, 0, {"stage": "grasp dataset"})
    for e, left in ((1, None), (2, None), (3, 40.0), (4, 30.0)):
        clock.t += 10.0
        bars(e, 10, {"loss": 0.1, "left_s": left})
    bars.close()
    assert out.getvalue().splitlines() == [
        "[  0.0 s] training the grasp model (2 of 3) ... (about 1.5 min left in all, an estimate)",
        # 30 s run and 40 s to go: the step takes 70 s of its expected 60, planning 30 s x 7/6
        "[ 30.0 s]   train: 3/10 after 30.0 s of training the grasp model, which needs about 40 s more "
        "by its own estimate, the whole run about 75 s",
        "[ 40.0 s] training the grasp model: done in 40.0 s"]
