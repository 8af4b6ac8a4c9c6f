"""The simulated object's convex pieces, the scene fixtures and the closing ramp (numbers, no simulation)."""
from __future__ import annotations

import numpy as np
import pytest

from jfto_drake.data.mesh import box, merge, revolve
from jfto_drake.sim.object_shape import ObjectShapeError, convex_hull, convex_pieces, mesh_components, mesh_volume


def test_volume_of_a_box_and_its_hull():
    V, F = box((0.02, 0.03, 0.05))
    np.testing.assert_allclose(mesh_volume(V, F), 0.02 * 0.03 * 0.05, rtol=1e-12)
    Vh, Fh = convex_hull(V)
    np.testing.assert_allclose(mesh_volume(Vh, Fh), 0.02 * 0.03 * 0.05, rtol=1e-12)


def test_two_boxes_are_two_pieces_not_one_hull():
    """An L of two boxes: the pieces are the boxes (total volume exact), the hull is fatter."""
    V, F = merge([box((0.10, 0.02, 0.02), (0.05, 0.0, 0.0)), box((0.02, 0.02, 0.10), (0.0, 0.0, 0.05))])
    assert len(mesh_components(V, F)) == 2
    pieces = convex_pieces(V, F)
    assert len(pieces) == 2
    vol = sum(mesh_volume(*convex_hull(P)) for P in pieces)
    np.testing.assert_allclose(vol, 2 * 0.10 * 0.02 * 0.02, rtol=1e-9)
    assert mesh_volume(*convex_hull(V)) > 1.5 * vol


def test_thin_cup_shell_is_cut_into_wall_pieces():
    """A 3 mm-walled cup (r 35 mm): every piece stays in the wall, none fills the inside."""
    r, h, w = 0.035, 0.095, 0.003
    V, F = revolve(np.array([[r, 0.0], [r, h], [r - w, h], [r - w, w], [0.0, w]]), n_seg=40)
    shell = mesh_volume(V, F)
    np.testing.assert_allclose(shell, np.pi * (r**2 - (r - w) ** 2) * (h - w) + np.pi * r**2 * w, rtol=0.02)
    pieces = convex_pieces(V, F, piece_size_m=0.025)
    assert len(pieces) > 10
    total = sum(mesh_volume(*convex_hull(P)) for P in pieces)
    assert 0.8 * shell < total < 1.3 * shell  # the hull would be ~5x the shell
    # the cup's axis at mid-height is inside no piece
    from scipy.spatial import ConvexHull

    p = np.array([[0.0, 0.0, 0.05], [0.02, 0.0, 0.05]])
    for P in pieces:
        eq = ConvexHull(P).equations
        assert not np.any(np.all(p @ eq[:, :3].T + eq[:, 3] < 0, axis=1))


def test_points_without_faces_are_their_hull_and_bad_input_raises():
    pts = np.random.default_rng(0).normal(size=(50, 3))
    (P,) = convex_pieces(pts, None)
    assert P.shape == (50, 3)
    with pytest.raises(ObjectShapeError, match="vertices"):
        convex_pieces(np.zeros((3, 3)))
    V, F = box((0.01, 0.01, 0.01))
    with pytest.raises(ObjectShapeError, match="faces"):
        convex_pieces(V, F + 100)


def test_clearing_drop_lowers_a_block_cut_into_the_object():
    """A block whose top is 12 mm above the object's bottom must go down 11-12 mm (1 mm steps, 1 mm tolerance)."""
    from jfto_drake.sim.world import _clearing_drop

    block_V, _ = box((0.06, 0.06, 0.10), (0.0, 0.0, 0.05 + 0.012))  # top at z = 0.112
    p_obj = np.array([[x, y, 0.100] for x in (-0.01, 0.0, 0.01) for y in (-0.01, 0.01)])  # object bottom
    dz = _clearing_drop(block_V, p_obj)
    assert 0.011 <= dz <= 0.012 + 1e-9
    assert _clearing_drop(block_V - np.array([0, 0, 0.02]), p_obj) == 0.0


def test_closing_ramp_reaches_zero_at_the_commanded_speed():
    from jfto_drake.sim.config import SimCfg
    from jfto_drake.sim.reference import Reference
    from jfto_drake.sim.timing import time_parameterize

    cfg = SimCfg()
    path = time_parameterize(np.zeros((2, 6)) + np.arange(2)[:, None] * 0.1, np.ones(6), np.ones(6))
    ref = Reference(np.zeros(6), np.zeros(6), path, path, 0.076, 0.3, 1.0, 1.0 + 0.076 / 0.1 + cfg.close_settle_s,
                    5.0, close_speed=0.1)
    assert ref.at(1.0)[3] == pytest.approx(0.076)
    assert ref.at(1.38)[3] == pytest.approx(0.076 - 0.038)
    assert ref.opening_rate(1.38) == pytest.approx(-0.1)
    assert ref.at(1.9)[3] == 0.0 and ref.opening_rate(1.9) == 0.0


def test_approach_opening_widens_only_when_clear():
    """A 4 cm box across the fingers: with the plan's 45 mm the pads clear it by 2.5 mm, so the
    approach opens fully (76 mm) when nothing is near; a wall of points where the wide-open
    fingers would be keeps the plan's opening."""
    from test_sim_standin import get_piper

    from jfto_drake.sim.run import approach_opening

    piper = get_piper()
    X_WG = np.eye(4)
    X_WG[:3, 3] = [0.3, 0.0, 0.2]
    g = np.linspace(-0.02, 0.02, 9)
    box_W = np.array([[0.3 + x, y, 0.2 + z] for x in g for y in (-0.02, 0.02) for z in g])
    assert approach_opening(piper, X_WG, 0.045, box_W) == pytest.approx(2 * piper.finger_travel)
    y_wide = piper.finger_travel + 0.5 * piper.gripper.finger_thickness   # inside the wide-open finger
    wall = np.array([[0.3 + x, s * y_wide, 0.2 + z] for x in g for s in (-1, 1) for z in g])
    assert approach_opening(piper, X_WG, 0.045, np.vstack([box_W, wall])) == 0.045
    assert approach_opening(piper, X_WG, 0.076, box_W) == 0.076
