"""``jfto plan`` end to end on a benchmark task (real robot, density, grasp, collision)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture(scope="module")
def drill_dir(tmp_path_factory):
    from jfto_drake.data.tasks.generate import generate_task

    d = tmp_path_factory.mktemp("tasks") / "drill"
    generate_task("drill", seed=0).save(d)
    return d


@pytest.mark.slow
def test_jfto_plan_whole_job_and_independent_verification(drill_dir, tmp_path):
    """The whole job runs, writes its files, and its verdict matches an independent re-check.

    With this test's small models a plan on this task does not always verify, so ``success``
    itself is not asserted; what is asserted is that the report is exactly what the
    independent checks say.
    """
    from jfto_drake.cli.main import main
    from jfto_drake.robot import Piper

    out, cache = tmp_path / "out", tmp_path / "cache"
    argv = ["plan", "--task", str(drill_dir), "--quick", "--starts", "2", "--workers", "1", "--waypoints", "17",
            "--cache", str(cache), "--out", str(out)]
    assert main(argv) == 0
    rep = json.loads((out / "report.json").read_text())
    v = rep["verification"]
    assert rep["success"] == (v["failures"] == [])
    z = np.load(out / "plan.npz")
    assert z["q"].shape == (17, 6) and z["X_WO"].shape == (17, 4, 4) and z["X_OG"].shape == (4, 4)
    # re-check joint limits, velocity limits and the executed object from plan.npz alone
    piper = Piper()
    q = z["q"]
    jl = max(0.0, float(np.max(piper.q_lower - q)), float(np.max(q - piper.q_upper)))
    assert v["joint_limit_violation_rad"] == pytest.approx(jl, abs=1e-12)
    dt = float(z["t_s"][1] - z["t_s"][0])
    vr = float(np.max(np.abs(np.diff(q, axis=0)) / (dt * piper.v_max)))
    assert v["max_velocity_ratio"] == pytest.approx(vr, rel=1e-9)
    assert (vr <= 1.001) == (not any("velocity" in f for f in v["failures"]))
    X_WG = piper.X_WG_batch(q)
    np.testing.assert_allclose(X_WG @ np.linalg.inv(z["X_OG"]), z["X_WO"], atol=1e-9)
    assert (v["grasp_feasibility"] >= 0.5) == (not any("rejected by the classifier" in f for f in v["failures"]))
    assert v["in_collision"] == any("collision" in f for f in v["failures"])
    # the geometric grasp check and the grasp-to-object distance, recomputed from plan.npz
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.grasp import check_grasp, gripper_dims
    from jfto_drake.grasp.cloud import mesh_points_normals
    from jfto_drake.sim.plan_io import load_plan

    demos = DemoSet.load(drill_dir)
    P, N = mesh_points_normals(*demos.object_mesh, 5000)
    assert v["grasp_valid"] == bool(check_grasp(z["X_OG"], P, gripper_dims(piper.gripper), normals_O=N).valid[0])
    assert v["grasp_valid"] == (not any("geometric check" in f for f in v["failures"]))
    d = np.linalg.norm(P - z["X_OG"][:3, 3], axis=1).min()
    assert rep["metrics"]["grasp_to_object_m"] == pytest.approx(d, abs=1e-12)
    assert rep["task_dir"] == str(drill_dir.resolve())
    assert z["phase"].shape == (17,) and z["phase"][0] == 0.0 and z["phase"][-1] == 1.0
    assert 0.0 < float(z["opening"]) <= 2 * piper.finger_travel + 1e-9
    pd = load_plan(out)  # what `jfto simulate` reads
    np.testing.assert_array_equal(pd.q, q)
    assert pd.opening == pytest.approx(float(z["opening"])) and pd.phase.shape == (17,)
    for k in ("avg_dist_diff_m", "avg_rot_diff_rad", "avg_log_density", "min_clearance_m"):
        assert rep["metrics"][k] is not None and np.isfinite(rep["metrics"][k])
    assert (out / "scene.html").stat().st_size > 10_000
    # the density's training kernel, chosen from the data, is the checkpoint's record
    meta = json.loads((Path(rep["model_cache"]) / "density" / "density.json").read_text())
    assert rep["density_smoothing"] == meta["smoothing"] and rep["density_smoothing"]["mode"] == "chosen"
    assert all(0 < s < 0.05 for s in rep["density_smoothing"]["std_t_m"]), rep["density_smoothing"]
    # the second run loads the cached models instead of training them
    assert main(argv[:-1] + [str(tmp_path / "out2")]) == 0
    rep2 = json.loads((tmp_path / "out2" / "report.json").read_text())
    assert rep["timing"]["models_trained"] is True and rep2["timing"]["models_trained"] is False
    # the stages of loading: trained the first time, loaded the second
    assert {"density", "field", "context"} <= set(rep["timing"]["load_stages_s"]), rep["timing"]
    assert "density" not in rep2["timing"]["load_stages_s"] and "context" in rep2["timing"]["load_stages_s"]


def test_jfto_plan_bad_task_is_a_clear_error(tmp_path, capsys):
    from jfto_drake.cli.main import main

    assert main(["plan", "--task", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
    assert "nope" in capsys.readouterr().err


def test_jfto_plan_iterations_sets_the_solver_limits_and_rejects_zero(tmp_path, capsys, monkeypatch):
    """``--iterations N`` reaches SNOPT's major and IPOPT's iteration limits; 0 is a clear error
    before anything is trained or written."""
    from _fake_planner import fake_planner
    from jfto_drake.cli.main import main

    seen = {}

    def fake_init(task, kw):
        seen["snopt"], seen["ipopt"] = kw["planner_cfg"].snopt.major_iterations_limit, kw["planner_cfg"].ipopt.max_iter
        raise FileNotFoundError("stop here")

    fake_planner(monkeypatch, fake_init)
    assert main(["plan", "--task", "cup", "--out", str(tmp_path / "o"), "--iterations", "0"]) == 2
    assert "--iterations must be a positive number" in capsys.readouterr().err
    assert main(["plan", "--task", "cup", "--out", str(tmp_path / "o"), "--iterations", "300"]) == 2
    assert seen == {"snopt": 300, "ipopt": 300}
    from jfto_drake.planning.solvers import SnoptCfg

    assert SnoptCfg().major_iterations_limit == 50 and not (tmp_path / "o").exists()


def test_jfto_plan_summary_prints_missing_metrics_as_na(tmp_path, capsys, monkeypatch):
    """A failed plan whose report lacks some metrics (None in report.json: no verified clearance,
    no grasp distance) prints them as n/a instead of raising from the summary's formatting."""
    from _fake_planner import fake_planner
    from jfto_drake.cli.main import main

    rep = {"task": "drill", "method": "joint", "solver": "nlopt", "seed": 0, "success": False,
           "solver_status": "nlopt status 0; non-finite solution: the initial guess is returned",
           "verification": {"failures": ["the solver returned non-finite joints"], "grasp_valid": False},
           "unreachable_phases": [],
           "metrics": {"avg_dist_diff_m": 0.0004, "avg_rot_diff_rad": 0.0064, "avg_log_density": 20.9,
                       "grasp_feasibility": 0.0, "grasp_to_object_m": None, "min_clearance_m": None},
           "timing": {"total_s": 1.0, "solve_s": 0.5, "cost_evaluations": 3}}
    fake_planner(monkeypatch, report=rep)
    from jfto_drake.cli.cmd_plan import EXIT_NO_PLAN

    assert main(["plan", "--task", "drill", "--out", str(tmp_path / "o"), "--no-html"]) == EXIT_NO_PLAN == 1
    out = capsys.readouterr().out
    assert "success False" in out and "non-finite joints" in out
    assert "grasp-to-object n/a m" in out and "min clearance n/a m" in out and "avg dist 0.0004 m" in out


def test_jfto_plan_grasp_geometry_reaches_the_planner_and_bad_values_are_refused(tmp_path, capsys, monkeypatch):
    from _fake_planner import fake_planner
    from jfto_drake.cli.main import main

    seen = []

    def fake_init(task, kw):
        seen.append(kw["planner_cfg"].grasp_geometry)
        raise FileNotFoundError("stop here")

    fake_planner(monkeypatch, fake_init)
    for mode in ("never", "always"):
        assert main(["plan", "--task", "cup", "--out", str(tmp_path / "o"), "--grasp-geometry", mode]) == 2
    assert main(["plan", "--task", "cup", "--out", str(tmp_path / "o")]) == 2
    assert seen == ["never", "always", "retry"]
    with pytest.raises(SystemExit):
        main(["plan", "--task", "cup", "--out", str(tmp_path / "o"), "--grasp-geometry", "sometimes"])
    assert "invalid choice" in capsys.readouterr().err


def test_jfto_plan_and_bench_pass_the_sequential_grasp_ranking_and_target(tmp_path, monkeypatch):
    from _fake_planner import fake_planner
    from jfto_drake.cli.main import main
    from jfto_drake.bench import harness as B
    from jfto_drake.planning.planner import PlannerCfg

    seen = []

    def fake_init(task, kw):
        assert kw["method"] == "sequential"
        seen.append((kw["planner_cfg"].sequential_grasp, kw["planner_cfg"].sequential_target))
        raise FileNotFoundError("stop here")

    fake_planner(monkeypatch, fake_init)
    args = ["plan", "--task", "cup", "--method", "sequential", "--out", str(tmp_path / "o")]
    assert main(args + ["--sequential-grasp", "trajectory"]) == 2
    assert main(args) == 2
    assert main(args + ["--sequential-target", "reference"]) == 2
    default_target = PlannerCfg().sequential_target
    assert seen == [("trajectory", default_target), ("t0", default_target), ("t0", "reference")]
    job = B._job("cup", tmp_path / "j", "sequential", "snopt", 0,
                 B.BenchCfg(sequential_grasp="trajectory", sequential_target="reference"))
    assert (job.planner.sequential_grasp, job.planner.sequential_target) == ("trajectory", "reference")
    job = B._job("cup", tmp_path / "j", "sequential", "snopt", 0, B.BenchCfg())
    assert (job.planner.sequential_grasp, job.planner.sequential_target) == ("t0", default_target)


def _report(**metrics):
    m = {"avg_dist_diff_m": 0.0066, "avg_rot_diff_rad": 0.0846, "avg_log_density": 19.917,
         "closest_demonstration": 3, "follows_demonstration": False, "max_dist_diff_m": 0.0821,
         "follow_tube_m": 0.05, "grasp_feasibility": 0.999, "grasp_to_object_m": 0.016,
         "min_clearance_m": 0.0, "clearance_capped_m": 0.02,
         "min_clearance_at": {"bodies": ["scene", "carried_object"], "waypoint": 0.4, "distance_m": 0.0},
         "min_clearance_excl_rest_m": 0.0123,
         "min_clearance_excl_rest_at": {"bodies": ["scene", "link6"], "waypoint": 17.2, "distance_m": 0.0123}}
    m.update(metrics)
    return {"task": "cup", "method": "joint", "solver": "snopt", "seed": 0, "success": True,
            "solver_status": "limit", "verification": {"failures": [], "grasp_valid": True},
            "unreachable_phases": [], "metrics": m,
            "timing": {"total_s": 12.5, "solve_s": 2.83, "cost_evaluations": 64}}


def test_jfto_plan_summary_says_what_each_number_means():
    """The summary names what touches at the least clearance (the object resting on its
    support at the grasp), the clearance without that contact, and prints
    follows_demonstration with its tube and the largest deviation."""
    from jfto_drake.cli.cmd_plan import summary_lines

    lines = summary_lines(_report())
    text = "\n".join(lines)
    assert ("  min clearance 0.0000 m (least distance to the scene): the carried object at waypoint 0.4 (the object "
            "resting on its support at the grasp, as demonstrated)") in lines
    assert "    without that resting contact: 0.0123 m (the arm's link6 at waypoint 17.2)" in lines
    assert ("  follows demonstration 3: False (whether the object stays within 0.05 m of that closest demonstration "
            "at every phase: it comes 0.082 m off at most; reported, not a check: a plan along another path the "
            "density allows still succeeds)") in lines
    assert "avg dist 0.0066 m  avg rot 0.0846 rad (mean position / rotation error" in text
    assert "grasp feasibility 0.999 (the grasp model's score, >= 0.5 accepts)" in text
    # the arm itself nearest the scene: no resting contact to leave out
    arm = {"bodies": ["scene", "link5"], "waypoint": 9.0, "distance_m": 0.004}
    lines = summary_lines(_report(min_clearance_m=0.004, min_clearance_at=arm, min_clearance_excl_rest_m=0.004,
                                  min_clearance_excl_rest_at=arm))
    assert "  min clearance 0.0040 m (least distance to the scene): the arm's link5 at waypoint 9.0" in lines
    assert not any("resting" in ln for ln in lines)
    # nothing within the check's reach: the number is the cap, and the summary says so
    lines = summary_lines(_report(min_clearance_m=0.02, min_clearance_at=None, min_clearance_excl_rest_m=0.02,
                                  min_clearance_excl_rest_at=None))
    assert ("  min clearance 0.0200 m: nothing comes closer to the scene than the check's reach (0.020 m) along "
            "the path") in lines
