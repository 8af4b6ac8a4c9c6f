"""The smooth antipodal (friction-cone) values of grasp_geometry against check_grasp."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake.grasp.grasp_geometry import GraspGeometry, GraspGeometryCfg

from test_planning_grasp_on_object import _box_mesh


@pytest.fixture(scope="module")
def box():
    """Box 3 x 3 x 10 cm (mesh points, normals), the robot's gripper, the GPG pool on it."""
    from jfto_drake.grasp import GPGCfg, gripper_dims, sample_gpg
    from jfto_drake.grasp.cloud import mesh_points_normals
    from jfto_drake.robot import Piper

    P, N = mesh_points_normals(*_box_mesh(0.03, 0.03, 0.10), 3000, seed=0)
    dims = gripper_dims(Piper().gripper)
    X = np.asarray(sample_gpg(P, dims, GPGCfg(), 0, normals_O=N).X_OG)[:48]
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
    assert gg.names[3:5] == ("antipodal_pos", "antipodal_neg")
    assert gg.names[5:] == ("flush_pos", "flush_neg", "opposite")
    assert GraspGeometry(P, dims, GraspGeometryCfg()).names == ("penetration", "centre", "count")
    lo, _ = gg.bounds()
    v0 = gg.values(torch.as_tensor(X[:1]))[0].numpy()
    assert check_grasp(X[:1], P, dims, normals_O=N).valid[0]
    assert np.all(v0[3:5] >= lo[3:5])
    Xt = _turn_x(X[:1], np.deg2rad(40.0))
    assert check_grasp(Xt, P, dims, normals_O=N).failed[0, 4]
    vt = gg.values(torch.as_tensor(Xt))[0].numpy()
    assert np.any(vt[3:5] < lo[3:5])
    # a looser friction cone (mu = 1.2: 50 deg) accepts the same tilt in both
    crit_mu = 1.2
    from jfto_drake.grasp.criteria import GraspCriteria

    assert not check_grasp(Xt, P, dims, criteria=GraspCriteria(mu=crit_mu), normals_O=N).failed[0, 4]
    v_mu = GraspGeometry(P, dims, GraspGeometryCfg(mu=crit_mu), normals_O=N).values(torch.as_tensor(Xt))[0]
    assert np.all(v_mu.numpy()[3:5] >= lo[3:5])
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
        return gg.values(X0 @ D)[0, 3:5].sum()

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
    smooth_ok = np.all(v[:, 3:5] >= lo[3:5], axis=1)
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



# -- flushness ---------------------------------------------------------------------------
def _flush_box_grasp(dims) -> np.ndarray:
    """A planted flush grasp of the 3 x 3 x 10 cm box: closing axis y_G along the box's x (the
    pads on its two x faces), approach z_G along the box's y, x_G along its long axis, G at the
    box centre."""
    X = np.eye(4)
    X[:3, :3] = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])   # columns x_G, y_G, z_G in O
    return X


def _turn_z(X: np.ndarray, angle: float) -> np.ndarray:
    """X @ Rot_z(angle): the grasp turned about its approach axis z_G."""
    c, s = np.cos(angle), np.sin(angle)
    D = np.eye(4)
    D[:2, :2] = [[c, -s], [s, c]]
    return X @ D


def test_flushness_passes_a_flush_box_grasp_and_fails_it_turned_15_deg(box):
    """Planted: the flush box grasp passes the check, the smooth flush bounds and the hard measure
    (no seat rotation); the same grasp turned 15 deg about the approach axis still passes the
    check (inside the 26.6 deg friction cone) but fails the smooth flush bounds, and the hard
    measure says closing would turn the box back by ~15 deg."""
    from jfto_drake.grasp import check_grasp
    from jfto_drake.grasp.criteria import GraspCriteria
    from jfto_drake.grasp.flushness import flushness

    P, N, dims, _ = box
    gg = GraspGeometry(P, dims, GraspGeometryCfg(), normals_O=N)
    lo, hi = gg.bounds()
    X0 = _flush_box_grasp(dims)
    X15 = _turn_z(X0, np.deg2rad(15.0))
    assert check_grasp(np.stack([X0, X15]), P, dims, normals_O=N).valid.all()
    with torch.no_grad():
        v = gg.values(torch.as_tensor(np.stack([X0, X15]))).numpy()
    assert np.all((v[0] >= lo) & (v[0] <= hi)), dict(zip(gg.names, v[0]))
    assert np.all(v[0, 5:7] < 1e-4)                                     # normals along the closing axis
    assert np.all(v[1, 5:7] > hi[5:7])                                  # the 15 deg tilt fails both sides
    np.testing.assert_allclose(np.rad2deg(np.arcsin(np.sqrt(v[1, 5:7]))), 15.0, atol=0.5)
    assert v[1, 7] > hi[7]                                              # first contacts at opposite corners
    assert gg.satisfied(X0[None])[0] and not gg.satisfied(X15[None])[0]
    X_far = X0.copy()
    X_far[:3, 3] += 0.2                                                 # nothing between the pads
    np.testing.assert_array_equal(gg.rank(np.stack([X0, X15, X_far])), [0.0, 1.0, 2.0])  # the starts' rank
    cc = GraspCriteria().cos_cone
    f0, f15 = flushness(X0, P, N, dims.closing_box(), cc), flushness(X15, P, N, dims.closing_box(), cc)
    assert f0.seat_rotation_deg == 0.0 and f0.flush() and max(f0.tilt_pos_deg, f0.tilt_neg_deg) < 0.5
    assert f0.contact_offset_m < 0.003
    assert f15.seat_rotation_deg == pytest.approx(15.0, abs=0.5) and not f15.flush()
    assert min(f15.tilt_pos_deg, f15.tilt_neg_deg) == pytest.approx(15.0, abs=0.5)
    assert f15.contact_offset_m > 0.02
    # the verification reports it (without failing the plan on it)
    from jfto_drake.planning.verify import geometric_grasp_checker

    g15 = geometric_grasp_checker(P, N, dims)(X15)
    assert g15.valid and g15.seat_rotation_deg == pytest.approx(15.0, abs=0.5)


def test_flushness_gradient_matches_finite_differences(box):
    """d(flush_pos, flush_neg, opposite)/d(twist of X_OG) by autograd against central differences,
    at a grasp tilted 2 deg about x_G and 4 deg about z_G and shifted 3 mm (inside every slope)."""
    from jfto_drake.geometry import lie_torch as GT

    P, N, dims, _ = box
    gg = GraspGeometry(P, dims, GraspGeometryCfg(), normals_O=N)
    X0 = _turn_x(_turn_z(_flush_box_grasp(dims), np.deg2rad(4.0)), np.deg2rad(2.0))
    X0[:3, 3] += X0[:3, :3] @ np.array([0.003, 0.0, -0.002])
    X0 = torch.as_tensor(X0)
    f = lambda z: gg.values((X0 @ GT.se3_exp(z))[None])[0, 5:]  # noqa: E731
    xi = torch.zeros(6, dtype=torch.float64)
    J = torch.autograd.functional.jacobian(f, xi).numpy()
    h = 1e-6
    fd = np.stack([(f(torch.tensor(h * e)) - f(torch.tensor(-h * e))).detach().numpy() / (2 * h)
                   for e in np.eye(6)], axis=1)
    assert np.abs(J).max() > 1e-2                                   # the values do move with the grasp
    np.testing.assert_allclose(J, fd, rtol=1e-4, atol=1e-6)


def test_flushness_smooth_bound_agrees_with_the_hard_measure(box):
    """On the box's GPG pool with seeded 3 deg / 10 deg turns about x_G and z_G: the grasps the
    smooth flush bounds accept are flush by the hard measure (seat rotation <= 2 deg) in >= 90%, and
    the hard measure flags (> 2 deg) most (>= 70%) of the ones the bounds reject."""
    from jfto_drake.grasp import check_grasp
    from jfto_drake.grasp.criteria import GraspCriteria
    from jfto_drake.grasp.flushness import flushness

    P, N, dims, X = box
    rng = np.random.default_rng(1)
    Xs = [X]
    for deg in (3.0, 10.0):
        a = np.deg2rad(rng.normal(0.0, deg, (len(X), 2)))
        Xs.append(np.stack([_turn_z(_turn_x(x, ax), az) for x, (ax, az) in zip(X, a)]))
    Xa = np.concatenate(Xs)
    Xa = Xa[check_grasp(Xa, P, dims, normals_O=N).valid]
    gg = GraspGeometry(P, dims, GraspGeometryCfg(), normals_O=N)
    lo, hi = gg.bounds()
    with torch.no_grad():
        v = gg.values(torch.as_tensor(Xa)).numpy()
    smooth_ok = np.all(v[:, 5:] <= hi[5:], axis=1)
    cc = GraspCriteria().cos_cone
    seat = np.array([flushness(x, P, N, dims.closing_box(), cc).seat_rotation_deg for x in Xa])
    assert smooth_ok.sum() >= 10 and (~smooth_ok).sum() >= 10, (smooth_ok.sum(), len(Xa))
    print(f"box: n={len(Xa)}, smooth flush {smooth_ok.sum()}, of them seat <= 2 deg {np.mean(seat[smooth_ok] <= 2):.2f}, "
          f"of the rest seat > 2 deg {np.mean(seat[~smooth_ok] > 2):.2f}")
    assert np.mean(seat[smooth_ok] <= 2.0) >= 0.9
    assert np.mean(seat[~smooth_ok] > 2.0) >= 0.7
