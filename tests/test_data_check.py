"""``jfto data check``: planted faults (out of reach, millimetres, an undeclared put-down) are
found and named, a reachable task passes, and ``jfto plan`` stops on the cheap check before
training, with its documented exit status."""
from __future__ import annotations

import json

import numpy as np
import pytest

from jfto_drake.data.check import REACH, check_task, detect_scene_contacts, write_check_figure
from jfto_drake.data.demoset import DemoSet, Demonstration
from jfto_drake.data.registry import resolve_task


@pytest.fixture(scope="module")
def cup():
    return DemoSet.load(resolve_task("cup"))


def _subset(ds, k=3, shift=(0.0, 0.0, 0.0), scale_points=1.0, scale_t=1.0, metadata=None):
    T = np.eye(4)
    T[:3, 3] = shift
    demos = [Demonstration(d.t * scale_t, T @ d.X_WO, None if d.X_WH is None else T @ d.X_WH,
                           None if d.hand_keypoints_W is None else d.hand_keypoints_W + T[:3, 3], d.name)
             for d in list(ds)[:k]]
    return DemoSet(demos, ds.object_points_O * scale_points, ds.scene_points_W, None,
                   ds.metadata if metadata is None else metadata)


def test_cheap_check_passes_the_reachable_cup(cup):
    rep = check_task(_subset(cup), cheap=True)
    assert rep.plannable, rep.lines()
    assert (rep.status != REACH).all()
    assert 0.70 < rep.reach_m < 0.80          # the Piper's reach from the shoulder (0.745 m)


def test_object_path_shifted_one_metre_is_out_of_reach_at_every_phase(cup):
    rep = check_task(_subset(cup, shift=(1.0, 0.0, 0.0)), cheap=True)
    assert not rep.plannable
    assert (rep.status == REACH).all()
    assert rep.failing_phases() == {"reach": [round(float(s), 3) for s in rep.phases]}
    err = [f for f in rep.findings if f.level == "error"]
    assert len(err) == 1 and "out of reach" in err[0].message and "0.745" in err[0].message
    assert rep.timing_s["total_s"] < 30


def test_a_partial_excursion_names_only_its_phases(cup):
    # the second half of every path moved 1 m away: reach fails there and only there
    ds = _subset(cup)
    demos = []
    for d in ds:
        X = d.X_WO.copy()
        X[d.phase > 0.5, 0, 3] += 1.0
        demos.append(Demonstration(d.t, X, d.X_WH, d.hand_keypoints_W, d.name))
    rep = check_task(DemoSet(demos, ds.object_points_O, ds.scene_points_W, None, ds.metadata), cheap=True)
    assert not rep.plannable
    bad = rep.failing_phases()["reach"]
    assert bad and min(bad) > 0.5 and max(bad) == 1.0
    assert all(rep.status[:, rep.phases < 0.45].ravel() == 0)


def test_wrong_scale_and_milliseconds_are_named(cup):
    # millimetre clouds are refused when loading (validate.py); a cloud 5x too large loads and is named
    rep = check_task(_subset(cup, scale_points=5.0, scale_t=1000.0), cheap=True)
    units = [f.message for f in rep.findings if f.topic == "units"]
    assert any("units must be metres" in m for m in units), units
    assert any("milliseconds" in m for m in units), units


def _table_and_box(path_z, path_x):
    """A table cloud (z = 0, 2 mm spacing) and a 4 cm box carried along (x, z) in W."""
    g = np.arange(-0.3, 0.3, 0.002)
    S = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    S = np.c_[S + [0.3, 0.0], np.zeros(len(S))]
    u = np.linspace(-0.02, 0.02, 9)
    P = np.stack(np.meshgrid(u, u, u), -1).reshape(-1, 3) + [0, 0, 0.02]   # O at the box's bottom centre
    X = np.tile(np.eye(4), (len(path_z), 1, 1))
    X[:, 0, 3], X[:, 2, 3] = path_x, path_z
    return S, P, X


def test_an_undeclared_put_down_and_a_slide_are_found_and_named():
    n = 60
    s = np.linspace(0, 1, n)
    # rest on the table, lift to 10 cm, come down and slide 6 cm along the table at phases 0.4-0.55,
    # lift again, put down at the end and rest there (the last 8 frames)
    z = np.where(s < 0.1, 0.0, 0.10)
    z[(s >= 0.4) & (s <= 0.55)] = 0.0
    z[s >= 0.85] = 0.0
    x = 0.2 + 0.2 * s
    x[s >= 0.85] = x[s >= 0.85][0]
    S, P, X = _table_and_box(z, x)
    ds = DemoSet([Demonstration(s * 5.0, X, name="d0")], P, S)
    found = detect_scene_contacts(ds)
    kinds = [(c["kind"], round(c["start"], 2), round(c["end"], 2)) for c in found]
    assert [k for k, *_ in kinds] == ["contact", "put_down"], kinds
    assert abs(found[0]["start"] - 0.4) < 0.03 and abs(found[0]["end"] - 0.55) < 0.03
    assert abs(found[1]["start"] - 0.85) < 0.03 and found[1]["end"] == 1.0
    rep = check_task(ds, cheap=True)
    warn = [f.message for f in rep.findings if f.topic == "contacts" and f.level == "warning"]
    assert any("put down" in m and "not declared" in m for m in warn), warn
    assert any("touching the scene while it moves" in m for m in warn), warn
    # declared: an info line, no warning
    meta = {"name": "box", "extra": {"contact_phases": [{"fixture": "table", "start": 0.38, "end": 0.57},
                                                          {"fixture": "table", "start": 0.84, "end": 1.0}]}}
    rep = check_task(DemoSet([Demonstration(s * 5.0, X, name="d0")], P, S, None, meta), cheap=True)
    assert not [f for f in rep.findings if f.topic == "contacts" and f.level != "info"]


def test_a_box_lifted_clear_of_the_table_has_no_contact():
    n = 40
    s = np.linspace(0, 1, n)
    z = np.where(s < 0.1, 0.0, 0.10)
    S, P, X = _table_and_box(z, 0.2 + 0.2 * s)
    assert detect_scene_contacts(DemoSet([Demonstration(s * 4.0, X, name="d0")], P, S)) == []


def test_full_check_follows_the_cup_and_fails_its_shifted_copy(cup, tmp_path):
    ok = check_task(_subset(cup, k=2), use_gpg=False, cache_dir=False)
    assert ok.plannable and ok.n_grasps["human"] >= 2
    assert ((ok.follow_fraction >= 0) & (ok.follow_fraction <= 1)).all()
    bad = check_task(_subset(cup, k=2, shift=(0.0, 0.0, 1.0)), use_gpg=False, cache_dir=False)
    assert not bad.plannable and (bad.status == REACH).all()
    png = write_check_figure(bad, cup, tmp_path / "c.png")
    assert png.stat().st_size > 10_000


def test_cli_check_and_plan_stop_with_exit_status_3(cup, tmp_path):
    from jfto_drake.cli.main import main

    d = tmp_path / "far"
    _subset(cup, shift=(1.0, 0.0, 0.0)).save(d)
    rc = main(["data", "check", "--task", str(d), "--cheap", "--out", str(tmp_path / "c.png"),
               "--json", str(tmp_path / "c.json")])
    assert rc == 3 and (tmp_path / "c.png").is_file()
    rep = json.loads((tmp_path / "c.json").read_text())
    assert rep["plannable"] is False and rep["failing_phases"]["reach"][0] == 0.0
    # jfto plan runs the same check first and stops before training (the cache stays empty)
    rc = main(["plan", "--task", str(d), "--out", str(tmp_path / "plan"), "--cache", str(tmp_path / "cache"),
               "--quick"])
    assert rc == 3 and (tmp_path / "plan" / "check.png").is_file()
    assert not (tmp_path / "cache").exists()


def test_plan_exit_status_follows_success(cup, tmp_path, monkeypatch):
    from _fake_planner import fake_planner
    from jfto_drake.cli.main import main

    for success, code in ((True, 0), (False, 1)):
        fake_planner(monkeypatch, report={
            "task": "cup", "method": "joint", "solver": "snopt", "seed": 0, "success": success,
            "solver_status": "x", "verification": {"failures": []}, "metrics": {},
            "timing": {"total_s": 1.0, "solve_s": 1.0, "cost_evaluations": 1}})
        assert main(["plan", "--task", "cup", "--out", str(tmp_path), "--no-html"]) == code
        assert json.loads((tmp_path / "report.json").read_text())["success"] is success


def test_reach_table_runs_on_a_set_without_reference_grasps(cup, tmp_path, capsys):
    from jfto_drake.data.tasks.reach import main

    d = cup[0]
    k = np.linspace(0, d.n_frames - 1, 4).astype(int)
    ds = DemoSet([Demonstration(d.t[k], d.X_WO[k], d.X_WH, d.hand_keypoints_W, d.name)], cup.object_points_O,
                 cup.scene_points_W, None, {"name": "mine"})
    ds.save(tmp_path / "mine")
    assert main([str(tmp_path / "mine")]) == 0
    out = capsys.readouterr().out
    assert "| " + str(tmp_path / "mine") + " | n/a (no reference grasps) |" in out
