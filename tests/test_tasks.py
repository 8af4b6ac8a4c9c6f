"""The shipped benchmark: regenerates identically, sizes and counts, multimodality, reachability."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from jfto_drake import geometry as G
from jfto_drake.data.demoset import DemoSet
from jfto_drake.data.registry import TASK_NAMES, repo_root, shipped_task_dir


@pytest.fixture(scope="module")
def shipped():
    return {n: DemoSet.load(shipped_task_dir(n)) for n in TASK_NAMES}


def test_data_dir_under_10_mb():
    total = sum(p.stat().st_size for p in (repo_root() / "data").rglob("*") if p.is_file())
    assert total < 10 * 2**20, f"data/ is {total / 2**20:.2f} MiB"


@pytest.mark.slow
def test_shipped_copy_equals_fresh_generation(shipped):
    from jfto_drake.data.tasks import generate_task

    for name in TASK_NAMES:
        fresh, ship = generate_task(name), shipped[name]
        assert len(fresh) == len(ship)
        for a, b in zip(fresh, ship):
            assert a.name == b.name
            np.testing.assert_allclose(a.t, b.t, atol=1e-9, rtol=0)
            np.testing.assert_allclose(a.X_WO, b.X_WO, atol=1e-6, rtol=0, err_msg=name)
            np.testing.assert_allclose(a.X_WH, b.X_WH, atol=1e-6, rtol=0)
            np.testing.assert_allclose(a.hand_keypoints_W, b.hand_keypoints_W, atol=1e-6, rtol=0)
        np.testing.assert_allclose(fresh.object_points_O, ship.object_points_O, atol=1e-12, rtol=0)
        # The scene cloud is float32 ray casting (open3d/Embree) then voxel means: on another CPU a
        # hit on a voxel face can land in the neighbour voxel and move that voxel's mean (seen on
        # saw on a fresh machine: 2 of 12706 points moved 1.8 mm). So: same count, all but 0.1 %
        # of the points within 1e-5 m, and those within one voxel (12 mm).
        assert fresh.scene_points_W.shape == ship.scene_points_W.shape, name
        dev = np.abs(fresh.scene_points_W - ship.scene_points_W).max(axis=1)
        assert np.mean(dev > 1e-5) <= 1e-3 and dev.max() < 0.012, (name, int(np.sum(dev > 1e-5)), dev.max())
        assert fresh.metadata.extra["fixtures"] == ship.metadata.extra["fixtures"]


def test_counts_frames_and_workspace(shipped):
    for name, ds in shipped.items():
        assert 8 <= len(ds) <= 16, name
        assert len(ds.object_points_O) >= 2000 and len(ds.scene_points_W) >= 2000
        for d in ds:
            assert 30 <= d.n_frames <= 100, (name, d.name)
            p = d.X_WO[:, :3, 3]
            assert np.all(np.linalg.norm(p - [0, 0, 0.123], axis=1) < 0.6), (name, d.name)  # from the shoulder
            assert np.all(p[:, 2] > -0.01)
            assert G.orthonormality_error(d.X_WO[:, :3, :3]).max() < 1e-9
            assert d.X_WH is not None and d.hand_keypoints_W.shape == (21, 3)


def test_human_variability(shipped):
    for name, ds in shipped.items():
        durations = np.array([d.duration for d in ds])
        assert durations.std() > 0.05, name                        # timing differs between people
        X = ds.resample(20)                                          # (demos, phases, 4, 4)
        spread = np.linalg.norm(X[:, :, :3, 3].std(axis=0), axis=-1)  # (phases,) m
        assert spread[1:].mean() > 0.004, name                       # paths differ
        X_OH = ds.human_grasps_O()
        assert np.linalg.norm(X_OH[:, :3, 3].std(0)) + G.rotation_angle(X_OH[:, :3, :3], X_OH[0, :3, :3]).std() > 1e-3


def test_first_frame_is_the_rest_pose_and_grasps_sit_on_the_object(shipped):
    for name, ds in shipped.items():
        for d, X_OH in zip(ds, ds.human_grasps_O()):
            dist = np.linalg.norm(ds.object_points_O - X_OH[:3, 3], axis=1).min()
            assert dist < 0.04, (name, d.name, dist)  # the pinch point is at the object (inside or on it)


def test_multimodal_half_in_front_half_behind(shipped):
    ds = shipped["metertape_multimodal"]
    x_mid = []
    for d in ds:
        p = d.X_WO[:, :3, 3]
        x_mid.append(p[np.argmin(np.abs(p[:, 1])), 0])  # where the tape crosses y = 0 (the obstacle)
    x_mid = np.array(x_mid)
    n = len(ds) // 2
    assert np.all(x_mid[:n] < 0.33 - 0.035 - 0.02) and np.all(x_mid[n:] > 0.33 + 0.035 + 0.02)
    modes = [e["mode"] for e in ds.metadata.extra["demonstrations"]]
    assert modes == ["front"] * n + ["behind"] * (len(ds) - n)


def test_conflict_notes_present(shipped):
    for name, ds in shipped.items():
        gc = ds.metadata.extra["grasp_conflicts"]
        assert len(gc["design"]) > 40, name
        assert [m["demo"] for m in gc["measured"]] == [d.name for d in ds]
    assert (repo_root() / "data" / "README_tasks.md").is_file()


@pytest.fixture(scope="module")
def piper():
    from jfto_drake.robot.piper import Piper

    return Piper()


def test_human_grasps_reachable_at_frame_0(shipped, piper):
    """Every human grasp, mapped to G by the project's pinch mapping (from the keypoints), is reached
    by IK at frame 0 within joint limits (margin 0.05 rad), the gripper (fingers at the human's
    opening) clear of the scene cloud."""
    from jfto_drake.data.tasks.reach import SceneClearance, follow_demo, human_opening
    from jfto_drake.grasp.human import human_grasps_O

    for name, ds in shipped.items():
        X_OG_h = human_grasps_O(ds)
        assert X_OG_h.shape == (len(ds), 4, 4)
        np.testing.assert_allclose(X_OG_h, ds.human_grasps_O(), atol=1e-6)  # keypoints and X_WH agree
        clr = SceneClearance(piper, ds.scene_points_W)
        for d, X in zip(ds, X_OG_h):
            r = follow_demo(piper, d.X_WO[:1], X, margin_rad=0.05, clearance=clr, opening=human_opening(d))
            assert r.ok, f"{name} {d.name}: human grasp not reachable at frame 0: {r.reason}"
            c, _ = clr(r.q[0], human_opening(d))
            assert c >= 0.0


def test_human_grasps_conflict_later_in_the_motion(shipped, piper):
    """On every task (each one's design says so) a human grasp that is reachable at frame 0 fails
    later, at the phase the metadata records (within one IK stride)."""
    from jfto_drake.data.tasks.reach import SceneClearance, follow_demo, human_opening

    for name, ds in shipped.items():
        meas = ds.metadata.extra["grasp_conflicts"]["measured"]
        i = next(k for k, m in enumerate(meas) if not m["follows"])
        d = ds[i]
        r = follow_demo(piper, d.X_WO, ds.human_grasps_O()[i], stride=2, clearance=SceneClearance(piper, ds.scene_points_W),
                        opening=human_opening(d))
        assert not r.ok and r.first_fail > 0, (name, d.name, r.reason)
        assert abs(float(d.phase[r.first_fail]) - meas[i]["first_fail_phase"]) <= 2.5 / (d.n_frames - 1), (name, d.name)
        assert 0 < meas[i]["first_fail_phase"] <= 1


def test_every_object_rests_stably_at_t0(shipped):
    """The object's lowest points touch its support (table or rest block) within 2 mm, at least three
    non-collinear contacts, centre of mass above their polygon; nothing below the support."""
    from jfto_drake.data.rest import check_rest

    for name, ds in shipped.items():
        V, F = ds.object_mesh
        sup = ds.metadata.extra["scene_anchors"].get("support")
        if sup is None:
            z, fp = 0.0, None
        else:
            c, d = np.asarray(sup["center_W"]), np.asarray(sup["dir_W"])
            w = np.cross([0, 0, 1.0], d)
            L, W = sup["size"]
            z = float(c[2])
            fp = np.array([c[:2] + a * 0.5 * L * d[:2] + b * 0.5 * W * w[:2] for a in (-1, 1) for b in (-1, 1)])
            assert "rest_block" in ds.metadata.extra["fixtures"], name
            top = ds.scene_points_W[np.abs(ds.scene_points_W[:, 2] - z) < 0.004]  # the block's top is in the cloud
            assert len(top) > 5, name
        for dm in ds:
            r = check_rest(V, F, dm.X_WO[0], z, fp, points_O=np.concatenate([V, ds.object_points_O]))
            assert r.ok, f"{name} {dm.name}: {r.why}"
            P = V @ dm.X_WO[0, :3, :3].T + dm.X_WO[0, :3, 3]
            assert P[:, 2].min() > -0.002, name  # and nothing below the table


def test_phase_metadata_contract(shipped):
    from jfto_drake.data.phases import contact_phases, liftoff_phase

    for name, ds in shipped.items():
        e = ds.metadata.extra
        assert 0.0 < e["liftoff_phase"] < 0.5, name
        assert e["liftoff_rise_m"] == pytest.approx(0.018), name  # the 1.5 cm clearance + 3 mm of noise
        assert e["liftoff_phase"] == pytest.approx(liftoff_phase(ds, rise_m=e["liftoff_rise_m"]), abs=1e-6), name
        cp = contact_phases(ds)
        assert cp == e["contact_phases"]
        for c in cp:
            assert set(c) == {"fixture", "start", "end"} and c["fixture"] in e["fixtures"]
            assert e["liftoff_phase"] < c["start"] <= c["end"] <= 1.0
    want = {"hammer": "nail", "drill": "foam_block", "saw": "wood_block", "solder": "iron_holder"}
    for name, fx in want.items():
        assert fx in {c["fixture"] for c in shipped[name].metadata.extra["contact_phases"]}, name
    assert shipped["figure8"].metadata.extra["contact_phases"] == []
    for name in ("metertape", "metertape_multimodal"):  # only the put-down at the end, on the table
        cp = shipped[name].metadata.extra["contact_phases"]
        assert [c["fixture"] for c in cp] == ["table"] and cp[0]["end"] == 1.0 and cp[0]["start"] > 0.8, name


def _reachability_rows() -> dict:
    """The benchmark's rows of data/README_tasks.md's "What the Piper can follow" table:
    task -> (can be planned, demonstrations followed end to end, mean share followed)."""
    text = (repo_root() / "data" / "README_tasks.md").read_text()
    section = text.split("## What the Piper can follow")[1].split("\n## ")[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] in TASK_NAMES:
            rows[cells[0]] = (cells[1] == "yes", int(cells[2].split("/")[0]), float(cells[3]))
    return rows


@pytest.mark.slow
def test_reachability_table_is_what_the_check_measures(shipped):
    """The motions are a person's, so the Piper follows only some: data/README_tasks.md says per task
    how many demonstrations some grasp follows end to end, and ``jfto data check`` (the full check,
    its GPG grasps seeded) measures the same on the shipped copy."""
    from jfto_drake.data.check import check_task
    from jfto_drake.robot.piper import Piper

    rows = _reachability_rows()
    assert set(rows) == set(TASK_NAMES)
    piper = Piper()
    for name, ds in shipped.items():
        r = check_task(ds, cache_dir=False, piper=piper)
        ff = np.asarray(r.follow_fraction)
        got = (bool(r.plannable), int(np.sum(ff == 1.0)), round(float(np.mean(ff)), 2))
        assert got == rows[name], (name, got, rows[name])


def test_generate_is_deterministic_and_rejects_bad_input():
    from jfto_drake.data.tasks import generate_task

    a, b = generate_task("metertape", seed=3, n_demos=2), generate_task("metertape", seed=3, n_demos=2)
    assert np.array_equal(a[1].X_WO, b[1].X_WO) and np.array_equal(a.scene_points_W, b.scene_points_W)
    c = generate_task("metertape", seed=4, n_demos=2)
    assert a[1].X_WO.shape != c[1].X_WO.shape or not np.allclose(a[1].X_WO, c[1].X_WO)
    with pytest.raises(KeyError, match="known tasks"):
        generate_task("juggling")
    with pytest.raises(ValueError, match="2..16"):
        generate_task("cup", n_demos=40)


@pytest.mark.slow
def test_cli_generate_and_show(tmp_path):
    from PIL import Image

    exe = [sys.executable, "-m", "jfto_drake.cli.main"]
    r = subprocess.run(exe + ["data", "generate", "--task", "figure8", "--out", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    ds = DemoSet.load(tmp_path / "figure8")
    np.testing.assert_allclose(ds[0].X_WO, DemoSet.load(shipped_task_dir("figure8"))[0].X_WO, atol=1e-6)
    png = tmp_path / "f8.png"
    r = subprocess.run(exe + ["data", "show", "--task", "figure8", "--out", str(png)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with Image.open(png) as im:
        assert im.size[0] > 800 and im.size[1] > 400
        a = np.asarray(im.convert("L"))
    assert a.std() > 5  # not a blank image
    r = subprocess.run(exe + ["data", "generate", "--task", "nope", "--out", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 2 and "unknown task" in r.stderr


def test_human_grasp_family_out_of_reach_is_a_clear_error(monkeypatch):
    """A spec whose human grasps all come from below (the Piper cannot) fails generation, naming it."""
    import dataclasses
    import importlib

    from jfto_drake.data.tasks.specs import SPECS

    gen = importlib.import_module("jfto_drake.data.tasks.generate")  # the module, not the function

    obj, build = SPECS["metertape"]

    def from_below(rng, i, n):
        spec = build(rng, i, n)
        X = np.eye(4)
        X[:3, :3] = np.diag([-1.0, -1.0, 1.0])  # z_G = +z_O: the hand approaching from below the tape
        return dataclasses.replace(spec, human=lambda r: X)

    monkeypatch.setitem(SPECS, "metertape", (obj, from_below))
    with pytest.raises(gen.GenerationError, match="no human grasp"):
        gen.generate_task("metertape", n_demos=2)


def test_contact_phases_from_motion_planted():
    """A box dipped onto a fixture at a known phase interval gives that interval (and nothing for a
    fixture it never comes near)."""
    from jfto_drake.data.mesh import box
    from jfto_drake.data.scenes import Fixture, Scene
    from jfto_drake.data.tasks.generate import contact_phases_from_motion

    P_O = np.random.default_rng(0).uniform(-0.01, 0.01, (200, 3))
    s = np.linspace(0, 1, 101)
    X = np.tile(np.eye(4), (101, 1, 1))
    X[:, 0, 3] = 0.3
    X[:, 2, 3] = np.where((s > 0.395) & (s < 0.605), 0.105, 0.2)  # 5 mm above the pad's top in [0.4, 0.6]
    scene = Scene("t", [Fixture("pad", box((0.1, 0.1, 0.09), (0.3, 0.0, 0.045))),
                        Fixture("far", box((0.05, 0.05, 0.05), (-0.3, 0.0, 0.025)))])
    cp = contact_phases_from_motion(scene, [X], [s], P_O, ("pad", "far"))
    assert len(cp) == 1 and cp[0]["fixture"] == "pad"
    assert cp[0]["start"] == pytest.approx(0.39, abs=1e-9) and cp[0]["end"] == pytest.approx(0.61, abs=1e-9)


@pytest.mark.slow
def test_demonstrations_clear_the_scene_outside_windows(shipped):
    """Every demonstration's object (every 4th of its points, moved by X_WO) keeps >= 1.5 cm from the
    scene (exact signed field of the scene cloud) after lift-off and outside the contact phases."""
    from jfto_drake.data.clearance import MIN_CLEARANCE_M, object_scene_clearance

    for name, ds in shipped.items():
        c, demo, k = object_scene_clearance(ds, point_stride=4).min_outside()
        assert c >= MIN_CLEARANCE_M, f"{name}: {demo} frame {k} is {1000 * c:.1f} mm from the scene"


def test_object_scene_clearance_planted():
    """A 2 cm cube over a flat table cloud: clearance = height of its bottom face (exact field), the
    windows mask lift-off and contact phases, and a planted dip below 1.5 cm is found at its frame."""
    from types import SimpleNamespace

    from jfto_drake.data.clearance import object_scene_clearance, outside_windows

    g = np.linspace(-0.3, 0.3, 61)
    P_W = np.stack(list(np.meshgrid(g, g)) + [np.zeros((61, 61))], -1).reshape(-1, 3)
    P_O = np.stack(np.meshgrid(*[np.linspace(-0.01, 0.01, 5)] * 3), -1).reshape(-1, 3)
    s = np.linspace(0, 1, 21)
    X = np.tile(np.eye(4), (21, 1, 1))
    X[:, 2, 3] = 0.01 + 0.05 * np.minimum(s / 0.2, 1.0)    # rises from rest to 5 cm
    X[12, 2, 3] = 0.02                                      # a planted dip: bottom 1 cm above the table
    demo = SimpleNamespace(X_WO=X, phase=s, name="d0")
    meta = SimpleNamespace(extra={"liftoff_phase": 0.1, "contact_phases": [{"fixture": "pad", "start": 0.8,
                                                                             "end": 0.9}]})

    class _DS(list):
        object_points_O, scene_points_W, metadata = P_O, P_W, meta

    r = object_scene_clearance(_DS([demo]))
    bottom = X[:, 2, 3] - 0.01
    np.testing.assert_allclose(r.per_demo[0], bottom, atol=2e-3)  # field: heightmap top rounded to its quantum
    want = (s > 0.1) & ~((s >= 0.8) & (s <= 0.9))
    np.testing.assert_array_equal(r.outside[0], want)
    np.testing.assert_array_equal(outside_windows(s, 0.1, meta.extra["contact_phases"]), want)
    c, name, k = r.min_outside()
    assert (name, k) == ("d0", 12) and c == pytest.approx(0.01, abs=2e-3)
    with pytest.raises(ValueError, match="point_stride"):
        object_scene_clearance(_DS([demo]), point_stride=0)
