"""The learned distance field: accuracy against the exact field after a short training
(fresh random points, not the training pool), signedness inside the table, the hashed
grid levels, save/load round trip and checkpoint errors."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from jfto_drake.collision import ExactDistanceField
from jfto_drake.collision.learned import LearnedDistanceField, LearnedFieldCfg, LearnedFieldConfigError
from jfto_drake.collision.synthetic import box_surface, table_top
from jfto_drake.errors import CheckpointError


@pytest.fixture(scope="module")
def scene() -> np.ndarray:
    return np.concatenate([table_top(x=(-0.2, 0.6), y=(-0.4, 0.4), spacing=0.01),
                           box_surface((0.3, 0.1, 0.05), (0.1, 0.1, 0.1), spacing=0.01)])


LEARNED_TEST_TASK = "figure8"
NEAR_MAX_BOUND_M = 0.003  # the learned field's near-surface target


@pytest.mark.slow
def test_learned_field_accuracy_on_a_benchmark_scene():
    """The learned field's targets on a shipped scene, default config (narrow-band feature grid),
    fresh random points: within 1 cm of the exact field over the workspace (met on all 8
    scenes by the benchmark: 4.0-8.3 mm) and near surfaces (|d| < 5 cm) within 3 mm (the
    benchmark's 20000-sample max is 2.04-3.00 mm over the 8 scenes, seed 0; drill's 2.9996 mm
    is the closest: benchmarks/bench_learned_field.py), p99 within 3 mm, mean within 1 mm. Training
    takes ~5 min of one core (the 3 M-sample pool, 1500 steps)."""
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import shipped_task_dir

    d = shipped_task_dir(LEARNED_TEST_TASK)
    if not (d / "task.json").is_file():
        pytest.skip(f"benchmark task not generated at {d}")
    torch.set_num_threads(1)
    scene = DemoSet.load(d).scene_points_W
    exact = ExactDistanceField(scene)
    f = LearnedDistanceField.fit(scene, seed=0, exact=exact)
    assert set(f.net.grid.kinds) == {"dense", "band"}  # fine levels in the narrow band, coarse dense
    rng = np.random.default_rng(1)  # not the training generator
    lo, hi = f.net.lo_W, f.net.hi_W
    ws = rng.uniform(lo, hi, size=(10000, 3))
    err_ws = np.abs(f.distance(ws) - exact.distance(ws))
    near = exact.surface_W[rng.integers(0, len(exact.surface_W), 10000)] + rng.normal(scale=0.02, size=(10000, 3))
    near = near[near[:, 2] > lo[2]]
    de = exact.distance(near)
    m = np.abs(de) < 0.05
    err = np.abs(f.distance(near[m]) - de[m])
    assert err_ws.max() < 0.01, err_ws.max()
    assert np.quantile(err, 0.99) < 0.003 and err.mean() < 0.001, (np.quantile(err, 0.99), err.mean())
    assert np.quantile(err_ws, 0.99) < 0.003, np.quantile(err_ws, 0.99)
    assert err.max() < NEAR_MAX_BOUND_M, err.max()
    # beyond the box: the clamped value plus the distance to the box (1-Lipschitz extension)
    far = np.array([[hi[0] + 0.5, 0.0, 0.2]])
    np.testing.assert_allclose(f.distance(far), f.distance(np.array([[hi[0], 0.0, 0.2]])) + 0.5, atol=1e-12)
    # inside the table, 10 cm under its top: negative, gradient pointing up (out)
    dd, g = f.distance_and_gradient(np.array([[0.3, -0.2, -0.10]]))
    assert dd[0] < -0.09 and g[0, 2] > 0.8
    # torch path is differentiable and equals the numpy path
    p = torch.tensor(near[:50], requires_grad=True)
    f.distance_torch(p).sum().backward()
    np.testing.assert_allclose(p.grad.numpy(), f.gradient(near[:50]), atol=1e-12)


def test_band_level_allocation_and_zero_outside():
    """A band level stores exactly the blocks within ``band`` of the surface samples (block
    slots against a direct count), its features are the trilinear interpolation of the stored
    nodes (closed form on a planted linear feature), and nodes of unallocated blocks read as
    zero, so the features fade to 0 over one cell at the band's border (continuous)."""
    from jfto_drake.collision.learned_grid import FeatureGrid, band_blocks

    lo, hi = np.zeros(3), np.array([0.4, 0.4, 0.4])
    cell, block, band = 0.01, 2, 0.03
    pts = np.array([[0.2, 0.2, 0.2]])
    slots = band_blocks(pts, lo, hi, cell, block, band)
    # blocks of 2 cm; the point sits in block (10, 10, 10); a band of 3 cm covers 2 blocks each way
    ok = np.argwhere(slots >= 0)
    assert ok.min(axis=0).tolist() == [8, 8, 8] and ok.max(axis=0).tolist() == [12, 12, 12]
    assert len(ok) == 125 and sorted(slots[slots >= 0].tolist()) == list(range(125))
    grid = FeatureGrid(lo, hi, [cell], ["band"], 1, block, [slots], 1)
    rows = grid.rows()["band"]
    assert rows == 125 * block ** 3
    # plant feature = x (m) on every stored node
    B = block
    with torch.no_grad():
        for bx, by, bz in ok:
            s = slots[bx, by, bz]
            for k in range(B ** 3):
                ix = bx * B + k % B
                grid.tables[0][s * B ** 3 + k, 0] = ix * cell
    inner = torch.tensor([[0.2034, 0.1957, 0.2121], [0.17, 0.23, 0.19]], dtype=torch.float64)
    with torch.no_grad():
        feat, off = grid(inner)
    np.testing.assert_allclose(feat[:, 0].numpy(), inner[:, 0].numpy(), atol=1e-12)  # trilinear of a linear field
    assert torch.all(off == 0)
    # beyond the last stored node (x index 25 is in block 12; nodes >= 26 are not stored)
    x = torch.linspace(0.245, 0.275, 31, dtype=torch.float64)
    q = torch.stack([x, torch.full_like(x, 0.2), torch.full_like(x, 0.2)], dim=1)
    with torch.no_grad():
        fx = grid(q)[0][:, 0].numpy()
    np.testing.assert_allclose(fx[x.numpy() >= 0.26], 0.0, atol=1e-15)
    mid = np.isclose(x.numpy(), 0.255)
    np.testing.assert_allclose(fx[mid], 0.5 * 0.25, atol=1e-12)  # halfway between node 25 (0.25) and a zero node
    assert np.abs(np.diff(fx)).max() < 0.25 * 0.001 / cell + 1e-9  # no jump anywhere: at most slope * step


@pytest.mark.parametrize("storage", ["band", "hash"])
def test_save_load_round_trip_and_checkpoint_errors(scene, tmp_path, storage):
    cfg = LearnedFieldCfg(steps=5, batch=256, hidden=16, layers=1, levels=3, finest_cell=0.02,
                             log2_table=14, pool=2000, fine_storage=storage, dense_max_nodes=20000)
    f = LearnedDistanceField.fit(scene, seed=3, config=cfg)
    assert f.net.grid.kinds == ["dense", "dense", storage]
    f.save(tmp_path / "field")
    g = LearnedDistanceField.load(tmp_path / "field")
    q = np.random.default_rng(0).uniform(-0.3, 0.6, size=(100, 3))
    np.testing.assert_array_equal(f.distance(q), g.distance(q))
    # gradient (autograd through the band/hashed/dense trilinear grids and the MLP) vs central differences
    h, grad = 1e-6, f.gradient(q)
    fd = np.stack([(f.distance(q + h * e) - f.distance(q - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(grad, fd, atol=1e-5)
    meta = json.loads((tmp_path / "field" / "config.json").read_text())
    meta["format_version"] = 99
    (tmp_path / "field" / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="format_version"):
        LearnedDistanceField.load(tmp_path / "field")
    with pytest.raises(CheckpointError, match="not found"):
        LearnedDistanceField.load(tmp_path / "missing")
    meta["format_version"] = 3
    meta["config"]["hidden"] = 32  # shapes no longer match the weights
    (tmp_path / "field" / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="does not match"):
        LearnedDistanceField.load(tmp_path / "field")
    del meta["lo_W"]  # the workspace box is part of the checkpoint
    (tmp_path / "field" / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="not a valid"):
        LearnedDistanceField.load(tmp_path / "field")


def test_bad_config_is_rejected(scene):
    with pytest.raises(ValueError, match="finest_cell"):
        LearnedDistanceField.fit(scene, config=LearnedFieldCfg(finest_cell=0.2, coarsest_cell=0.1))
    with pytest.raises(LearnedFieldConfigError, match="steps"):
        LearnedDistanceField.fit(scene, config=LearnedFieldCfg(steps=0))
    with pytest.raises(LearnedFieldConfigError, match="pool"):
        LearnedDistanceField.fit(scene, config=LearnedFieldCfg(pool=1))
    with pytest.raises(LearnedFieldConfigError, match="loss"):
        LearnedDistanceField.fit(scene, config=LearnedFieldCfg(loss="l3"))
    with pytest.raises(LearnedFieldConfigError, match="hard_fraction"):
        LearnedDistanceField.fit(scene, config=LearnedFieldCfg(hard_fraction=1.0))
    with pytest.raises(LearnedFieldConfigError, match="fine_storage"):
        LearnedDistanceField.fit(scene, config=LearnedFieldCfg(fine_storage="octree"))
