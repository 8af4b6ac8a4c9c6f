"""The generalisation suite: tasks built through the public API from task-space human motion
(procedural objects without the YCB meshes), and the bench part's rows and failure reasons."""
from __future__ import annotations

import json

import numpy as np
import pytest

from jfto_drake.bench import generalisation as GS
from jfto_drake.data.demoset import DemoSet


#: tasks whose object rests on blocks this high above the table (metres)
RAISED = {"gen_stir_spatula": 0.04, "gen_obstacle_hammer": 0.04}


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen")
    return out, GS.build_suite(out, seed=0, ycb_dir=None, n_demos=3)


def test_suite_builds_seven_loadable_tasks_without_generator_fields(suite):
    out, dirs = suite
    assert [d.name for d in dirs] == list(GS.TASKS) and len(dirs) >= 6
    motions = set()
    for d in dirs:
        ds = DemoSet.load(d)
        extra = json.loads((d / "task.json").read_text())["extra"]
        assert set(extra) == {"suite"}, extra.keys()          # nothing a user would not have
        assert extra["suite"]["object"].startswith("procedural:")
        motions.add(extra["suite"]["motion"])
        assert len(ds) == 3 and ds.human_grasps_W().shape == (3, 4, 4)
        P = ds.object_points_O
        for dm in ds:
            low0 = (P @ dm.X_WO[0, :3, :3].T + dm.X_WO[0, :3, 3])[:, 2].min()
            assert abs(low0 - RAISED.get(d.name, 0.0)) < 2e-3, (d.name, low0)   # at rest on the scene
            # the hand (H rigid on the object) stays in the demonstrator's reach shell, tracking noise aside
            X_OH = np.linalg.inv(dm.X_WO[0]) @ dm.X_WH
            r = np.linalg.norm((dm.X_WO @ X_OH)[:, :3, 3] - extra["suite"]["human_arm"]["shoulder_W"], axis=1)
            assert r.max() <= extra["suite"]["human_arm"]["reach_m"] + 5e-3, (d.name, r.max())
    assert len(motions) == len(dirs)


def test_same_seed_rebuilds_the_same_task(suite, tmp_path):
    out, dirs = suite
    d2 = GS.build_suite(tmp_path, seed=0, ycb_dir=None, n_demos=3, tasks=["gen_insert_peg"])[0]
    a, b = DemoSet.load(out / "gen_insert_peg"), DemoSet.load(d2)
    np.testing.assert_array_equal(a[2].X_WO, b[2].X_WO)
    d3 = GS.build_suite(tmp_path / "s1", seed=1, ycb_dir=None, n_demos=3, tasks=["gen_insert_peg"])[0]
    assert np.abs(DemoSet.load(d3)[2].X_WO[0, :3, 3] - a[2].X_WO[0, :3, 3]).max() > 1e-4


def test_unknown_task_and_missing_dir_say_what_to_do(tmp_path):
    from jfto_drake.errors import JftoError

    with pytest.raises(JftoError, match="unknown generalisation task"):
        GS.build_suite(tmp_path, tasks=["gen_nope"], ycb_dir=None)
    from jfto_drake.bench.harness import BenchCfg

    with pytest.raises(JftoError, match="no such directory"):
        GS.run_generalisation(BenchCfg.quick_cfg(), tmp_path / "out", tasks_dir=tmp_path / "missing")


def test_rows_carry_the_failure_reason(suite, tmp_path, monkeypatch):
    import jfto_drake.bench.harness as B

    out, dirs = suite
    reports = {"gen_handover_can": {"success": True, "metrics": {"avg_dist_diff_m": 0.012, "avg_rot_diff_rad": 0.2,
                                                                 "avg_log_density": 5.0}, "timing": {"total_s": 30.0}},
               "gen_insert_peg": {"success": False, "verification": {"failures": ["collision at phase 0.81"]},
                                  "metrics": {}, "timing": {"total_s": 12.0}}}
    seen = []

    def run_job(job, contexts, runner=None, resume=True, hashes=None):
        seen.append((job.task, job.seed, job.models.seed))
        from pathlib import Path

        return reports.get(Path(job.task).name, {"success": False, "unreachable_phases": [0.5], "metrics": {}})

    monkeypatch.setattr(B, "run_job", run_job)
    cfg = B.BenchCfg.quick_cfg(seeds=2)
    rows = GS.run_generalisation(cfg, tmp_path / "bench", tasks_dir=out)
    assert len(rows) == 2 * len(dirs) and all(s == ms for _, s, ms in seen)
    by = {(r["task"], r["seed"]): r for r in rows}
    assert by[("gen_handover_can", 1)]["verified"] and by[("gen_handover_can", 1)]["avg_dist_diff_m"] == 0.012
    assert by[("gen_insert_peg", 0)]["failure"] == "collision at phase 0.81"
    assert by[("gen_stir_spatula", 0)]["failure"] == "unreachable phases [0.5]"
    s = GS.generalisation_summary(rows)
    assert s["verified_share"] == pytest.approx(2 / 14) and s["held_share"] == 0.0   # no plan.npz: not simulated
    md = GS.generalisation_markdown(rows)
    assert "collision at phase 0.81" in md and "| gen_handover_can | 1 | yes | — | 0.0120 |" in md


def test_the_human_grasp_at_rest_keeps_the_gripper_above_the_table(suite):
    """The human's grasp, mapped to the Piper's gripper, leaves its finger and palm boxes 1 cm or more
    above the table at the rest pose of every demonstration: where a grasp near the human's reaches
    into the table (a tool lying flat, pinched from above) the task cannot be planned."""
    from jfto_drake.robot import Piper
    from jfto_drake.task_models import grasp_gripper, human_grasps_gripper_O

    dims = grasp_gripper(Piper())
    boxes = np.concatenate([dims.finger_boxes, dims.palm_box[None]])
    corners = np.array([[b[i, 0], b[j, 1], b[k, 2]] for b in boxes for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    out, dirs = suite
    for d in dirs:
        ds = DemoSet.load(d)
        for dm, X_OG in zip(ds, human_grasps_gripper_O(ds)):
            X_WG = dm.X_WO[0] @ X_OG
            low = (corners @ X_WG[:3, :3].T + X_WG[:3, 3])[:, 2].min()
            assert low > 0.01, (d.name, dm.name, low)
