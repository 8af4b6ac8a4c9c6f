"""Distance fields: exact vs brute force, gradients vs finite differences, signedness,
grid interpolation accuracy, torch = numpy, input validation."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake.collision import ExactDistanceField, GridDistanceField, HeightmapSolid, SceneCloudError
from jfto_drake.collision.synthetic import box_surface, table_top, tabletop_scene


@pytest.fixture(scope="module")
def scene() -> np.ndarray:
    return tabletop_scene()


@pytest.fixture(scope="module")
def exact(scene) -> ExactDistanceField:
    return ExactDistanceField(scene)


@pytest.fixture(scope="module")
def grid(exact) -> GridDistanceField:
    return GridDistanceField.from_field(exact, spacing=0.01)


def _brute(points: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d, i = np.empty(len(q)), np.empty(len(q), dtype=np.int64)
    for k in range(0, len(q), 10):  # chunks keep the (10, M) distance matrix small
        D = np.sqrt(((q[k:k + 10, None, :] - points[None, :, :]) ** 2).sum(-1))
        d[k:k + 10], i[k:k + 10] = D.min(axis=1), D.argmin(axis=1)
    return d, i


def test_unsigned_exact_field_matches_brute_force():
    rng = np.random.default_rng(1)
    cloud = rng.uniform(-0.2, 0.2, size=(700, 3))
    f = ExactDistanceField(cloud, signed=False)
    q = rng.uniform(-0.4, 0.4, size=(300, 3))
    d_ref, i_ref = _brute(cloud, q)
    d, g = f.distance_and_gradient(q)
    np.testing.assert_allclose(d, d_ref, atol=1e-12)
    g_ref = (q - cloud[i_ref]) / d_ref[:, None]
    np.testing.assert_allclose(g, g_ref, atol=1e-9)


def _column_reference(solid: HeightmapSolid, q: np.ndarray) -> np.ndarray:
    """Signed distance to the height-map solid by brute force over its unmerged cells.

    Outside: nearest filled column (cell square x (-inf, top]); inside: nearest free point,
    i.e. above a column's top, any empty cell, or outside the map rectangle."""
    nx, ny = solid.top_z.shape
    I, J = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    lo = solid.origin_xy + np.stack([I.ravel(), J.ravel()], axis=1) * solid.cell
    hi, top = lo + solid.cell, solid.top_z.ravel()
    filled = top > solid.floor_z
    x0, x1 = solid.origin_xy, solid.origin_xy + np.array([nx, ny]) * solid.cell
    out = np.empty(len(q))
    for k, p in enumerate(q):
        dxy2 = (np.maximum(np.maximum(lo - p[:2], 0.0), p[:2] - hi) ** 2).sum(axis=1)
        if solid.inside(p[None])[0]:
            dz = np.where(filled, np.maximum(top - p[2], 0.0), 0.0)
            d_map = min((p[:2] - x0).min(), (x1 - p[:2]).min())
            out[k] = -min(np.sqrt((dxy2 + dz ** 2).min()), d_map)
        else:
            dz = np.maximum(p[2] - top[filled], 0.0)
            out[k] = np.sqrt((dxy2[filled] + dz ** 2).min())
    return out


def test_signed_field_is_the_brute_force_distance_to_the_column_solid(exact, scene):
    rng = np.random.default_rng(2)
    q = rng.uniform([-0.35, -0.65, -0.25], [0.85, 0.65, 0.35], size=(300, 3))
    # and points within 2 cm of the surfaces (tops, walls, the box's edges)
    q = np.concatenate([q, exact.surface_W[rng.integers(0, len(exact.surface_W), 300)]
                        + rng.normal(scale=0.01, size=(300, 3))])
    inside = exact.solid.inside(q)
    assert inside.sum() > 50 and (~inside).sum() > 50
    np.testing.assert_allclose(exact.distance(q), _column_reference(exact.solid, q), atol=1e-12)
    # the solid is the height map with tops rounded up to 4 mm (the verifier's boxes)
    raw = HeightmapSolid.from_points(scene, cell=0.01)
    filled = raw.top_z > raw.floor_z
    dz = exact.solid.top_z[filled] - raw.top_z[filled]
    assert dz.min() >= -1e-12 and dz.max() < 0.004 + 1e-9
    assert len(exact.outside_points_W) == 0  # every cloud point lies in the closed solid


def test_box_union_pruning_is_exact():
    from jfto_drake.collision.boxsdf import BoxSet, brute_force_nearest

    rng = np.random.default_rng(7)
    lo = rng.uniform(-0.5, 0.5, (60, 3))
    hi = lo + rng.uniform(0.0, 0.2, (60, 3))
    hi[:5, 2] = 1e6  # some unbounded, as the free-space boxes
    q = rng.uniform(-1.0, 1.0, (5000, 3))
    d, c = BoxSet(lo, hi, tile=0.05).nearest(q)
    d_ref, c_ref = brute_force_nearest(q, lo, hi)
    np.testing.assert_allclose(d, d_ref, atol=1e-12)
    ok = d_ref > 0  # inside a box the nearest point is p itself either way
    np.testing.assert_allclose(c[ok], c_ref[ok], atol=1e-12)


def test_gradients_match_central_differences_away_from_the_medial_axis(exact, grid):
    rng = np.random.default_rng(3)
    q = rng.uniform([-0.25, -0.55, -0.2], [0.75, 0.55, 0.35], size=(600, 3))
    q = np.concatenate([q, exact.surface_W[rng.integers(0, len(exact.surface_W), 300)]
                        + rng.normal(scale=0.01, size=(300, 3))])
    # away from the medial axis: the gradient is the same 0.1 mm away along every axis
    g0 = exact.gradient(q)
    smooth = np.all([np.abs(exact.gradient(q + s * 1e-4 * e) - g0).max(axis=1) < 0.05
                     for e in np.eye(3) for s in (-1, 1)], axis=0)
    q = q[smooth & (np.abs(exact.distance(q)) > 5e-3)][:200]
    assert len(q) >= 150
    h = 1e-6
    for f, tol in ((exact, 1e-6), (grid, 1e-6)):
        g = f.gradient(q)
        fd = np.stack([(f.distance(q + h * e) - f.distance(q - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
        # the grid's gradient is discontinuous across cell faces: skip points within h of one
        if f is grid:
            u = (q - grid.origin_W) / grid.spacing
            ok = np.all(np.abs(u - np.round(u)) > 1e-3, axis=1)
            g, fd = g[ok], fd[ok]
        np.testing.assert_allclose(g, fd, atol=tol)
    np.testing.assert_allclose(np.linalg.norm(exact.gradient(q), axis=1), 1.0, atol=1e-9)


def test_inside_the_table_the_distance_is_negative_and_the_gradient_points_out(exact, grid):
    # 5, 10, 20 cm under the middle of the table top (only its top surface is in the cloud)
    q = np.array([[0.0, 0.3, -0.05], [0.0, 0.3, -0.10], [0.0, 0.3, -0.20]])
    for f in (exact, grid):
        d, g = f.distance_and_gradient(q)
        np.testing.assert_allclose(d, [-0.05, -0.10, -0.20], atol=2e-3)
        assert np.all(g[:, 2] > 0.99)  # straight up, out of the table
    # inside the box standing on the table (its top at 0.15 m, rounded up to a multiple of
    # 4 mm above the floor at -0.3 m: 0.152 m): out through the top
    d, g = exact.distance_and_gradient(np.array([[0.35, -0.20, 0.14]]))
    assert exact.solid.floor_z == pytest.approx(-0.3)
    assert d[0] == pytest.approx(-(np.ceil(0.45 / 0.004) * 0.004 - 0.3 - 0.14), abs=1e-9) and g[0, 2] > 0.99
    # an unsigned field would push the same point down, deeper into the table
    unsigned = ExactDistanceField(table_top(), signed=False)
    assert unsigned.gradient(q)[0, 2] < -0.99


def test_field_is_continuous_across_the_unobserved_side_wall(exact):
    # the table's front edge at x = 0.8 (plus up to one cell of fill); walk through it 5 cm down
    x = np.linspace(0.78, 0.84, 601)
    q = np.column_stack([x, np.full_like(x, 0.1), np.full_like(x, -0.05)])
    d = exact.distance(q)
    assert d[0] < 0 < d[-1]
    assert np.max(np.abs(np.diff(d))) <= 1e-4 + 1e-12  # 1-Lipschitz: no jump at the wall


def test_grid_field_accuracy_against_exact(exact, grid):
    rng = np.random.default_rng(4)
    q = rng.uniform([-0.3, -0.6, -0.25], [0.8, 0.6, 0.45], size=(20000, 3))
    de, dg = exact.distance(q), grid.distance(q)
    err = np.abs(de - dg)
    near = np.abs(de) < 0.05
    # nodes farther than exact_band (0.1 m) come from a 4x coarser exact grid
    assert err[np.abs(de) < grid.exact_band].max() < 0.01
    assert err.max() < 0.02                        # whole workspace
    assert np.quantile(err[near], 0.99) < 0.003    # near surfaces
    band = (de > 0.015) & (de < 0.05)              # where a sphere's clearance decides
    assert err[band].max() < 0.003


def test_torch_paths_equal_numpy_paths(exact, grid):
    rng = np.random.default_rng(5)
    q = rng.uniform([-0.7, -1.0, -0.3], [1.2, 1.0, 0.9], size=(500, 3))  # some outside the grid
    for f in (exact, grid):
        qt = torch.tensor(q, requires_grad=True)
        d = f.distance_torch(qt)
        d.sum().backward()
        dn, gn = f.distance_and_gradient(q)
        np.testing.assert_allclose(d.detach().numpy(), dn, atol=1e-12)
        np.testing.assert_allclose(qt.grad.numpy(), gn, atol=1e-12)
    # batched leading dims
    qb = torch.tensor(q[:120].reshape(2, 3, 20, 3))
    np.testing.assert_allclose(grid.distance_torch(qb).numpy().ravel(), grid.distance(q[:120]), atol=1e-12)
    # beyond the grid: d(clamp) + offset, at least the exact distance there
    far = np.array([[0.2, 0.0, 0.9]])
    assert grid.distance(far)[0] >= exact.distance(far)[0] - 1e-9


def test_heightmap_boxes_cover_the_solid(scene):
    rng = np.random.default_rng(6)
    q = rng.uniform([-0.35, -0.65, -0.3], [0.85, 0.65, 0.3], size=(5000, 3))

    def in_boxes(c, s):  # noqa: ANN001, ANN202
        lo, hi = c - s / 2, c + s / 2
        return np.any(np.all((q[:, None] > lo) & (q[:, None] < hi), axis=-1), axis=1)

    solid = HeightmapSolid.from_points(scene, cell=0.01)
    inside = solid.inside(q) & (q[:, 2] > solid.floor_z)
    np.testing.assert_array_equal(in_boxes(*solid.boxes(height_quantum=0.0)), inside)
    c, s = solid.boxes()  # tops rounded up to 4 mm: a superset, at most 4 mm taller
    inb = in_boxes(c, s)
    assert np.all(inb[inside]) and np.all(q[inb & ~inside, 2] - solid.column_top(q[inb & ~inside]) < 0.004 + 1e-9)
    assert len(c) < 50  # a flat table, a box and a disc merge into few boxes
    noisy = HeightmapSolid.from_points(tabletop_scene(noise=0.0015), cell=0.01)
    assert len(noisy.boxes()[0]) < 400  # sensor noise does not shatter the table into cells


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(SceneCloudError, match=r"\(N, 3\)"):
        ExactDistanceField(np.zeros((5, 2)))
    with pytest.raises(SceneCloudError, match="empty"):
        ExactDistanceField(np.zeros((0, 3)))
    with pytest.raises(SceneCloudError, match="NaN"):
        ExactDistanceField(np.array([[0.0, 0.0, np.nan]]))
    f = ExactDistanceField(box_surface((0, 0, 0.05), (0.1, 0.1, 0.1)))
    with pytest.raises(SceneCloudError, match="p_W"):
        f.distance(np.zeros(3))
    with pytest.raises(SceneCloudError, match="spacing"):
        GridDistanceField.from_field(f, spacing=0.0)


def test_grid_field_on_a_benchmark_scene_cloud():
    """The shipped solder scene (depth-camera cloud: noise, 1.2 cm voxels, a tilted tube)."""
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import shipped_task_dir

    d = shipped_task_dir("solder")
    if not (d / "task.json").is_file():
        pytest.skip(f"benchmark task not generated at {d}")
    exact = ExactDistanceField(DemoSet.load(d).scene_points_W)
    grid = GridDistanceField.from_field(exact)
    rng = np.random.default_rng(0)
    near = exact.surface_W[rng.integers(0, len(exact.surface_W), 20000)] + rng.normal(scale=0.02, size=(20000, 3))
    near = near[near[:, 2] > exact.solid.floor_z]
    de = exact.distance(near)
    err = np.abs(grid.distance(near) - de)
    m, band = np.abs(de) < 0.05, (de > 0.015) & (de < 0.05)
    assert err[m].max() < 0.01 and np.quantile(err[m], 0.99) < 0.005
    assert np.quantile(err[band], 0.99) < 0.002 and err[band].max() < 0.006
    # the exact field is continuous and 1-Lipschitz near the surfaces (the old field, a
    # nearest-sample distance signed by the solid, jumped by up to 6.9 mm here)
    u = rng.normal(size=near.shape)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    jump = np.abs(exact.distance(near + 5e-4 * u) - de)[m]
    assert jump.max() <= 5e-4 + 1e-12
    np.testing.assert_allclose(np.linalg.norm(exact.gradient(near[m]), axis=1), 1.0, atol=1e-9)
