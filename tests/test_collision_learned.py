"""The learned distance field: accuracy against the exact field after a short training
(fresh random points, not the training pool), signedness inside the table, the hashed
grid levels, save/load round trip and checkpoint errors."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from jfto_drake.collision import ExactDistanceField
from jfto_drake.collision.learned import LearnedDistanceField, LearnedFieldConfig, LearnedFieldConfigError
from jfto_drake.collision.synthetic import box_surface, table_top
from jfto_drake.errors import CheckpointError


@pytest.fixture(scope="module")
def scene() -> np.ndarray:
    return np.concatenate([table_top(x=(-0.2, 0.6), y=(-0.4, 0.4), spacing=0.01),
                           box_surface((0.3, 0.1, 0.05), (0.1, 0.1, 0.1), spacing=0.01)])


LEARNED_TEST_TASK = "figure8"


@pytest.mark.slow
def test_learned_field_accuracy_on_a_benchmark_scene():
    """Issue 6's targets on a shipped scene, default config, fresh random points: within 1 cm
    of the exact field over the workspace (met: 7.5 mm measured here), and near surfaces
    (|d| < 5 cm) p99 within 3 mm and mean within 1 mm (met: 2.2 / 0.34 mm), with under 1 % of
    the near points off by more than 3 mm (0.23 % measured). The near-surface *max* target
    (3 mm) is NOT met (6.1 mm measured here; the benchmark measures 4.6-6.3 mm on the 8
    scenes, at kinks of the exact field and inside the solid: issue 6's closing note); the
    7 mm bound below only guards against regressions."""
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import shipped_task_dir

    d = shipped_task_dir(LEARNED_TEST_TASK)
    if not (d / "task.json").is_file():
        pytest.skip(f"benchmark task not generated at {d}")
    torch.set_num_threads(1)
    scene = DemoSet.load(d).scene_points_W
    exact = ExactDistanceField(scene)
    f = LearnedDistanceField.fit(scene, seed=0, exact=exact)
    assert any(f.net.hashed) and not all(f.net.hashed)  # the fine levels are hashed, the coarse dense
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
    assert np.mean(err > 0.003) < 0.01, np.mean(err > 0.003)  # few near points miss 3 mm
    assert np.quantile(err_ws, 0.99) < 0.003, np.quantile(err_ws, 0.99)
    assert err.max() < 0.007, err.max()  # regression bound, not the 3 mm target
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


def test_save_load_round_trip_and_checkpoint_errors(scene, tmp_path):
    cfg = LearnedFieldConfig(steps=5, batch=256, hidden=16, layers=1, levels=3, finest_cell=0.02,
                             log2_table=14, pool=2000)
    f = LearnedDistanceField.fit(scene, seed=3, config=cfg)
    f.save(tmp_path / "field")
    g = LearnedDistanceField.load(tmp_path / "field")
    q = np.random.default_rng(0).uniform(-0.3, 0.6, size=(100, 3))
    np.testing.assert_array_equal(f.distance(q), g.distance(q))
    # gradient (autograd through the hashed/dense trilinear grids and the MLP) vs central differences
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
    meta["format_version"] = 2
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
        LearnedDistanceField.fit(scene, config=LearnedFieldConfig(finest_cell=0.2, coarsest_cell=0.1))
    with pytest.raises(LearnedFieldConfigError, match="steps"):
        LearnedDistanceField.fit(scene, config=LearnedFieldConfig(steps=0))
    with pytest.raises(LearnedFieldConfigError, match="pool"):
        LearnedDistanceField.fit(scene, config=LearnedFieldConfig(pool=1))
    with pytest.raises(LearnedFieldConfigError, match="loss"):
        LearnedDistanceField.fit(scene, config=LearnedFieldConfig(loss="l3"))
    with pytest.raises(LearnedFieldConfigError, match="hard_fraction"):
        LearnedDistanceField.fit(scene, config=LearnedFieldConfig(hard_fraction=1.0))
