"""The smooth antipodal (friction-cone) values of grasp_geometry against check_grasp."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake.planning.grasp_geometry import GraspGeometry, GraspGeometryCfg

from test_planning_grasp_on_object import _box_mesh


@pytest.fixture(scope="module")
def box():
    """Box 3 x 3 x 10 cm (mesh points, normals), the robot's gripper, the GPG pool on it."""
    from jfto_drake.grasp import GPGConfig, gripper_dims, sample_gpg
    from jfto_drake.grasp.cloud import mesh_points_normals
    from jfto_drake.robot import Piper

    P, N = mesh_points_normals(*_box_mesh(0.03, 0.03, 0.10), 3000, seed=0)
    dims = gripper_dims(Piper().gripper)
    X = np.asarray(sample_gpg(P, dims, GPGConfig(), 0, normals_O=N).X_OG)[:48]
    assert len(X) >= 8
    return P, N, dims, X


def _turn_x(X: np.ndarray, angle: float) -> np.ndarray:
    """X @ Rot_x(angle): the closing direction y_G tilted by ``angle`` about x_G."""
    c, s = np.cos(angle), np.sin(angle)
    D = np.eye(4)
    D[1:3, 1:3] = [[c, -s], [s, c]]
    return X @ D


def test_antipodal_values_names_and_cone(box):
    """A GPG grasp is antipodal; tilting the closing axis out of the friction cone
    (atan(0.5) = 26.6 deg) fails both the check's test and the smooth values."""
    from jfto_drake.grasp import check_grasp

    P, N, dims, X = box
    gg = GraspGeometry(P, dims, GraspGeometryCfg(), normals_O=N)
    assert gg.names[3:] == ("antipodal_pos", "antipodal_neg")
    assert GraspGeometry(P, dims, GraspGeometryCfg()).names == ("penetration", "centre", "count")
    lo, _ = gg.bounds()
    v0 = gg.values(torch.as_tensor(X[:1]))[0].numpy()
    assert check_grasp(X[:1], P, dims, normals_O=N).valid[0]
    assert np.all(v0[3:] >= lo[3:])
    Xt = _turn_x(X[:1], np.deg2rad(40.0))
    assert check_grasp(Xt, P, dims, normals_O=N).failed[0, 4]
    vt = gg.values(torch.as_tensor(Xt))[0].numpy()
    assert np.any(vt[3:] < lo[3:])
    # a looser friction cone (mu = 1.2: 50 deg) accepts the same tilt in both
    crit_mu = 1.2
    from jfto_drake.grasp.criteria import GraspCriteria

    assert not check_grasp(Xt, P, dims, criteria=GraspCriteria(mu=crit_mu), normals_O=N).failed[0, 4]
    v_mu = GraspGeometry(P, dims, GraspGeometryCfg(mu=crit_mu), normals_O=N).values(torch.as_tensor(Xt))[0]
    assert np.all(v_mu.numpy()[3:] >= lo[3:])
    with pytest.raises(ValueError, match="mu"):
        GraspGeometryCfg(mu=0.0)
    with pytest.raises(ValueError, match="normals_O"):
        GraspGeometry(P, dims, normals_O=N[:10])


def test_antipodal_gradient_matches_finite_differences(box):
    """d(antipodal)/d(rotation about x_G) by autograd against central differences."""
    P, N, dims, X = box
    gg = GraspGeometry(P, dims, GraspGeometryCfg(), normals_O=N)
    X0 = torch.as_tensor(X[:1])
    a = torch.tensor(0.2, dtype=torch.float64, requires_grad=True)   # 11.5 deg: inside the patch's slope

    def f(angle):
        c, s = torch.cos(angle), torch.sin(angle)
        D = torch.eye(4, dtype=torch.float64).clone()
        D = torch.stack([torch.stack([D[0, 0], D[0, 1], D[0, 2], D[0, 3]]),
                         torch.stack([D[1, 0], c, -s, D[1, 3]]),
                         torch.stack([D[2, 0], s, c, D[2, 3]]), D[3]])
        return gg.values(X0 @ D)[0, 3:].sum()

    g, = torch.autograd.grad(f(a), a)
    h = 1e-5
    with torch.no_grad():
        fd = (f(a + h) - f(a - h)) / (2 * h)
    assert float(g) == pytest.approx(float(fd), rel=1e-4, abs=1e-4)


def test_antipodal_agrees_with_check_grasp_on_gpg_pool_and_perturbations(box):
    """False accept / false reject rates of the smooth antipodal bound against the check's
    ``not_antipodal`` on the GPG pool and seeded perturbations (3 mm / 3 deg, 1 cm / 10 deg,
    and tilts about x_G), where the closing region holds points."""
    from jfto_drake.geometry import lie_torch as GT
    from jfto_drake.grasp import check_grasp
    from jfto_drake.grasp.criteria import GraspCriteria

    P, N, dims, X = box
    rng = np.random.default_rng(0)
    Xs = [X, _turn_x(X, np.deg2rad(20.0)), _turn_x(X, np.deg2rad(35.0))]
    for s in (0.003, 0.01):
        D = np.tile(np.eye(4), (len(X), 1, 1))
        D[:, :3, :3] = GT.so3_exp(torch.as_tensor(rng.normal(0, np.deg2rad(1000 * s), (len(X), 3)))).numpy()
        D[:, :3, 3] = rng.normal(0, s, (len(X), 3))
        Xs.append(X @ D)
    Xa = np.concatenate(Xs)
    res = check_grasp(Xa, P, dims, normals_O=N)
    gg = GraspGeometry(P, dims, GraspGeometryCfg(), normals_O=N)
    with torch.no_grad():
        v = gg.values(torch.as_tensor(Xa)).numpy()
    lo, _ = gg.bounds()
    smooth_ok = np.all(v[:, 3:] >= lo[3:], axis=1)
    ok = ~res.failed[:, 4]
    m = ~res.failed[:, 1]                      # the closing region holds points
    assert m.sum() >= 100 and 0.2 < ok[m].mean() < 0.9   # both verdicts are well represented
    false_accept = np.mean(smooth_ok[m] & ~ok[m])
    false_reject = np.mean(~smooth_ok[m] & ok[m])
    print(f"box: n={m.sum()}, false accept {false_accept:.3f}, false reject {false_reject:.3f}")
    assert false_accept <= 0.03 and false_reject <= 0.10, (false_accept, false_reject)
    # the inner form's good count is (up to exp(-shift^2) tails) a lower bound of the check's, so an
    # optimizer on the bound cannot count half-weighted points the check rejects
    R, p = Xa[:, :3, :3], Xa[:, :3, 3]
    Q = (P[None] - p[:, None]) @ R
    c_lo, c_hi = dims.closing_box()
    region = np.all((Q >= c_lo) & (Q <= c_hi), axis=-1)
    Ny = R[:, :, 1] @ N.T
    crit = GraspCriteria()
    with torch.no_grad():
        counts = gg.antipodal_counts(torch.as_tensor(Q), torch.as_tensor(Xa))
    legacy = GraspGeometry(P, dims, GraspGeometryCfg(antipodal_form="legacy", antipodal_margin=2.0), normals_O=N)
    with torch.no_grad():
        v_leg = legacy.values(torch.as_tensor(Xa)).numpy()
    for j, sign in enumerate((1.0, -1.0)):
        y = sign * Q[..., 1]
        ext = np.where(region, y, -np.inf).max(-1, keepdims=True)
        ext = np.where(np.isfinite(ext), ext, 0.0)                   # empty region: no good point
        good = region & (ext - y <= crit.contact_tol) & (sign * Ny >= crit.cos_cone)
        n_good_hard = good.sum(-1)
        n_good_in = counts[j][0].numpy()
        assert np.all(n_good_in[m] <= n_good_hard[m] + 1.0), np.max(n_good_in[m] - n_good_hard[m])
        # planted comparison: the legacy form accepts grasps with fewer check-good points than it needs
        if j == 0:
            assert np.any((v_leg[m, 3] >= 2.0) & (n_good_hard[m] < crit.min_contact_points) | (v_leg[m, 3] >= 2.0) & ~ok[m])

