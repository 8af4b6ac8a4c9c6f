"""The task-space demonstration generator: seeded, within a human arm's reach and wrist box,
with variability of the requested size (``jfto_drake.data.tasks.human_motion``)."""
from __future__ import annotations

import numpy as np
import pytest

from jfto_drake import geometry as G
from jfto_drake.data.tasks import human_motion as H
from jfto_drake.errors import JftoError

X_WO0 = G.make_pose(np.eye(3), np.array([0.32, -0.10, 0.0]))
X_OH = G.make_pose(H._rz(0.0) @ G.so3_exp(np.array([np.pi / 2, 0.0, 0.0])), np.array([0.0, 0.0, 0.05]))
BOX = np.c_[np.random.default_rng(0).uniform(-0.03, 0.03, (500, 2)), np.random.default_rng(1).uniform(0, 0.1, 500)]


def _demo(seed, var=None, arm=None, kf=None, **kw):
    kf = kf or H.pour(X_WO0, [0.35, 0.15, 0.18], tilt_axis_W=(1, 0, 0), angle=1.4)
    return H.human_demo(kf, X_OH, arm or H.HumanArm(), np.random.default_rng(seed), 4.0, var, **kw)


def test_same_seed_reproduces_and_seeds_differ():
    a, b, c = _demo(7, object_points_O=BOX), _demo(7, object_points_O=BOX), _demo(8, object_points_O=BOX)
    np.testing.assert_array_equal(a.X_WO, b.X_WO)
    np.testing.assert_array_equal(a.t, b.t)
    n = min(len(a.t), len(c.t))
    assert np.abs(a.X_WO[:n, :3, 3] - c.X_WO[:n, :3, 3]).max() > 5e-3
    # the object rests at its start pose and the demonstration reaches the intent's end (within noise)
    assert np.linalg.norm(a.X_WO[0, :3, 3] - X_WO0[:3, 3]) < 5e-3
    assert np.linalg.norm(a.X_WO[-1, :3, 3] - (X_WO0[:3, 3] + [0, 0, 0.01])) < 5e-3


def test_reach_and_wrist_limits_hold():
    arm = H.HumanArm(shoulder_W=(0.70, 0.0, 0.35), reach_m=0.45, wrist_lo=(-0.5, -0.3, -0.6), wrist_hi=(0.5, 0.3, 0.6))
    # a carry far to the left (outside this short reach) with a large tilt (outside this wrist box)
    kf = H.pour(X_WO0, [0.25, 0.35, 0.20], tilt_axis_W=(1, 0, 0), angle=1.9)
    d = _demo(3, arm=arm, kf=kf, var=H.Variability(path_std_m=0.03, rot_std_rad=0.2), tracking_noise=False)
    assert d.clipped["reach"] > 0 and d.clipped["wrist"] > 0   # the limits were active
    r = np.linalg.norm(d.X_WH[:, :3, 3] - np.asarray(arm.shoulder_W), axis=1)
    assert r.max() <= arm.reach_m + 1e-9 and r.min() >= arm.min_reach_m - 1e-9
    w = G.so3_log(np.einsum("ji,tjk->tik", d.X_WH[0, :3, :3], d.X_WH[:, :3, :3]))
    assert np.all(w >= np.asarray(arm.wrist_lo) - 1e-6) and np.all(w <= np.asarray(arm.wrist_hi) + 1e-6)
    # the object rides in the hand
    np.testing.assert_allclose(d.X_WO @ X_OH, d.X_WH, atol=1e-9)


def test_floor_holds():
    kf = H.carry(X_WO0, [0.30, 0.20, 0.0], height=0.005)   # a skim just above the table: variability dips under it
    d = _demo(5, kf=kf, var=H.Variability(path_std_m=0.03), object_points_O=BOX, tracking_noise=False)
    assert d.clipped["floor"] > 0
    assert H._lowest_z(d.X_WO, BOX).min() >= -1e-9


@pytest.mark.parametrize("rms", [0.02, 0.05])
def test_time_warp_is_monotone_with_the_requested_rms(rms):
    s = np.linspace(0, 1, 301)
    for seed in range(5):
        u = H.time_warp(s, rms, np.random.default_rng(seed))
        assert u[0] == 0.0 and abs(u[-1] - 1.0) < 1e-12 and np.all(np.diff(u) > 0)
        assert np.sqrt(np.mean((u - s) ** 2)) == pytest.approx(rms, rel=1e-9)


def test_path_variability_has_the_requested_size():
    var = H.Variability(time_warp=0.0, duration_std=0.0, path_std_m=0.015, rot_std_rad=0.0)
    arm = H.HumanArm(reach_m=5.0, min_reach_m=0.0)
    kf = [H.Keyframe(0.0, X_WO0[:3, 3], X_WO0[:3, :3], 1.0), H.Keyframe(1.0, X_WO0[:3, 3] + [0, 0.2, 0.1], None, 1.0)]
    a = _demo(11, var=var, arm=arm, kf=kf, tracking_noise=False)
    b = _demo(11, var=H.Variability(0.0, 0.0, 0.0, 0.0), arm=arm, kf=kf, tracking_noise=False)
    dev = a.X_WO[:, :3, 3] - b.X_WO[:, :3, 3]
    np.testing.assert_allclose(dev, a.dp_W, atol=1e-12)
    # freedom 1 throughout: the envelope is sqrt(sin(pi s)), of mean square about 2/pi
    s = np.linspace(0, 1, len(a.t))
    assert np.sqrt(np.mean(np.sum(dev ** 2, 1))) == pytest.approx(0.015 * np.sqrt(np.mean(np.sin(np.pi * s))), rel=1e-9)
    assert 0.011 < np.sqrt(np.mean(np.sum(dev ** 2, 1))) < 0.013
    assert np.abs(dev[[0, -1]]).max() < 1e-12


def test_bad_keyframes_and_arms_are_refused():
    with pytest.raises(JftoError, match="s = 0"):
        H.human_demo([H.Keyframe(0.1, [0, 0, 0], np.eye(3))], X_OH, H.HumanArm(), np.random.default_rng(0), 2.0)
    with pytest.raises(JftoError, match="min_reach_m"):
        H.HumanArm(reach_m=0.1, min_reach_m=0.2)
    with pytest.raises(JftoError, match="wrist box"):
        H.human_demo(H.lift(X_WO0) + [H.Keyframe(1.0, [0.3, 0, 0.2])], X_OH, H.HumanArm(),
                     np.random.default_rng(0), 2.0, R_WH_neutral=G.so3_exp(np.array([0, 0, 2.5])))


def test_wrist_neutral_is_the_mean_and_refuses_a_turn_past_the_box():
    """Keyframes turning the object by +-a about z_H: the neutral is the middle rotation (the chordal
    mean), and the grasp is refused once a exceeds the box's roll half-width minus the margin."""
    X_OH_z = np.eye(4)   # H = O: the object's z axis is the hand's roll axis
    R0 = G.so3_exp(np.array([0.3, -0.2, 0.1]))
    arm = H.HumanArm(wrist_lo=(-0.6, -1.2, -1.0), wrist_hi=(0.6, 1.2, 1.0))

    def kfs(a):
        return [H.Keyframe(0.0, [0.3, 0, 0.1], R0 @ G.so3_exp([0, 0, -a])),
                H.Keyframe(0.5, [0.3, 0, 0.2], R0), H.Keyframe(1.0, [0.3, 0, 0.1], R0 @ G.so3_exp([0, 0, a]))]

    R_n = H.wrist_neutral(kfs(0.9), X_OH_z, arm, margin_rad=0.05)
    assert R_n is not None
    assert G.rotation_angle(R_n, R0) < 1e-9
    assert H.wrist_neutral(kfs(0.96), X_OH_z, arm, margin_rad=0.05) is None    # 0.96 > 1.0 - 0.05
    assert H.wrist_neutral(kfs(0.9), X_OH_z, arm, margin_rad=0.15) is None     # 0.9 > 1.0 - 0.15
    # a turn about the narrow deviation axis x_H is refused at a smaller angle than about z_H
    tilt = [H.Keyframe(0.0, [0.3, 0, 0.1], R0 @ G.so3_exp([-0.6, 0, 0])), H.Keyframe(1.0, [0.3, 0, 0.1],
                                                                                    R0 @ G.so3_exp([0.6, 0, 0]))]
    assert H.wrist_neutral(tilt, X_OH_z, arm, margin_rad=0.05) is None
