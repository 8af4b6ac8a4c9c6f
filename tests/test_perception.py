"""Perception: hand keypoints -> grasp, scale from the baseline, back-projection, and the
record -> extract round trip against rendered ground truth (occlusion, DUSt3R point maps,
SAM2 masks, planted ICP divergence, too few frames)."""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from jfto_drake import geometry as G
from jfto_drake.data.demoset import DemoSet
from jfto_drake.data.registry import shipped_task_dir
from jfto_drake.data.scenes import stereo_cameras
from jfto_drake.data.tasks.hand_model import hand_keypoints_W
from jfto_drake.perception.backproject import backproject_C, project, to_world
from jfto_drake.perception.hand import keypoints_to_grasp
from jfto_drake.perception.scale import ScaleError, estimate_scale

N_FRAMES = 16


def test_keypoints_to_grasp_inverts_the_hand_model():
    rng = np.random.default_rng(3)
    for _ in range(5):
        X_WH = G.make_pose(G.random_rotations(1, rng)[0], rng.uniform(-0.5, 0.5, 3))
        w = rng.uniform(0.005, 0.07)
        X, width = keypoints_to_grasp(hand_keypoints_W(X_WH, w))
        np.testing.assert_allclose(X, X_WH, atol=1e-12)
        assert width == pytest.approx(w, abs=1e-12)
    with pytest.raises(Exception, match=r"\(21, 3\)"):
        keypoints_to_grasp(np.zeros((20, 3)))


def test_backproject_project_round_trip():
    cam = stereo_cameras()[0]
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 2.0, (cam.height, cam.width))
    depth[5, 7] = np.nan
    P = backproject_C(depth, cam)
    assert np.isnan(P[5, 7]).all()
    ok = np.isfinite(P[..., 2])
    uv = project(P[ok], cam)
    v, u = np.nonzero(ok)
    np.testing.assert_allclose(uv, np.stack([u, v], 1), atol=1e-9)
    np.testing.assert_allclose(P[..., 2][ok], depth[ok])
    # to_world is the rigid transform X_WC
    np.testing.assert_allclose(to_world(np.zeros(3), cam.X_WC), cam.X_WC[:3, 3])


def test_scale_from_the_known_baseline_closed_form():
    left, right = stereo_cameras()
    X_LR = G.se3_inverse(left.X_WC) @ right.X_WC
    # a synthetic scene: a slanted plane seen by the right camera
    v, u = np.mgrid[0:right.height, 0:right.width].astype(float)
    z = 1.0 + 0.001 * u
    p_R = np.stack([(u - right.cx) / right.fx * z, (v - right.cy) / right.fy * z, z], -1)
    p_L = p_R @ X_LR[:3, :3].T + X_LR[:3, 3]
    for s in (0.3, 1.0, 4.7):
        s_hat = estimate_scale(s * p_L, right, X_LR[:3, :3], float(np.linalg.norm(X_LR[:3, 3])))
        assert s_hat == pytest.approx(s, rel=1e-9)
    with pytest.raises(ScaleError, match="valid pixels"):
        estimate_scale(np.full_like(p_L, np.nan), right, X_LR[:3, :3], 0.2)


# ------------------------------------------------------------------ round trips
@pytest.fixture(scope="module")
def cup_recording(tmp_path_factory):
    from jfto_drake.perception.record import record_demo

    ds = DemoSet.load(shipped_task_dir("cup"))
    out = tmp_path_factory.mktemp("rec") / "cup"
    # 16 consecutive frames (native rate) from the lift into the pour
    record_demo(ds, "cup", out, 1, n_frames=N_FRAMES, start=14, pointmaps=True, sam2_masks=True, seed=5)
    return out


def _copy(src, dst, drop=()):
    shutil.copytree(src, dst)
    for d in drop:
        shutil.rmtree(dst / d)
    return dst


def _check_accuracy(r, gt):
    from jfto_drake.perception.extract import pose_errors

    e = pose_errors(r.X_WO, gt["X_WO"])
    assert e["mean_pos_m"] <= 0.005, e
    assert e["mean_rot_deg"] <= 2.0, e
    assert e["growth_ratio"] <= 2.0, e
    return e


def test_round_trip_from_depth_and_labels(cup_recording, tmp_path):
    from jfto_drake.perception.extract import ExtractCfg, extract_demoset
    from jfto_drake.perception.recording import Recording

    rec = _copy(cup_recording, tmp_path / "r", drop=("pointmaps", "sam2"))
    ds, (r,) = extract_demoset([rec], tmp_path / "out", ExtractCfg())
    gt = Recording.open(rec).ground_truth()
    _check_accuracy(r, gt)
    assert r.usable.all()
    # the human grasp from the keypoints (3 mm noise on each keypoint)
    X_HH = G.se3_inverse(gt["X_WH"]) @ r.X_WH
    assert np.linalg.norm(X_HH[:3, 3]) < 0.006
    assert np.rad2deg(G.rotation_angle(X_HH[:3, :3])) < 8.0
    # the fused background: the table top is there, the object and hand are not
    bg = r.background_W
    assert np.sum(np.abs(bg[:, 2]) < 0.005) > 500
    p0 = gt["X_WO"][0, :3, 3] + [0, 0, 0.05]
    assert np.sum(np.linalg.norm(bg - p0, axis=1) < 0.02) == 0
    # written as a demonstration set in the project's format
    back = DemoSet.load(tmp_path / "out")
    np.testing.assert_allclose(back[0].X_WO, r.X_WO, atol=1e-12)


def test_round_trip_dust3r_point_maps_with_unknown_scale(cup_recording, tmp_path):
    from jfto_drake.perception.extract import ExtractCfg, extract_recording
    from jfto_drake.perception.recording import Recording

    rec = _copy(cup_recording, tmp_path / "r", drop=("sam2",))
    for f in (rec / "left").glob("depth_*.png"):
        f.unlink()  # only the point maps are left: no metric depth at all
    r = extract_recording(rec, config=ExtractCfg(use_pointmaps=True))
    gt = Recording.open(rec).ground_truth()
    s_true = float(gt["pointmap_scale"])
    assert s_true != pytest.approx(1.0, abs=0.05)
    np.testing.assert_allclose(r.scales, s_true, rtol=2e-3)
    _check_accuracy(r, gt)


def test_round_trip_sam2_masks(cup_recording, tmp_path):
    from jfto_drake.perception.extract import ExtractCfg, extract_recording
    from jfto_drake.perception.recording import Recording

    rec = _copy(cup_recording, tmp_path / "r", drop=("pointmaps",))
    for cam in ("left", "right"):
        for f in (rec / cam).glob("label_*.png"):
            f.unlink()  # SAM2 masks replace the label images
    r = extract_recording(rec, config=ExtractCfg(mask_source="sam2"))
    _check_accuracy(r, Recording.open(rec).ground_truth())


def test_occluded_frames_skipped_interpolated_and_named(cup_recording, tmp_path):
    from jfto_drake.perception.extract import ExtractCfg, ExtractionWarning, extract_recording
    from jfto_drake.perception.recording import Recording

    rec = _copy(cup_recording, tmp_path / "r", drop=("pointmaps",))
    for k in (6, 7, 8):
        for cam in ("left", "right"):
            f = rec / "sam2" / cam / "1" / f"{k:05d}.png"
            if f.exists():
                f.unlink()  # SAM2 lost the object: empty masks
    with pytest.warns(ExtractionWarning, match=r"\[6, 7, 8\]"):
        r = extract_recording(rec, config=ExtractCfg(mask_source="sam2"))
    assert not r.usable[[6, 7, 8]].any() and r.usable.sum() == N_FRAMES - 3
    gt = Recording.open(rec).ground_truth()
    # filled by geodesic interpolation between frames 5 and 9 (the cup is mid-pour: exact only to first order)
    err = np.linalg.norm(r.X_WO[6:9, :3, 3] - gt["X_WO"][6:9, :3, 3], axis=1)
    assert err.max() < 0.03
    assert np.rad2deg(G.rotation_angle(r.X_WO[6:9, :3, :3], gt["X_WO"][6:9, :3, :3])).max() < 25.0
    from jfto_drake.perception.extract import pose_errors

    e = pose_errors(r.X_WO[r.usable], gt["X_WO"][r.usable])  # the tracked frames keep their accuracy
    assert e["mean_pos_m"] <= 0.005 and e["mean_rot_deg"] <= 2.0, e


def test_too_few_usable_frames_fail_clearly(cup_recording, tmp_path):
    from jfto_drake.perception.extract import ExtractCfg, ExtractionError, extract_recording

    rec = _copy(cup_recording, tmp_path / "r", drop=("pointmaps",))
    for k in range(3, N_FRAMES):
        for cam in ("left", "right"):
            f = rec / "sam2" / cam / "1" / f"{k:05d}.png"
            if f.exists():
                f.unlink()
    with pytest.raises(ExtractionError, match=r"only 3 of 16 frames are usable"):
        extract_recording(rec, config=ExtractCfg(mask_source="sam2"))


def test_planted_icp_divergence_is_detected(cup_recording, tmp_path):
    """Frame 9's object depth is scrambled: ICP cannot fit it; fitness / RMSE flag it."""
    from PIL import Image

    from jfto_drake.perception.extract import ExtractCfg, ExtractionWarning, extract_recording
    from jfto_drake.perception.recording import Recording

    rec = _copy(cup_recording, tmp_path / "r", drop=("pointmaps", "sam2"))
    rng = np.random.default_rng(0)
    for cam in ("left", "right"):
        lab = np.array(Image.open(rec / cam / "label_000009.png"))
        dep = np.array(Image.open(rec / cam / "depth_000009.png")).astype(np.int64)
        m = lab == 1
        dep[m] += rng.integers(-300, 300, int(m.sum()))  # +-3 cm of noise on the object only
        Image.fromarray(dep.astype(np.uint16)).save(rec / cam / "depth_000009.png")
    with pytest.warns(ExtractionWarning, match=r"\[9\]"):
        r = extract_recording(rec, config=ExtractCfg())
    assert not r.usable[9] and "diverged" in r.notes[9]
    assert r.inlier_rmse[9] > 0.0035 or r.fitness[9] < 0.75
    _check_accuracy(r, Recording.open(rec).ground_truth())


def test_recording_errors_are_clear(tmp_path):
    from jfto_drake.perception.recording import Recording, RecordingError

    with pytest.raises(RecordingError, match="recording.json"):
        Recording.open(tmp_path)


@pytest.mark.slow
@pytest.mark.shared
@pytest.mark.parametrize("ycb_name", ["YcbPowerDrill", "YcbMustardBottle"])
def test_ycb_objects_tracked_along_a_demonstration(ycb_dir, tmp_path, ycb_name):
    """Real geometry: a YCB mesh rendered along the drill task's demonstration 0, tracked by ICP."""
    from jfto_drake.data.mesh import sample_surface
    from jfto_drake.perception.extract import extract_recording
    from jfto_drake.perception.obj import read_obj
    from jfto_drake.perception.record import record_demo
    from jfto_drake.perception.recording import Recording

    objs = sorted((ycb_dir / ycb_name).glob("*.obj"))
    assert objs, f"no OBJ under {ycb_dir / ycb_name}"
    V, F = read_obj(objs[0])
    V = V - 0.5 * (V.min(0) + V.max(0))  # object frame at the bounding-box centre
    ds = DemoSet.load(shipped_task_dir("drill"))
    ds = DemoSet(ds.demos, sample_surface(V, F, 4000, np.random.default_rng(0)), ds.scene_points_W, (V, F),
                 ds.metadata)
    rec = record_demo(ds, "drill", tmp_path / ycb_name, 0, n_frames=N_FRAMES)
    r = extract_recording(rec)
    _check_accuracy(r, Recording.open(rec).ground_truth())


@pytest.fixture(scope="module")
def tape_tail_recording(tmp_path_factory):
    """The last 12 frames of metertape demo 0: both cameras look nearly along the reel axis, so
    the rotation about it is fixed only by the thin hook, lock and corner (the case that grew
    to 1.5-1.7 deg error with a 1 px mask erosion)."""
    from jfto_drake.perception.record import record_demo

    ds = DemoSet.load(shipped_task_dir("metertape"))
    out = tmp_path_factory.mktemp("rec") / "tape"
    record_demo(ds, "metertape", out, 0, n_frames=12, start=ds[0].n_frames - 12, seed=3)
    return out


def test_thin_features_fix_the_rotation_about_the_reel_axis(tape_tail_recording):
    """Tracking keeps the thin parts (no mask erosion): rotation error stays at the noise level
    where the eroded masks lost the hook; the error of the eroded run is about the reel axis."""
    from jfto_drake.perception.extract import ExtractCfg, extract_recording
    from jfto_drake.perception.recording import Recording

    gt = Recording.open(tape_tail_recording).ground_truth()["X_WO"]

    def rot_err(cfg):
        r = extract_recording(tape_tail_recording, config=cfg)
        assert r.usable.all()
        w = np.array([G.so3_log(gt[k, :3, :3].T @ r.X_WO[k, :3, :3]) for k in range(len(gt))])
        return np.rad2deg(np.linalg.norm(w, axis=1)), np.rad2deg(w)

    e_new, _ = rot_err(ExtractCfg())
    e_old, w_old = rot_err(ExtractCfg(erode_px=1))
    assert e_new.mean() < 0.6 and e_new.max() < 1.2, e_new
    assert e_old.mean() > e_new.mean() + 0.2, (e_old, e_new)
    # the eroded run's error is mostly about the reel axis (+y of the tape's frame O)
    assert np.mean(np.abs(w_old[:, 1])) > 2.0 * np.mean(np.abs(w_old[:, [0, 2]])), w_old


def test_free_space_margin_accepts_the_true_pose(tape_tail_recording):
    """The true pose sees through no observed surface once the mask has its 1 px margin;
    without the margin its silhouette points are counted, which favoured wrong poses."""
    from jfto_drake.perception.extract import ExtractCfg, _frame_points
    from jfto_drake.perception.recording import Recording
    from jfto_drake.perception.tracking import ObjectTracker

    rec = Recording.open(tape_tail_recording)
    gt = rec.ground_truth()["X_WO"]
    tracker = ObjectTracker(rec.object_model_O())
    for k in (0, 6, 11):
        v1 = _frame_points(rec, k, ExtractCfg(), rec.cameras, False)[3]
        v0 = _frame_points(rec, k, ExtractCfg(free_space_margin_px=0), rec.cameras, False)[3]
        assert tracker.free_space_violation(gt[k], v1) < 1e-3
        assert tracker.free_space_violation(gt[k], v0) > tracker.free_space_violation(gt[k], v1)
