"""The package-root API (jfto_drake.api) on the toy arm of test_planning_pipeline."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import jfto_drake as jfto
from jfto_drake import constraints as C

from test_planning_pipeline import _starts, floor_checker, make_toy_context


def test_import_is_light_and_names_resolve_lazily():
    code = ("import sys, jfto_drake as j; heavy = [m for m in ('torch', 'pydrake', 'open3d') if m in sys.modules]; "
            "print(heavy); j.Planner; j.ObjectUpright; print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]" and out[1] == "True"
    for name in ("load_task", "Planner", "Plan", "ObjectUpright", "AvoidBox", "FinalConfiguration", "DrakeHook"):
        assert getattr(jfto, name).__doc__, name


@pytest.fixture(scope="module")
def toy():
    return make_toy_context()


def test_plan_carries_the_report_and_saves_the_plan_folder(toy, tmp_path):
    ctx, q_star, X_OG = toy
    planner = jfto.Planner.from_context(ctx, name="toy", solver="snopt", n_starts=1,
                                        path_checker=floor_checker(ctx.piper), starts=_starts(q_star, X_OG, 1))
    q_end = q_star[-1] + [0.05, 0, 0, 0, 0, 0]
    assert planner.constrain(jfto.FinalConfiguration(q_end, tol_rad=0.01)) is planner
    plan = planner.plan()
    assert plan.success, plan.failures
    assert plan.q.shape == (9, 6) and np.all(np.abs(plan.q[-1] - q_end) <= 0.01 + 1e-6)
    assert plan.metrics["avg_dist_diff_m"] < 0.02 and plan.report["task"] == "toy"
    (u,) = plan.user_constraints
    assert u["name"] == "final_configuration" and u["satisfied"] and u["where_phase"] == []
    d = plan.save(tmp_path / "p")
    back = json.loads((d / "report.json").read_text())
    assert back["user_constraints"][0]["name"] == "final_configuration"
    assert back["success"] is True and "SNOPT program" in back["user_constraints_mode"]
    np.testing.assert_allclose(np.load(d / "plan.npz")["q"], plan.q)
    # the same planner without the constraint: no constraint report, the demonstration followed
    free = planner.clear_constraints().plan()
    assert free.user_constraints == [] and "user_constraints_mode" not in free.report
    assert free.success and free.metrics["avg_dist_diff_m"] < 0.01


def test_constrain_rejects_what_is_not_a_constraint_and_repeated_names(toy):
    ctx, q_star, X_OG = toy
    planner = jfto.Planner.from_context(ctx, name="toy")
    with pytest.raises(C.ConstraintError, match="not a constraint"):
        planner.constrain(lambda pc: None)
    planner.constrain(jfto.ObjectUpright(until_phase=0.4))
    with pytest.raises(C.ConstraintError, match="already added"):
        planner.constrain(jfto.ObjectUpright(until_phase=0.4))


def test_load_task_names_an_unknown_task():
    from jfto_drake.errors import JftoError

    with pytest.raises(JftoError):
        jfto.load_task("no_such_task_here")


def test_plan_runs_on_one_thread_and_gives_the_callers_threads_back(toy):
    import torch
    from threadpoolctl import threadpool_info

    ctx, q_star, X_OG = toy
    seen = []

    def progress(done, total, info):  # called from inside the plan
        seen.append((torch.get_num_threads(), max(p["num_threads"] for p in threadpool_info())))

    planner = jfto.Planner.from_context(ctx, name="toy", solver="snopt", n_starts=1, progress=progress,
                                        path_checker=floor_checker(ctx.piper), starts=_starts(q_star, X_OG, 1))
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        assert planner.plan().success
        assert seen and all(s == (1, 1) for s in seen), seen
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def _cube_obj(path, scale_mm=10.0):
    """A cube of side 2 * scale_mm (its quads in the file, as OBJ exports write them) centred at the origin."""
    V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * scale_mm
    quads = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    path.write_text("# cube\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in V)
                    + "".join("f " + " ".join(f"{i}/{i}/1" for i in q) + "\n" for q in quads))
    return V


def test_read_mesh_reads_obj_and_ply_and_names_bad_files(tmp_path):
    """An OBJ in millimetres (quads, v/vt/vn faces) reads as 12 triangles in metres with volume
    8e-6 m^3; the PLY written from it reads back the same; mesh_points lies on the cube's surface."""
    from jfto_drake.data.mesh import mesh_volume
    from jfto_drake.data.ply import write_ply
    from jfto_drake.errors import DemoFormatError

    V_mm = _cube_obj(tmp_path / "cube.obj")
    V, F = jfto.read_mesh(tmp_path / "cube.obj", scale=0.001)
    assert F.shape == (12, 3) and np.allclose(V, V_mm / 1000.0)
    assert abs(mesh_volume(V, F)) == pytest.approx(8e-6, rel=1e-12)
    write_ply(tmp_path / "cube.ply", V, F)
    V2, F2 = jfto.read_mesh(tmp_path / "cube.ply")
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(F2, F)
    P = jfto.mesh_points((V, F), 500, seed=1)
    assert P.shape == (500, 3) and np.allclose(np.abs(P).max(1), 0.01)
    np.testing.assert_array_equal(P, jfto.mesh_points((V, F), 500, seed=1))
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(DemoFormatError, match="bad.obj.*vertex 8.*3 vertices"):
        jfto.read_mesh(tmp_path / "bad.obj")
    (tmp_path / "pts.obj").write_text("v 0 0 0\n")
    with pytest.raises(DemoFormatError, match="pts.obj.*no triangles"):
        jfto.read_mesh(tmp_path / "pts.obj")
    with pytest.raises(DemoFormatError, match="unknown mesh format '.dae'"):
        (tmp_path / "m.dae").write_text("")
        jfto.read_mesh(tmp_path / "m.dae")


def test_task_check_is_jfto_data_check_with_its_figure(tmp_path):
    """A task shifted 1 m away from the arm: Task.check(cheap=True) says it cannot be planned at
    every phase for reach, like `jfto data check --cheap`, and writes the figure."""
    cup = jfto.load_task("cup")
    shifted = []
    for d in list(cup.demos)[:3]:
        X = d.X_WO.copy()
        X[:, 0, 3] += 1.0
        shifted.append(jfto.Demonstration(d.t, X, name=d.name))
    jfto.DemoSet(shifted, cup.demos.object_points_O, cup.demos.scene_points_W,
                 metadata=jfto.TaskMetadata(name="far")).save(tmp_path / "far")
    rep = jfto.load_task(tmp_path / "far").check(cheap=True, figure=tmp_path / "c.png")
    assert rep.plannable is False and rep.failing_phases()["reach"][0] == 0.0
    assert rep.failing_phases()["reach"] == [round(float(s), 3) for s in rep.phases]
    assert rep.figure_path == tmp_path / "c.png" and rep.figure_path.stat().st_size > 10_000
    assert rep.task == str(tmp_path / "far")
