"""The grasp-geometry values on the culled point sets (``GraspGeometry.active_points``) against
the whole cloud: the same values and gradients, on real task objects, near and far from valid
grasps, one grasp at a time and in padded batches."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch


def _geometry(task: str):
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.grasp.grasp_geometry import GraspGeometry, GraspGeometryCfg
    from jfto_drake.task_models import grasp_gripper, object_normals_O
    from jfto_drake.robot import Piper

    demos = DemoSet.load(resolve_task(task))
    P, N = object_normals_O(demos)
    dims = grasp_gripper(Piper())
    return GraspGeometry(P, dims, GraspGeometryCfg(), normals_O=N), P, N, dims


def _grasps(P, N, dims, seed: int) -> np.ndarray:
    """GPG grasps, the same turned and shifted (seeded, up to ~12 deg and 1 cm), and grasps 10 cm off."""
    from jfto_drake.geometry import lie as L
    from jfto_drake.grasp import GPGCfg, sample_gpg

    X = np.asarray(sample_gpg(P, dims, GPGCfg(), seed, normals_O=N).X_OG)[:12]
    assert len(X) >= 6
    rng = np.random.default_rng(seed)
    Xp = np.stack([x @ L.se3_exp(np.r_[rng.normal(0, 0.005, 3), rng.normal(0, 0.1, 3)]) for x in X])
    Xf = X[:3].copy()
    Xf[:, :3, 3] += np.array([0.10, 0.0, 0.0])
    return np.concatenate([X, Xp, Xf])


@pytest.mark.parametrize("task", ["cup", "drill"])
def test_culled_values_and_gradients_equal_the_whole_clouds(task):
    gg, P, N, dims = _geometry(task)
    full = replace(gg.cfg, cull=False)
    X = torch.as_tensor(_grasps(P, N, dims, seed=1))
    with torch.no_grad():
        v_cull = gg.values(X, cull=True).numpy()
        v_full = gg.values(X, cull=False).numpy()
        v_one = np.concatenate([gg.values(X[i:i + 1], cull=True).numpy() for i in range(len(X))])
    assert np.all(np.isfinite(v_full))
    scale = np.maximum(1.0, np.abs(v_full))
    assert np.max(np.abs(v_cull - v_full) / scale) < 1e-9           # padded batch = whole cloud
    assert np.max(np.abs(v_one - v_full) / scale) < 1e-9            # one grasp at a time = whole cloud
    # the cull does cull: at the GPG grasps most points are left out of the region's terms
    i_box, i_reg = gg.active_points(X[:12])
    assert i_reg is not None and i_reg.shape[1] < 0.6 * len(gg.points_O)
    # gradients w.r.t. a body twist of X_OG, all rows, at a valid and a perturbed grasp
    from jfto_drake.geometry import lie_torch as GT

    for k in (0, 12):
        X0 = X[k]
        J = {}
        for cull in (True, False):
            f = lambda z: gg.values((X0 @ GT.se3_exp(z))[None], cull=cull)[0]  # noqa: E731
            J[cull] = torch.autograd.functional.jacobian(f, torch.zeros(6, dtype=torch.float64)).numpy()
        assert np.abs(J[False]).max() > 1e-3
        np.testing.assert_allclose(J[True], J[False], rtol=1e-8, atol=1e-10 * np.abs(J[False]).max())
    assert full.cull is False and gg.cfg.cull is True                # the default culls


def test_penetration_sees_a_planted_point_in_a_finger():
    """A point planted inside the open finger's box is active for the penetration (and counted the
    same as without culling); the padding entry never is."""
    gg, P, N, dims = _geometry("cup")
    from jfto_drake.grasp.grasp_geometry import GraspGeometry

    X = _grasps(P, N, dims, seed=2)[:1]
    lo, hi = gg.boxes[0].numpy()
    p_G = 0.5 * (lo + hi)                                             # the first finger box's centre
    p_O = X[0, :3, :3] @ p_G + X[0, :3, 3]
    g2 = GraspGeometry(np.vstack([P, p_O]), dims, replace(gg.cfg, n_points=len(P) + 1), normals_O=np.vstack([N, [[1.0, 0.0, 0.0]]]))
    Xt = torch.as_tensor(X)
    i_box, _ = g2.active_points(Xt)
    assert len(P) in set(i_box[0].tolist())                          # the planted point
    with torch.no_grad():
        pen_c, pen_f = g2.values(Xt, cull=True)[0, 0], g2.values(Xt, cull=False)[0, 0]
    assert float(pen_c) > 1e-3 and float(pen_c) == pytest.approx(float(pen_f), rel=1e-12)
