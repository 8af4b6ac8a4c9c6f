"""Procedural object meshes and surface sampling: closed forms and geometric checks."""
from __future__ import annotations

import numpy as np
import pytest

from jfto_drake.data.mesh import box, cylinder, mesh_volume, sample_surface, triangle_areas
from jfto_drake.data.objects import GRASP_WIDTHS, OBJECT_NAMES, make_object, object_points

MAX_OPENING = 0.076


def test_box_and_cylinder_closed_forms():
    V, F = box((0.1, 0.2, 0.3), (1.0, 2.0, 3.0))
    assert mesh_volume(V, F) == pytest.approx(0.006, rel=1e-12)
    assert triangle_areas(V, F).sum() == pytest.approx(2 * (0.02 + 0.03 + 0.06), rel=1e-12)
    V, F = cylinder(0.05, 0.2, n_seg=64)
    # inscribed 64-gon prism: area of the polygon times the height
    poly = 0.5 * 64 * 0.05**2 * np.sin(2 * np.pi / 64)
    assert mesh_volume(V, F) == pytest.approx(poly * 0.2, rel=1e-12)


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_objects_outward_sized_and_graspable(name):
    V, F = make_object(name)
    assert V.dtype == np.float64 and F.dtype == np.int64 and F.max() < len(V)
    assert mesh_volume(V, F) > 0  # outward-facing triangles (positive divergence volume)
    ext = V.max(0) - V.min(0)
    assert 0.03 < ext.max() < 0.45, f"{name} extent {ext}"  # hand-held tool sizes, metres
    assert 0 < GRASP_WIDTHS[name] < MAX_OPENING


def test_grasp_widths_match_the_geometry():
    """Width across each graspable part, measured on dense surface samples of the mesh."""
    def width(name, sel, axis):
        P = object_points(name, 40000, seed=0)
        Q = P[sel(P)]
        assert len(Q) > 100
        return Q[:, axis].max() - Q[:, axis].min()

    cases = {
        "hammer": (lambda P: np.abs(P[:, 0]) < 0.12, 1),
        "soldering_iron": (lambda P: (P[:, 0] > -0.055) & (P[:, 0] < -0.04), 1),
        "cup": (lambda P: (P[:, 2] > 0.02) & (P[:, 2] < 0.09) & (P[:, 0] < 0.03), 1),
        "measuring_tape": (lambda P: np.abs(P[:, 0]) < 0.02, 1),
        "saw": (lambda P: (P[:, 0] > -0.03) & (P[:, 0] < 0.03) & (np.abs(P[:, 2]) < 0.015), 1),
        "toy_drill": (lambda P: (P[:, 2] < -0.03) & (P[:, 2] > -0.09), 1),
    }
    for name, (sel, axis) in cases.items():
        w = width(name, sel, axis)
        assert w == pytest.approx(GRASP_WIDTHS[name], abs=2e-3), name
        assert w < MAX_OPENING


def test_sample_surface_is_uniform_by_area_and_on_the_surface():
    V, F = box((0.1, 0.2, 0.4))
    P = sample_surface(V, F, 60000, np.random.default_rng(1))
    # every point lies on a face: one coordinate at +-half extent
    half = np.array([0.05, 0.1, 0.2])
    on = np.isclose(np.abs(P), half, atol=1e-12)
    assert np.all(on.any(axis=1))
    # fraction of points per face pair = face-pair area / total area
    areas = np.array([0.2 * 0.4, 0.1 * 0.4, 0.1 * 0.2]) * 2
    frac = on.mean(axis=0) / on.mean(axis=0).sum()
    np.testing.assert_allclose(frac, areas / areas.sum(), atol=0.01)


def test_sample_surface_rejects_bad_input():
    V, F = box((1, 1, 1))
    with pytest.raises(ValueError, match="positive"):
        sample_surface(V, F, 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="no triangles"):
        sample_surface(V, F[:0], 10, np.random.default_rng(0))
    with pytest.raises(KeyError, match="known objects"):
        make_object("anvil")


def test_object_points_deterministic_and_dense():
    a, b = object_points("toy_drill", 3000, seed=4), object_points("toy_drill", 3000, seed=4)
    assert np.array_equal(a, b) and a.shape == (3000, 3)
    V, _ = make_object("toy_drill")
    assert np.all(a >= V.min(0) - 1e-12) and np.all(a <= V.max(0) + 1e-12)


def test_center_of_mass_and_stable_facets_closed_forms():
    from jfto_drake.data.rest import center_of_mass, rest_pose, stable_facets

    V, F = box((0.1, 0.2, 0.3), (1.0, 2.0, 3.0))
    np.testing.assert_allclose(center_of_mass(V, F), [1.0, 2.0, 3.0], atol=1e-12)
    # an L of two boxes: the centre of mass is the volume-weighted mean of the parts
    from jfto_drake.data.mesh import merge

    a, b = box((0.2, 0.04, 0.04), (0.1, 0.0, 0.02)), box((0.04, 0.04, 0.2), (0.02, 0.0, 0.14))
    Va, Fa = merge([a, b])
    va, vb = 0.2 * 0.04 * 0.04, 0.04 * 0.04 * 0.2
    np.testing.assert_allclose(center_of_mass(Va, Fa), (va * np.array([0.1, 0, 0.02]) + vb * np.array([0.02, 0, 0.14])) / (va + vb), atol=1e-12)
    # a box has 6 stable faces; margin = distance of the centre to the nearest edge of the face
    fs = stable_facets(V, F)
    assert len(fs) == 6 and all(f.margin_m > 0 for f in fs)
    assert min(f.margin_m for f in fs) == pytest.approx(0.05, abs=1e-9)
    X = rest_pose(V, F, (0, 0, -1.0), np.deg2rad(30), (0.3, -0.1), support_z=0.02)
    P = V @ X[:3, :3].T + X[:3, 3]
    assert P[:, 2].min() == pytest.approx(0.02, abs=1e-12)
    np.testing.assert_allclose((X[:3, :3] @ center_of_mass(V, F) + X[:3, 3])[:2], [0.3, -0.1], atol=1e-12)


def test_check_rest_planted_faults():
    from jfto_drake.data.rest import check_rest, rest_pose

    V, F = box((0.1, 0.2, 0.3))
    X = rest_pose(V, F, (0, 0, -1.0), 0.0, (0.3, 0.0))
    assert check_rest(V, F, X, 0.0).ok
    # tilted 10 deg about x: one edge touches (collinear contacts)
    T = X.copy()
    c, s = np.cos(np.deg2rad(10)), np.sin(np.deg2rad(10))
    T[:3, :3] = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ X[:3, :3]
    T[2, 3] -= (V @ T[:3, :3].T + T[:3, 3])[:, 2].min()
    r = check_rest(V, F, T, 0.0)
    assert not r.ok and "collinear" in r.why
    # floating 5 mm above the support: no contact within 2 mm
    U = X.copy()
    U[2, 3] += 0.005
    assert not check_rest(V, F, U, 0.0).ok
    # sunk 5 mm into it
    U[2, 3] -= 0.010
    assert "penetrates" in check_rest(V, F, U, 0.0).why
    # on a block that holds only the box's end: the centre of mass overhangs the block
    P_O = sample_surface(V, F, 3000, np.random.default_rng(0))  # dense points: contacts inside the footprint
    fp = np.array([[0.2, -0.2], [0.27, -0.2], [0.27, 0.2], [0.2, 0.2]])  # box spans x in [0.25, 0.35]
    r = check_rest(V, F, X, 0.0, fp, points_O=P_O)
    assert not r.ok and "outside the support polygon" in r.why
    assert r.com_margin_m == pytest.approx(-0.03, abs=0.005)
    fp[1:3, 0] = 0.40  # the block under all of it
    assert check_rest(V, F, X, 0.0, fp, points_O=P_O).ok
