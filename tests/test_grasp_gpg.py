"""GPG sampler and the independent grasp check: closed forms, planted faults, YCB meshes."""
from __future__ import annotations

import numpy as np
import pytest

from jfto_drake import geometry as G
from jfto_drake.grasp import GPGCfg, GraspCriteria, GripperDims, check_grasp, gripper_dims, sample_gpg, sample_gpg_grasps
from jfto_drake.grasp.check import REASONS
from jfto_drake.grasp.cloud import mesh_points_normals, outward_normals
from jfto_drake.grasp.gpg import dedup_grasps


@pytest.fixture(scope="module")
def dims() -> GripperDims:
    from jfto_drake.robot import Piper

    return gripper_dims(Piper().gripper)


def box_cloud(size, n=3000, seed=0):
    """Points (n,3) and outward normals on the surface of a centred box of edge lengths size."""
    rng = np.random.default_rng(seed)
    size = np.asarray(size, float)
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]]).repeat(2)
    face = rng.choice(6, size=n, p=areas / areas.sum())
    P = (rng.random((n, 3)) - 0.5) * size
    N = np.zeros((n, 3))
    axis, sign = face // 2, np.where(face % 2 == 0, 1.0, -1.0)
    P[np.arange(n), axis] = sign * size[axis] / 2
    N[np.arange(n), axis] = sign
    return P, N


def cylinder_cloud(r=0.03, h=0.12, n=3000, seed=0):
    """Points and outward normals on a closed cylinder (axis z, centred)."""
    rng = np.random.default_rng(seed)
    side = rng.random(n) < (2 * np.pi * r * h) / (2 * np.pi * r * h + 2 * np.pi * r * r)
    th = rng.random(n) * 2 * np.pi
    P = np.zeros((n, 3))
    N = np.zeros((n, 3))
    P[side] = np.stack([r * np.cos(th[side]), r * np.sin(th[side]), (rng.random(side.sum()) - 0.5) * h], 1)
    N[side] = np.stack([np.cos(th[side]), np.sin(th[side]), np.zeros(side.sum())], 1)
    cap = ~side
    rr = r * np.sqrt(rng.random(cap.sum()))
    s = np.where(rng.random(cap.sum()) < 0.5, 1.0, -1.0)
    P[cap] = np.stack([rr * np.cos(th[cap]), rr * np.sin(th[cap]), s * h / 2], 1)
    N[cap] = np.stack([0 * s, 0 * s, s], 1)
    return P, N


def top_grasp_of_box(size, depth_below_top=0.01):
    """Hand-made grasp of a centred box: approach -z from above, closing along x."""
    R = np.stack([np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, -1.0])], axis=1)
    return G.make_pose(R, np.array([0.0, 0.0, size[2] / 2 - depth_below_top]))


def test_gripper_dims_come_from_the_model(dims):
    from jfto_drake.robot import Piper

    g = Piper().gripper
    assert dims.max_opening == pytest.approx(np.diff(g.pad_faces_y(g.max_opening))[0])
    assert dims.max_opening <= 0.076 + 1e-9
    assert dims.pad_z == pytest.approx(g.pad_z)
    # the pad faces bound the closing region: no finger box intrudes into it
    lo, hi = dims.closing_box()
    for b_lo, b_hi in dims.finger_boxes:
        overlap = np.all(np.minimum(hi, b_hi) - np.maximum(lo, b_lo) > 1e-6)
        assert not overlap


def test_outward_normals_of_a_box():
    P, N_true = box_cloud((0.05, 0.07, 0.09), n=2500)
    N = outward_normals(P)
    agree = np.einsum("ij,ij->i", N, N_true)
    assert np.mean(agree > 0) > 0.98     # outward, not flipped
    assert np.median(agree) > 0.99       # accurate on the faces (edges blend two faces)


def test_free_paths_match_a_point_by_point_search():
    """The free-side test's offsets (two matrix products per chunk) equal a plain loop over
    the points: nearest point in the 45 deg cone about +n_i and -n_i beyond min_offset."""
    from jfto_drake.grasp.cloud import _free_paths

    P, N = cylinder_cloud(n=600, seed=4)
    P = P + np.array([0.4, -0.2, 0.9])                   # away from the origin: no cancellation issue
    N = N * np.where(np.random.default_rng(1).random(len(N)) < 0.3, -1.0, 1.0)[:, None]
    hp, hm = _free_paths(P, N, 1.0, 0.001, chunk=128)
    for i in range(len(P)):
        D = P - P[i]
        a = D @ N[i]
        cone = np.sum(D * D, axis=1) - a * a <= a * a
        up, down = a[cone & (a > 0.001)], -a[cone & (a < -0.001)]
        assert hp[i] == pytest.approx(up.min() if len(up) else np.inf, abs=1e-12)
        assert hm[i] == pytest.approx(down.min() if len(down) else np.inf, abs=1e-12)
    assert np.isfinite(hp).any() and np.isinf(hp).any()  # both cases occur


def test_hand_made_grasp_and_planted_faults(dims):
    size = (0.04, 0.06, 0.15)
    P, N = box_cloud(size, n=6000)
    X = top_grasp_of_box(size)
    ok = check_grasp(X, P, dims, normals_O=N)
    assert ok.valid[0], REASONS[ok.reason[0]]
    shifted = X.copy()
    shifted[:3, 3] += X[:3, 1] * 0.012                      # 12 mm along the closing axis
    deep = X.copy()
    deep[:3, 3] -= X[:3, 2] * -0.06                         # 6 cm further along the approach: palm hits the box
    twisted = X @ G.make_pose(G.so3_exp(np.array([0.0, 0.0, np.pi / 2])), np.zeros(3))
    # 40 deg about the approach: closing 40 deg off the face normals, outside atan(0.5) = 26.6 deg
    tilted = X @ G.make_pose(G.so3_exp(np.array([0.0, 0.0, np.deg2rad(40)])), np.zeros(3))
    away = X.copy()
    away[:3, 3] += np.array([0.0, 0.0, 0.2])                 # nothing between the fingers
    res = check_grasp(np.stack([shifted, deep, tilted, away]), P, dims, normals_O=N)
    assert [REASONS[r] for r in res.reason] == [
        "off_centre", "finger_or_palm_hits_cloud", "not_antipodal", "too_few_points"]
    # rotated by 90 deg about the approach the gripper closes across the 6 cm side: still valid
    assert check_grasp(twisted, P, dims, normals_O=N).valid[0]
    wide_P, wide_N = box_cloud((0.09, 0.09, 0.15), n=6000)
    r = check_grasp(top_grasp_of_box((0.09, 0.09, 0.15)), wide_P, dims, normals_O=wide_N)
    assert REASONS[r.reason[0]] == "finger_or_palm_hits_cloud"  # 9 cm > the 7.5 cm pad gap


def test_check_rejects_fingers_inside_a_solid(dims):
    """An open finger deep inside a hollow-sampled 20 cm cube touches no point: the
    tangent-plane test flags it, and flags nothing for a valid grasp."""
    P, N = box_cloud((0.2, 0.2, 0.2), n=20000)
    R = np.stack([np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, -1.0])], axis=1)
    # G on the +x face 6 cm below the top: the -y finger (toward -x_O) is 4 cm inside the cube
    X = G.make_pose(R, np.array([0.1, 0.0, 0.04]))
    inside = REASONS.index("inside_solid") - 1
    assert check_grasp(X, P, dims, normals_O=N).failed[0, inside]
    size = (0.04, 0.06, 0.15)
    Pb, Nb = box_cloud(size, n=6000)
    assert not check_grasp(top_grasp_of_box(size), Pb, dims, normals_O=Nb).failed[0, inside]


def test_check_friction_monotone(dims):
    P, N = cylinder_cloud()
    X = sample_gpg_grasps(P, dims, mu=1.0, seed=0, n_samples=120, max_samples=120)
    lo = check_grasp(X, P, dims, criteria=GraspCriteria(mu=0.2), normals_O=N).valid
    hi = check_grasp(X, P, dims, criteria=GraspCriteria(mu=1.0), normals_O=N).valid
    assert np.all(hi[lo])           # what passes with mu = 0.2 passes with mu = 1
    assert lo.sum() < hi.sum()      # and the cone matters


def test_check_near_points_and_threads_match_the_whole_cloud(dims):
    """The check tests each grasp on the cloud points within its gripper's reach only, in
    chunks on threads: criteria 1 (a point in a finger or the palm) and 2 (points in the
    closing region) equal a loop over the whole cloud moved into G, pose by pose, and 1 or 3
    threads, any chunk size, give the same result; a bad thread count is a clear error."""
    P, N = cylinder_cloud(n=3000)
    X0 = sample_gpg(P, dims, GPGCfg(max_samples=100), seed=1, normals_O=N).X_OG
    rng = np.random.default_rng(2)
    X = np.concatenate([X0, G.perturb(X0[rng.integers(0, len(X0), 300)],
                                      rng.standard_normal((300, 6)) * np.array([0.01] * 3 + [0.15] * 3)),
                        G.make_pose(G.random_rotations(100, rng), rng.uniform(-0.12, 0.12, (100, 3)))])
    res = check_grasp(X, P, dims, normals_O=N)
    (c_lo, c_hi), crit = dims.closing_box(), GraspCriteria()
    hits, few = np.zeros(len(X), bool), np.zeros(len(X), bool)
    for i, Xi in enumerate(X):
        Q = (P - Xi[:3, 3]) @ Xi[:3, :3]                     # the whole cloud in G
        hits[i] = any(np.all((Q >= lo) & (Q <= hi), axis=1).any() for lo, hi in dims.obstacle_boxes())
        few[i] = np.all((Q >= c_lo) & (Q <= c_hi), axis=1).sum() < crit.min_points
    np.testing.assert_array_equal(res.failed[:, 0], hits)
    np.testing.assert_array_equal(res.failed[:, 1], few)
    assert 0 < hits.sum() < len(X) and 0 < few.sum() < len(X) and 0 < res.valid.sum() < len(X)
    for kw in ({"threads": 1}, {"threads": 3, "chunk": 37}):
        r = check_grasp(X, P, dims, normals_O=N, **kw)
        np.testing.assert_array_equal(r.reason, res.reason)
        np.testing.assert_array_equal(r.failed, res.failed)
    for bad in (0, 2.0):
        with pytest.raises(ValueError, match="threads"):
            check_grasp(X, P, dims, normals_O=N, threads=bad)


def test_gpg_on_a_cylinder_closed_form(dims):
    """>= 200 distinct grasps; side grasps match the closed-form geometry of a circle
    between two pads of z span pad_z."""
    r, mu = 0.03, 0.5
    P, _ = cylinder_cloud(r=r, n=4000)
    res = sample_gpg(P, dims, seed=0)  # normals estimated with open3d
    X = res.X_OG
    assert len(X) >= 200
    assert len(dedup_grasps(X, 0.003, np.deg2rad(8.0))) == len(X)
    assert check_grasp(X, res.points_O, dims, normals_O=res.normals_O).valid.all()
    # side grasps: approach and closing perpendicular to the axis, pads clear of the caps
    across = (np.abs(X[:, 2, 1]) < 0.05) & (np.abs(X[:, 2, 2]) < 0.05) & (np.abs(X[:, 2, 3]) < 0.06 - 0.025)
    assert across.sum() > 30
    # the axis point in the horizontal plane of G (y_G, z_G): centred along y_G ...
    Xa = X[across]
    c_G = np.einsum("nji,nj->ni", Xa[:, :3, :3], -Xa[:, :3, 3])
    assert np.all(np.abs(c_G[:, 1]) <= GraspCriteria().center_tol + 0.002)
    # ... and within r sin(atan mu) of the pads' z span; the width is the circle's extent
    # along y_G over that span: 2 r when the axis is inside it, else 2 sqrt(r^2 - dz^2)
    z0, z1 = dims.pad_z
    dz = np.maximum(0.0, np.maximum(z0 - c_G[:, 2], c_G[:, 2] - z1))
    assert np.all(dz <= r * mu / np.sqrt(1 + mu * mu) + 0.002)
    w_closed = 2 * np.sqrt(r * r - dz * dz)
    assert np.allclose(res.width[across], w_closed, atol=0.003)


def test_gpg_finds_nothing_on_a_20cm_cube(dims):
    P, N = box_cloud((0.2, 0.2, 0.2), n=6000)
    res = sample_gpg(P, dims, GPGCfg(max_samples=300), seed=0)  # 300 reference points, not one grasp
    assert len(res.X_OG) == 0 and res.n_candidates == 0


def test_gpg_threads_do_not_change_the_grasps(dims):
    """The batches run on threads and are collected in order: 1, 2 and 3 threads give the
    same grasps, widths and counts (bit for bit); a bad thread count is a clear error."""
    P, N = cylinder_cloud(n=3000)
    runs = [sample_gpg(P, dims, GPGCfg(max_samples=200, threads=t), seed=3, normals_O=N) for t in (1, 2, 3)]
    assert len(runs[0].X_OG) > 50
    for r in runs[1:]:
        np.testing.assert_array_equal(r.X_OG, runs[0].X_OG)
        np.testing.assert_array_equal(r.width, runs[0].width)
        assert r.n_candidates == runs[0].n_candidates
    for bad in (0, 1.5):
        with pytest.raises(ValueError, match="threads"):
            sample_gpg(P, dims, GPGCfg(threads=bad), normals_O=N)


def test_gpg_bad_input(dims):
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        sample_gpg(np.zeros((10, 2)), dims)
    with pytest.raises(ValueError, match="NaN"):
        sample_gpg(np.full((20, 3), np.nan), dims)
    with pytest.raises(ValueError, match="mu"):
        GraspCriteria(mu=0.0)


YCB = ("YcbPowerDrill", "YcbMustardBottle", "YcbTomatoSoupCan", "YcbScissors")


@pytest.mark.shared
@pytest.mark.parametrize("name", YCB)
def test_gpg_on_ycb_meshes(ycb_dir, dims, name):
    from jfto_drake._open3d import o3d

    path = ycb_dir / name / "mesh.obj"
    if not path.is_file():
        pytest.skip(f"{path} absent")
    m = o3d.io.read_triangle_mesh(str(path))
    P, N = mesh_points_normals(np.asarray(m.vertices), np.asarray(m.triangles), 4000, seed=0)
    res = sample_gpg(P, dims, GPGCfg(max_samples=300), seed=0, normals_O=N)
    assert len(res.X_OG) >= 50
    assert check_grasp(res.X_OG, res.points_O, dims, normals_O=res.normals_O).valid.all()


def test_outward_normals_of_thin_shells():
    """The bowl (6 mm wall) and the cup (3 mm wall): the free-side test orients the cloud's
    normals like the mesh's (one sign propagated over the neighbour graph got ~55 %)."""
    from jfto_drake.data.objects import make_object
    from jfto_drake.grasp.cloud import voxel_representatives

    for name, need in (("bowl", 0.95), ("cup", 0.93)):
        P0, N0 = mesh_points_normals(*make_object(name), 5000, seed=0)
        keep = voxel_representatives(P0, 0.003)
        agree = np.einsum("ij,ij->i", outward_normals(P0[keep]), N0[keep]) > 0
        assert agree.mean() >= need, (name, agree.mean())


def test_gpg_on_the_bowl_from_its_cloud_only(dims):
    """Thin shell, no mesh normals: >= 50 valid grasps (independent check on the same
    estimated normals), and sample_gpg_grasps passes given normals through unchanged."""
    from jfto_drake.data.objects import make_object, object_points

    P = object_points("bowl", 5000, seed=0)
    res = sample_gpg(P, dims, seed=0)
    assert len(res.X_OG) >= 50, len(res.X_OG)
    assert check_grasp(res.X_OG, res.points_O, dims, normals_O=res.normals_O).valid.all()
    # thin-part pinches exist (the 6 mm wall and tab, measured over the pads' 46 mm span)
    assert np.sum(res.width <= 0.012) >= 10
    Pm, Nm = mesh_points_normals(*make_object("bowl"), 3000, seed=1)
    X_given = sample_gpg_grasps(Pm, dims, mu=0.5, seed=0, normals_O=Nm, max_samples=200)
    X_ref = sample_gpg(Pm, dims, GPGCfg(max_samples=200), seed=0, normals_O=Nm).X_OG
    np.testing.assert_array_equal(X_given, X_ref)
    with pytest.raises(ValueError, match="normals_O shape"):
        sample_gpg_grasps(Pm, dims, normals_O=Nm[:10])


@pytest.mark.parametrize("n_points", [3000, 600])
def test_check_skipping_the_inside_test_keeps_every_label(dims, n_points):
    """``every_test=False`` (the training labels' check) runs the inside-the-solid test only
    for grasps that pass the five others; on seeded GPG grasps, their Sigma_small
    perturbations and random poses it gives the same valid and reason as the full check,
    the same first five columns of ``failed``, and the same sixth where the others pass."""
    P, N = cylinder_cloud(n=n_points, seed=3)
    X0 = sample_gpg(P, dims, GPGCfg(max_samples=100), seed=4, normals_O=N).X_OG
    rng = np.random.default_rng(5)
    X = np.concatenate([X0, G.perturb(X0[rng.integers(0, len(X0), 1500)],
                                      rng.standard_normal((1500, 6)) * np.array([0.01] * 3 + [0.15] * 3)),
                        G.make_pose(G.random_rotations(500, rng), rng.uniform(-0.1, 0.1, (500, 3)))])
    full = check_grasp(X, P, dims, normals_O=N)
    lazy = check_grasp(X, P, dims, normals_O=N, every_test=False)
    np.testing.assert_array_equal(lazy.valid, full.valid)
    np.testing.assert_array_equal(lazy.reason, full.reason)
    np.testing.assert_array_equal(lazy.failed[:, :5], full.failed[:, :5])
    rest = ~full.failed[:, :5].any(1)
    np.testing.assert_array_equal(lazy.failed[rest, 5], full.failed[rest, 5])
    assert not lazy.failed[~rest, 5].any()
    counts = full.counts()
    assert 0.05 * len(X) < counts["valid"] < 0.9 * len(X)
    assert counts["finger_or_palm_hits_cloud"] > 100 and full.failed[:, 5].sum() > 100   # the inside test runs
