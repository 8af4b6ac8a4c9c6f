"""``jfto bench`` (bench/harness.py, cli/cmd_bench.py): summaries in closed form, robust and
resumable runs, the CLI's files — with a stand-in for the planning job (no solver runs here)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from jfto_drake.bench import harness as B
from jfto_drake.bench import solver_comparison as SC


def _rep(task, method, solver, seed, dist, rot, logp, success=True, objective=None, history=None, solve_s=1.0,
         evals=100):
    return {"task": task, "method": method, "solver": solver, "seed": seed, "success": success,
            "metrics": {"avg_dist_diff_m": dist, "avg_rot_diff_rad": rot, "avg_log_density": logp},
            "objective": objective, "history": history or [],
            "timing": {"best_solve_s": solve_s, "cost_evaluations": evals}}


class FakeProblem:
    """Stands in for solver_comparison.run_problem: a record in closed form; raises for ``fail_tasks``."""

    def __init__(self, fail_tasks=()):
        self.calls, self.kwargs, self.fail_tasks = [], [], set(fail_tasks)

    def __call__(self, ctx, task, seed, **kw):
        self.calls.append((task, seed))
        self.kwargs.append(kw)
        if task in self.fail_tasks:
            raise RuntimeError(f"planted failure on {task}")
        per = {s: {"first_verified_s": 0.1, "best_within": {str(b): -1.0 for b in (0.1, 0.3, 1.0, 3.0)},
                   "t_solved_s": 0.2} for s in kw["solvers"]}
        return {"task": task, "seed": seed, "f_star": -1.0, "solved_target": -0.99, "solvers": per}


class FakeRunner:
    """Stands in for run_plan_job: writes report.json like it; raises for ``fail_tasks``."""

    def __init__(self, fail_tasks=()):
        self.calls, self.fail_tasks, self.jobs = [], set(fail_tasks), []

    def __call__(self, job, context_cache=None):
        from pathlib import Path

        self.calls.append((job.task, job.method, job.solver, job.seed))
        self.jobs.append(job)
        if job.task in self.fail_tasks:
            raise RuntimeError(f"planted failure on {job.task}")
        k = len(self.calls)
        rep = _rep(job.task, job.method, job.solver, job.seed, 0.01 * k, 0.1 * k, 5.0 + k, objective=-float(k))
        Path(job.out_dir).mkdir(parents=True, exist_ok=True)
        (Path(job.out_dir) / "report.json").write_text(json.dumps(rep))
        return rep


def test_table1_summary_in_closed_form():
    runs = [_rep("cup", "joint", "snopt", s, d, r, lp) for s, (d, r, lp) in
            enumerate([(0.01, 0.2, 7.0), (0.03, 0.4, 5.0)])]
    runs += [_rep("cup", "sequential", "snopt", 0, 0.02, 0.5, 1.0, success=False)]
    runs += [{"task": "cup", "method": "sequential", "solver": "snopt", "seed": 1, "success": False, "metrics": {},
              "error": "RuntimeError: boom"}]
    t = B.table1_summary(runs, tasks=("cup", "saw"))
    j, s = t["cup"]["joint"], t["cup"]["sequential"]
    assert j["avg_dist_diff_m"] == pytest.approx((0.02, 0.01, 2))
    assert j["avg_rot_diff_rad"] == pytest.approx((0.3, 0.1, 2))
    assert j["avg_log_density"] == pytest.approx((6.0, 1.0, 2))
    assert j["success_rate"] == 1.0 and s["success_rate"] == 0.0 and s["n_runs"] == 2
    assert s["errors"] == ["RuntimeError: boom"] and s["avg_rot_diff_rad"][2] == 1
    assert t["cup"]["joint_better_rot"] is True and t["cup"]["joint_better_logp"] is True
    assert t["cup"]["joint_dist_within_2cm"] is True
    # a task without finished runs compares nothing (None), it does not count as a loss
    assert t["saw"]["joint_better_rot"] is None and t["saw"]["joint_dist_within_2cm"] is None
    md = B.tables_markdown(t, None, None, {"cpu_count": 2})
    assert "| cup | joint | 0.0200 ± 0.0100 [0.015] |" in md
    assert "[-2.7326]" in md and "on rotation error on 1/1 tasks" in md and "(1 failed to run)" in md


def test_a_task_folder_runs_under_the_bench_output(tmp_path):
    """A task given as a folder (absolute path) has its runs under OUT/runs/table1 by the folder's
    name; joined as it is, the absolute path replaced OUT and the plans landed beside the task."""
    task = tmp_path / "tasks" / "mytask"
    task.mkdir(parents=True)
    out = tmp_path / "out"
    fake = FakeRunner()
    B.run_table1(B.BenchCfg(tasks=(str(task),), methods=("joint",), seeds=1, quick=True), out, runner=fake)
    assert Path(fake.jobs[0].out_dir) == out / "runs" / "table1" / "mytask-joint-snopt-0"
    assert (out / "runs" / "table1" / "mytask-joint-snopt-0" / "report.json").is_file()
    assert sorted(p.name for p in (tmp_path / "tasks").iterdir()) == ["mytask"] and not any(task.iterdir())


def test_runs_survive_failures_and_resume(tmp_path, monkeypatch):
    cfg = B.BenchCfg(tasks=("cup", "saw"), methods=("joint",), seeds=2, quick=True)
    fake = FakeRunner(fail_tasks={"saw"})
    runs = B.run_table1(cfg, tmp_path, runner=fake)
    assert len(runs) == 4 and len(fake.calls) == 4
    saw = [r for r in runs if r["task"] == "saw"]
    assert all(not r["success"] and "planted failure on saw" in r["error"] for r in saw)
    assert (tmp_path / "runs" / "table1" / "saw-joint-snopt-0" / "error.json").is_file()
    # rerun: the finished cup runs are reused, the failed saw runs are tried again
    fake2 = FakeRunner()
    runs2 = B.run_table1(cfg, tmp_path, runner=fake2)
    assert sorted(c[0] for c in fake2.calls) == ["saw", "saw"]
    cup = [r for r in runs2 if r["task"] == "cup"]
    assert all(r.get("resumed") for r in cup)
    assert [r["metrics"] for r in cup] == [r["metrics"] for r in runs if r["task"] == "cup"]
    assert not (tmp_path / "runs" / "table1" / "saw-joint-snopt-0" / "error.json").exists()
    # a changed setting (more starts) is a different job: nothing is reused
    fake3 = FakeRunner()
    B.run_table1(B.BenchCfg(tasks=("cup",), methods=("joint",), seeds=1, n_starts=3, quick=True), tmp_path,
                 runner=fake3)
    assert fake3.calls == [("cup", "joint", "snopt", 0)]
    # other code (the package's source hash): nothing is reused
    monkeypatch.setattr(B, "_CODE_HASH", ["0123456789abcdef"])
    fake5 = FakeRunner()
    B.run_table1(B.BenchCfg(tasks=("cup",), methods=("joint",), seeds=1, n_starts=3, quick=True), tmp_path,
                 runner=fake5)
    assert len(fake5.calls) == 1
    # resume off: everything runs again
    fake4 = FakeRunner()
    B.run_table1(B.BenchCfg(tasks=("cup",), methods=("joint",), seeds=1, n_starts=3, quick=True, resume=False),
                 tmp_path, runner=fake4)
    assert len(fake4.calls) == 1


def test_jobs_carry_the_settings():
    cfg = B.BenchCfg(tasks=("cup",), n_waypoints=21, parameterization="bspline", control_points=7, workers=2)
    j = B._job("cup", "o", "joint", "snopt", 1, cfg)
    assert j.problem.n_waypoints == 21 and j.planner.parameterization == "bspline"
    assert j.planner.bspline.n_control_points == 7 and j.planner.workers == 2 and j.seed == 1
    assert B._job("cup", "o", "joint", "adam", 0, cfg).planner.parameterization == "waypoints"
    q = B.BenchCfg.quick_cfg()
    assert (q.seeds, q.n_starts, q.n_waypoints, q.multimodal_inits, q.quick) == (1, 1, 17, 6, True)
    assert q.tasks == ("drill", "cup", "metertape") and q.solver_tasks == ("drill",)
    q = B.BenchCfg.quick_cfg(tasks=["saw", "cup"], seeds=2, n_starts=None)
    assert q.tasks == ("saw", "cup") and q.solver_tasks == ("saw",) and q.seeds == 2 and q.n_starts == 1
    from jfto_drake.errors import JftoError

    with pytest.raises(JftoError, match="seeds must be >= 1"):
        B.BenchCfg(seeds=0)


def test_multimodal_summary_counts():
    rows = [{"follows_demonstration": True, "in_collision": False, "success": True, "mode": 0},
            {"follows_demonstration": True, "in_collision": False, "success": False, "mode": 1},
            {"follows_demonstration": False, "in_collision": True, "success": False, "mode": 1},
            {"w": 0.3, "error": "RuntimeError: x"}]
    s = B.multimodal_summary(rows)
    assert s["in_mode_share"] == pytest.approx(2 / 3) and s["collision_share"] == pytest.approx(1 / 3)
    assert s["success_share"] == pytest.approx(1 / 3) and s["n"] == 3 and s["errors"] == ["RuntimeError: x"]
    assert s["in_mode_by_strategy"] == {"0": 1, "1": 1}


def test_cli_writes_tables_and_keeps_going(tmp_path, monkeypatch, capsys):
    """`jfto bench` with the planning job replaced: a failing task and a failing multimodality
    part are recorded in bench.json / tables.md, the command still succeeds."""
    import jfto_drake.planning.run as run_mod
    from jfto_drake.cli.main import main

    fake = FakeRunner(fail_tasks={"saw"})
    monkeypatch.setattr(run_mod, "run_plan_job", fake)
    problems = FakeProblem(fail_tasks={"saw"})
    monkeypatch.setattr(SC, "run_problem", problems)
    monkeypatch.setattr(B, "solver_context", lambda task, cfg, contexts: None)

    def broken_multimodality(*a, **k):
        raise RuntimeError("planted multimodality failure")

    monkeypatch.setattr(B, "run_multimodality", broken_multimodality)
    out = tmp_path / "bench"
    assert main(["bench", "--quick", "--tasks", "cup", "saw", "--solver-tasks", "cup", "saw", "--solvers", "snopt",
                 "adam", "--out", str(out)]) == 0
    doc = json.loads((out / "bench.json").read_text())
    assert len(doc["runs"]) == 2 * 2  # table I: 2 tasks x 2 methods
    assert [p["task"] for p in doc["solver_problems"]] == ["cup", "saw"] and problems.calls == [("cup", 0), ("saw", 0)]
    assert doc["table1"]["cup"]["joint"]["success_rate"] == 1.0
    assert doc["table1"]["saw"]["joint"]["errors"] and doc["solvers"]["errors"] == ["RuntimeError: planted failure on saw"]
    assert doc["solvers"]["n_problems"] == 1 and doc["solvers"]["first_verified"]["snopt"]["median_s"] == 0.1
    assert (out / "solver_profile.png").is_file() and problems.kwargs[0]["grasp_geometry"] == "never"
    assert problems.kwargs[0]["n_starts"] == 2 and problems.kwargs[0]["cap_s"] == 3.0  # the quick values
    assert "planted multimodality failure" in doc["multimodal"]["error"]
    assert doc["git_commit"] and "loadavg_end" in doc["machine"] and doc["config"]["n_waypoints"] == 17
    md = (out / "tables.md").read_text()
    assert "## Table I" in md and "## Solver comparison" in md and "not run: RuntimeError" in md
    assert "git commit" in md and "load average" in md
    n_calls = len(fake.calls)
    assert main(["bench", "--quick", "--tasks", "cup", "--solvers", "snopt", "adam", "--parts", "table1", "solvers",
                 "--out", str(out)]) == 0
    assert len(fake.calls) == n_calls and len(problems.calls) == 2  # all resumed
    doc = json.loads((out / "bench.json").read_text())
    assert doc["runs"][0]["resumed"] is True and doc["solver_problems"][0]["resumed"] is True
    capsys.readouterr()


def test_path_deviation_closed_forms():
    """Two parallel segments 3 cm apart: 0.03 m; the same segment traced at another speed: at most
    half the coarser densified step; a path that stops half-way: half the segment's length."""
    t = np.linspace(0.0, 1.0, 17)[:, None]
    line = t * [0.4, 0.0, 0.0]
    assert B.path_deviation(line, (line + [0.0, 0.03, 0.0])[None])[0] == pytest.approx(0.03, abs=1e-12)
    slow = (t ** 2) * [0.4, 0.0, 0.0]                       # same points in space, other timing
    step = np.linalg.norm(np.diff(slow, axis=0), axis=1).max() / 8   # the coarser path's densified step
    assert B.path_deviation(line, slow[None])[0] <= 0.5 * step + 1e-12
    assert np.linalg.norm(line - slow, axis=1).max() > 0.09  # at equal phases they are 10 cm apart
    half = t * [0.2, 0.0, 0.0]
    assert B.path_deviation(line, half[None])[0] == pytest.approx(0.2, abs=1e-12)


def test_mode_classification_on_the_demonstrations():
    """Each demonstration of metertape_multimodal (on the planner's phase grid) is classified into
    its own labelled mode; a blend half-way between the two strategies is in none; the
    obstacle box is the scene's 5 cm fixture and only a path through it is flagged."""
    from types import SimpleNamespace

    from jfto_drake.data.demoset_io import load_demoset
    from jfto_drake.data.registry import resolve_task

    ds = load_demoset(resolve_task("metertape_multimodal"))
    D = ds.resample(17)
    ctx = SimpleNamespace(demos=ds, X_WO_demos=D)
    labels = B.demo_mode_labels(ctx, (0, len(D) - 1))
    assert sorted(set(labels)) == ["behind", "front"]
    P = D[:, :, :3, 3]
    for i in range(len(D)):
        c = B.classify_mode(P[i], P, labels, 0.05)
        assert c["mode"] == labels[i] and c["max_dev_m"] == 0.0
        # without itself: still the own mode (the other demos of its strategy trace paths within the
        # tube; at equal phases a person's timing puts some 5-9 cm from every other one)
        others = np.delete(np.arange(len(D)), i)
        assert B.classify_mode(P[i], P[others], [labels[j] for j in others], 0.05)["mode"] == labels[i]
    a, b = labels.index("front"), labels.index("behind")
    mid = 0.5 * (P[a] + P[b])
    assert B.classify_mode(mid, P, labels, 0.05)["mode"] is None
    box = B.obstacle_box("metertape_multimodal")
    assert box == pytest.approx(np.array([[0.305, -0.025, 0.0], [0.355, 0.025, 0.22]]))
    assert not any(B.path_through_box(P[i], box) for i in range(len(D)))
    # a straight segment through the box's centre at mid height, its two waypoints outside the box
    assert B.path_through_box(np.array([[0.33, -0.2, 0.1], [0.33, 0.2, 0.1]]), box)
    assert not B.path_through_box(np.array([[0.33, -0.2, 0.25], [0.33, 0.2, 0.25]]), box)
    with pytest.raises(ValueError, match="one grid"):
        B.classify_mode(P[0][:5], P, labels, 0.05)


def test_multimodal_summary_uses_the_mode_fields():
    rows = [{"in_mode": True, "mode_label": "front", "follows_demonstration": False, "through_obstacle": False,
             "in_collision": False, "success": True},
            {"in_mode": False, "mode_label": None, "follows_demonstration": True, "through_obstacle": True,
             "in_collision": True, "success": False}]
    s = B.multimodal_summary(rows)
    assert s["in_mode_share"] == 0.5 and s["through_obstacle_share"] == 0.5 and s["in_mode_by_strategy"] == {"front": 1}


def test_multimodal_summary_per_strategy_shares_and_starts():
    rows = [{"in_mode": True, "mode_label": "front", "start_mode": None, "in_collision": False, "success": True},
            {"in_mode": True, "mode_label": "behind", "start_mode": None, "in_collision": True, "success": False},
            {"in_mode": True, "mode_label": "front", "start_mode": "front", "in_collision": False, "success": True},
            {"in_mode": False, "mode_label": None, "start_mode": None, "in_collision": True, "success": False}]
    s = B.multimodal_summary(rows)
    assert s["in_mode_share"] == 0.75 and s["in_mode_share_by_strategy"] == {"front": 0.5, "behind": 0.25}
    assert s["started_in_mode"] == 1 and s["collision_share"] == 0.5
    md = B.tables_markdown(None, None, {"task": "t", "methods": {"joint": {**s, "plans": rows},
                                                               "distance": {**s, "plans": rows}}}, {})
    assert "| flow (JFTO) | 0.75 |" in md and "| 4/4 | 1 |" in md


def test_multimodal_blends_in_the_default_range_start_outside_every_mode():
    """The study's initialisations blend the two demonstrations farthest apart mid-way with
    w ~ U(MULTIMODAL_W_RANGE): on metertape_multimodal every such blend (object path, before IK
    and noise) is outside the 5 cm tube of every demonstration, while blends at w = 0.05 / 0.95
    are inside one (so the default range is the honest test of mode seeking)."""
    from types import SimpleNamespace

    from jfto_drake.data.demoset_io import load_demoset
    from jfto_drake.data.registry import resolve_task

    ds = load_demoset(resolve_task("metertape_multimodal"))
    D = ds.resample(17)
    labels = B.demo_mode_labels(SimpleNamespace(demos=ds, X_WO_demos=D), (0, 1))
    P = D[:, :, :3, 3]
    mid = D.shape[1] // 2
    dd = np.linalg.norm(P[:, None, mid] - P[None, :, mid], axis=-1)
    a, b = np.unravel_index(np.argmax(dd), dd.shape)
    assert {labels[a], labels[b]} == {"front", "behind"}
    lo, hi = B.MULTIMODAL_W_RANGE
    for w in np.linspace(lo, hi, 21):
        c = B.classify_mode((1 - w) * P[a] + w * P[b], P, labels, 0.05)
        assert c["mode"] is None and c["max_dev_m"] > 0.04
    for w, m in ((0.05, labels[a]), (0.95, labels[b])):
        assert B.classify_mode((1 - w) * P[a] + w * P[b], P, labels, 0.05)["mode"] == m


def test_multimodal_study_settings_and_their_validation(tmp_path, monkeypatch):
    """The study's own configs (density, SNOPT step limit, init range and noise) and the CLI
    options that reach them."""
    from jfto_drake.errors import JftoError
    from jfto_drake.task_models import ModelCfg, cache_key

    q = B.multimodal_model_cfg(True)
    assert q.density == B.MULTIMODAL_QUICK_DENSITY and q.grasp == ModelCfg.quick().grasp
    assert q.density["n_iters"] > ModelCfg.quick().density["n_iters"]
    # its own model cache entry (the quick models of the other benchmark parts are untouched)
    assert cache_key("data/tasks/metertape_multimodal", q) != cache_key("data/tasks/metertape_multimodal",
                                                                        ModelCfg.quick())
    assert B.multimodal_model_cfg(False) == ModelCfg()
    cfg = B.BenchCfg.quick_cfg()
    pc = B.multimodal_problem_cfg(cfg)
    assert pc.n_waypoints == 17 and pc.objective.smooth_weight == B.MULTIMODAL_SMOOTH_WEIGHT
    assert pc.objective.alpha == 0.5 and pc.objective.gamma == 1.0  # the rest stays the paper's
    for method in ("joint", "distance"):
        pl = B.multimodal_planner_cfg(method, cfg)
        assert pl.method == method and pl.n_starts == 1 and pl.solver == "snopt"
        assert pl.snopt.major_step_limit == B.MULTIMODAL_MAJOR_STEP_LIMIT
        assert pl.snopt.options().options["SNOPT"]["Major step limit"] == B.MULTIMODAL_MAJOR_STEP_LIMIT
        assert pl.snopt.options().options["SNOPT"]["Major iterations limit"] == B.MULTIMODAL_MAJOR_ITERATIONS
    assert cfg.multimodal_w_range == B.MULTIMODAL_W_RANGE and cfg.multimodal_noise_rad == B.MULTIMODAL_NOISE_RAD
    with pytest.raises(JftoError, match="multimodal_w_range"):
        B.BenchCfg(multimodal_w_range=(0.7, 0.3))
    with pytest.raises(JftoError, match="multimodal_noise_rad"):
        B.BenchCfg(multimodal_noise_rad=-0.1)
    from jfto_drake.cli.main import main

    seen = {}

    def fake_multimodality(cfg, out, progress=None, contexts=None):
        seen["cfg"] = cfg
        raise RuntimeError("stop here")

    monkeypatch.setattr(B, "run_multimodality", fake_multimodality)
    assert main(["bench", "--quick", "--parts", "multimodal", "--inits", "3", "--inits-w-range", "0.4", "0.6",
                 "--inits-noise", "0", "--out", str(tmp_path / "b")]) == 0
    c = seen["cfg"]
    assert c.multimodal_inits == 3 and c.multimodal_w_range == (0.4, 0.6) and c.multimodal_noise_rad == 0.0


def test_solver_comparison_solves_one_problem_for_every_solver(tmp_path):
    """One pass (no retry) in the solver comparison, every problem from the bench's settings; a
    problem that raises is recorded; Table I keeps the planner's default."""
    from jfto_drake.errors import JftoError

    cfg = B.BenchCfg(tasks=("cup", "saw"), solvers=("snopt", "adam"), seeds=2, solver_starts=3, solver_cap_s=2.5)
    fake = FakeProblem(fail_tasks={"saw"})
    recs = B.run_solver_comparison(cfg, tmp_path, contexts={}, run_problem=fake)
    assert fake.calls == [("cup", 0), ("cup", 1), ("saw", 0), ("saw", 1)]
    assert {(k["grasp_geometry"], k["n_starts"], k["cap_s"], k["solvers"]) for k in fake.kwargs} == \
        {("never", 3, 2.5, ("snopt", "adam"))}
    assert [bool(r.get("error")) for r in recs] == [False, False, True, True]
    assert B._job("cup", tmp_path, "joint", "snopt", 0, cfg).planner.grasp_geometry == "retry"
    with pytest.raises(JftoError, match="solver_grasp_geometry"):
        B.BenchCfg(solver_grasp_geometry="retry")
    with pytest.raises(JftoError, match="solver_cap_s"):
        B.BenchCfg(solver_cap_s=0.0)
