"""Feasibility classifier: held-out accuracy, gradients, ascent, rotation-vector cut, checkpoints."""
from __future__ import annotations

import json

import numpy as np
import pytest

from jfto_drake import geometry as G
from jfto_drake.errors import CheckpointError
from jfto_drake.grasp import GraspModel, GraspModelCfg, check_grasp, gripper_dims
from jfto_drake.grasp.encoding import EncodingCfg, encode, encode_torch
from jfto_drake.grasp.negatives import KIND_POS
from jfto_drake.grasp.refine import ascend_feasibility

SIGMA_SMALL = np.array([0.01] * 3 + [0.15] * 3)  # the hard-negative Sigma_small (std devs)


@pytest.fixture(scope="module")
def dims():
    from jfto_drake.robot import Piper

    return gripper_dims(Piper().gripper)


pytestmark = pytest.mark.slow  # the module's fitted model takes ~70 s CPU (minutes on shared cores)


@pytest.fixture(scope="module")
def fitted(dims):
    """The default GraspModel on the hardest benchmark object (toy_drill: 5000 mesh points
    with the mesh's normals), 20 % of the GPG grasps (with their negatives) held out."""
    import torch
    from threadpoolctl import threadpool_limits

    from jfto_drake.data.objects import make_object
    from jfto_drake.grasp.cloud import mesh_points_normals

    n_threads = torch.get_num_threads()
    torch.set_num_threads(1)      # one thread each for torch and BLAS: far faster on shared cores
    try:
        with threadpool_limits(1):
            P, N = mesh_points_normals(*make_object("toy_drill"), 5000, seed=0)
            model = GraspModel.fit(P, seed=0, gripper=dims, config=GraspModelCfg(), holdout=0.2, normals_O=N)
    finally:
        torch.set_num_threads(n_threads)
    return model


def test_held_out_accuracy_on_toy_drill(fitted):
    """The grasp model's accuracy targets on a benchmark object: held-out accuracy >= 95 % against soft
    and >= 85 % against hard negatives (balanced), >= 90 % of held-out GPG grasps feasible."""
    t = fitted.report["test"]
    print("toy_drill held-out metrics:", json.dumps(t, indent=1), fitted.report.get("calibration"))
    assert t["n_pos"] >= 200 and t["n_hard"] >= 500 and t["n_soft"] >= 500
    assert t["pos_recall"] >= 0.90                 # >= 90 % of held-out GPG grasps feasible
    assert t["soft_balanced_accuracy"] >= 0.95
    assert t["hard_balanced_accuracy"] >= 0.85
    assert t["soft_auc"] >= 0.98 and t["hard_auc"] >= 0.90
    # the hard negatives split by their scale c (c^2 Sigma_small): the parts add up, the
    # issue's Sigma_small set (c = 1) is met alone, and the nearer set is the harder one
    assert t["n_hard_c1"] + t["n_hard_c0.35"] == t["n_hard"]
    assert t["hard_c1_balanced_accuracy"] >= 0.85
    assert t["hard_c0.35_specificity"] < t["hard_c1_specificity"]


def test_feasibility_in_unit_interval_and_matches_torch(fitted):
    import torch

    gres, ds, _, _ = fitted.training_data
    X = ds.X_OG[::97]
    f = fitted.feasibility(X)
    assert np.all((f >= 0) & (f <= 1))
    ft = fitted.feasibility_torch(torch.as_tensor(X)).detach().numpy()
    np.testing.assert_allclose(f, ft, rtol=1e-10, atol=1e-12)


def test_gradient_finite_differences(fitted):
    """feasibility_grad, log_feasibility_grad and logit_grad against central differences
    of f(X exp(h e_i)), and the torch autograd gradient w.r.t. the 4x4 entries."""
    import torch

    rng = np.random.default_rng(3)
    _, ds, _, _ = fitted.training_data
    X = ds.X_OG[rng.choice(len(ds.X_OG), 12, replace=False)]
    h = 1e-6
    for fn, val in ((fitted.feasibility_grad, fitted.feasibility), (fitted.logit_grad, fitted.logit),
                    (fitted.log_feasibility_grad, lambda Y: -np.logaddexp(0.0, -fitted.logit(Y)))):
        _, g = fn(X)
        fd = np.zeros_like(g)
        for i in range(6):
            e = np.zeros(6)
            e[i] = h
            fd[:, i] = (val(G.perturb(X, e)) - val(G.perturb(X, -e))) / (2 * h)
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(fd).max()))
        assert np.abs(g).max() > 1e-3  # a real gradient, not zeros
    Xt = torch.as_tensor(X, dtype=torch.float64).requires_grad_(True)
    fitted.feasibility_torch(Xt).sum().backward()
    D = Xt.grad.numpy()
    for k, (a, b) in enumerate([(0, 3), (1, 2), (2, 0)]):
        Y1, Y2 = X.copy(), X.copy()
        Y1[:, a, b] += h
        Y2[:, a, b] -= h
        np.testing.assert_allclose(D[:, a, b], (fitted.feasibility(Y1) - fitted.feasibility(Y2)) / (2 * h),
                                   rtol=1e-5, atol=1e-7)


def test_gradient_ascent_returns_to_valid_grasps(fitted, dims):
    """From held-out GPG grasps perturbed by eps ~ N(0, Sigma_small) (the hard negatives'
    Sigma) that FAIL the independent check, 100 ascent steps on the logit (line search)
    end at grasps passing it in >= 90 %."""
    gres, ds, _, test = fitted.training_data
    X_pos = ds.X_OG[test & (ds.kind == KIND_POS)]
    rng = np.random.default_rng(11)
    X0 = G.perturb(X_pos, rng.standard_normal((len(X_pos), 6)) * SIGMA_SMALL)
    start_ok = check_grasp(X0, gres.points_O, dims, normals_O=gres.normals_O).valid
    starts = X0[~start_ok]
    assert len(starts) >= 50
    X = ascend_feasibility(fitted, starts, steps=100)
    ok = check_grasp(X, gres.points_O, dims, normals_O=gres.normals_O).valid
    print(f"ascent: {ok.mean():.3f} of {len(starts)} failing starts end valid")
    assert ok.mean() >= 0.90
    assert np.mean(fitted.feasibility(X)[ok] > 0.5) >= 0.98   # and the classifier agrees


def test_mining_starts_per_round(fitted):
    """Each mining round climbs from mining_ratio x the fit set's positives before mining (the
    default, ``mining_fixed_starts``) and every climb's end is added to the training set."""
    r, cfg = fitted.report, GraspModelCfg()
    assert cfg.mining_fixed_starts and r["n_fit_positives_before_mining"] > 0
    assert r["mining_starts"] == [int(cfg.mining_ratio * r["n_fit_positives_before_mining"])] * cfg.mining_rounds
    assert r["n_mined"] == sum(r["mining_starts"])


def test_mining_starts_grow_without_fixed_starts(dims):
    """With ``mining_fixed_starts=False`` a round starts mining_ratio x the positives so far,
    the mined ones included: the first round as with fixed starts, then never fewer; the
    fixed schedule repeats the first round's count (tiny model, a few seconds)."""
    from jfto_drake.data.objects import make_object
    from jfto_drake.grasp import GPGCfg
    from jfto_drake.grasp.cloud import mesh_points_normals

    P, N = mesh_points_normals(*make_object("cup"), 2000, seed=0)
    small = dict(hidden=(16,), epochs=2, mining_rounds=3, mining_epochs=1, mining_steps=3, mining_ratio=0.5,
                 calibration=0.0, gpg=GPGCfg(n_samples=100, max_samples=100))
    runs, infos = {}, []
    for fixed in (True, False):
        m = GraspModel.fit(P, seed=0, gripper=dims, normals_O=N, progress=lambda d, t, info: infos.append(info),
                           config=GraspModelCfg(**small, mining_fixed_starts=fixed))
        runs[fixed] = m.report
    # the fit's own time left: unknown through the first training and the first round's epoch,
    # then what the rounds left would take at the last round's length
    left = [i["left_s"] for i in infos[:5]]
    assert left[:3] == [None, None, None] and all(v is not None and v >= 0.0 for v in left[3:])
    first = int(0.5 * runs[True]["n_fit_positives_before_mining"])
    assert first > 0 and runs[True]["mining_starts"] == [first] * 3
    grow = runs[False]["mining_starts"]
    assert grow[0] == first and all(b >= a for a, b in zip(grow, grow[1:])) and grow[-1] > first
    assert runs[False]["n_mined"] == sum(grow) and runs[True]["n_mined"] == 3 * first
    for r in runs.values():   # each round's share of climbs the independent check accepts
        assert len(r["mining_valid_share"]) == 3 and all(0.0 <= v <= 1.0 for v in r["mining_valid_share"])


def test_ascent_restarts_keep_the_best_logit(fitted):
    """restarts=k climbs 1 + k starts per pose (the pose itself first) and keeps the end with
    the highest logit: never below the plain ascent's end (up to rounding), same shape,
    seeded (same seed -> same poses), restarts=0 is the plain ascent; bad arguments raise."""
    _, ds, _, test = fitted.training_data
    rng = np.random.default_rng(8)
    X0 = G.perturb(ds.X_OG[test & (ds.kind == KIND_POS)][:40], rng.standard_normal((40, 6)) * SIGMA_SMALL)
    X_plain = ascend_feasibility(fitted, X0, steps=30)
    X_r = ascend_feasibility(fitted, X0, steps=30, restarts=3, seed=2)
    assert X_r.shape == X0.shape
    z_plain, z_r = fitted.logit(X_plain), fitted.logit(X_r)
    assert np.all(z_r >= z_plain - 1e-6)
    assert np.mean(z_r > z_plain + 1e-6) > 0.1           # the jittered starts do win sometimes
    np.testing.assert_array_equal(X_r, ascend_feasibility(fitted, X0, steps=30, restarts=3, seed=2))
    np.testing.assert_array_equal(X_plain, ascend_feasibility(fitted, X0, steps=30, restarts=0))
    with pytest.raises(ValueError, match="restarts"):
        ascend_feasibility(fitted, X0, restarts=-1)


def test_ascent_line_search_never_lowers_the_logit(fitted):
    """Line search: every pose's logit is non-decreasing step by step; the plain schedule
    (no line search) also climbs on average but may step back."""
    _, ds, _, _ = fitted.training_data
    rng = np.random.default_rng(5)
    X0 = ds.X_OG[rng.choice(len(ds.X_OG), 64, replace=False)]
    z_prev, X = fitted.logit(X0), X0
    for _ in range(5):
        X = ascend_feasibility(fitted, X, steps=4, step=0.2)
        z = fitted.logit(X)
        assert np.all(z >= z_prev - 1e-12)
        z_prev = z
    assert np.mean(z_prev > fitted.logit(X0) + 1e-6) > 0.5   # most poses really moved up
    z_plain = fitted.logit(ascend_feasibility(fitted, X0, steps=20, line_search=False))
    assert np.mean(z_plain) > np.mean(fitted.logit(X0))
    with pytest.raises(ValueError, match="min_step"):
        ascend_feasibility(fitted, X0, min_step=1.0, step=0.05)


def test_rotation_vector_cut_at_pi():
    """Across angle pi the rotation vector jumps (features far apart) while the matrix
    encoding and the default "axes" encoding move by O(delta): the classifier input is
    continuous."""
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    d = 1e-4
    X1 = G.make_pose(G.so3_exp((np.pi - d) * axis), np.zeros(3))[None]
    X2 = G.make_pose(G.so3_exp((np.pi + d) * axis), np.zeros(3))[None]   # = angle pi - d about -axis
    for rot, expect_jump in (("rotvec", True), ("matrix", False), ("rotvec+matrix", True), ("axes", False)):
        cfg = EncodingCfg(rotation=rot)
        gap = np.abs(encode(X1, cfg) - encode(X2, cfg)).max()
        assert (gap > 0.5) if expect_jump else (gap < 1e-3), (rot, gap)
    assert GraspModelCfg().rotation == "axes"


@pytest.mark.parametrize("rotation", ["matrix", "axes"])
def test_hand_written_gradient_of_each_encoding(rotation):
    """logit_grad (hand-written numpy) against central differences of z(X exp(h e_i)) and
    the torch autograd path, on a random-weight model of each hand-differentiated encoding;
    "axes" gives the same logit for X and the finger-swapped X Rz(pi), "matrix" does not."""
    import torch

    from jfto_drake.grasp.mlp import make_torch_mlp, torch_mlp_weights
    from jfto_drake.grasp.negatives import finger_swapped

    enc = EncodingCfg(center=(0.01, -0.02, 0.03), half_width=0.15, rotation=rotation)
    torch.manual_seed(0)
    model = GraspModel(enc, (32, 32), torch_mlp_weights(make_torch_mlp(enc.dim, (32, 32))))
    rng = np.random.default_rng(4)
    X = G.make_pose(G.random_rotations(9, rng), rng.normal(size=(9, 3)) * 0.05)
    z, g = model.logit_grad(X)
    h = 1e-6
    fd = np.stack([(model.logit(G.perturb(X, h * e)) - model.logit(G.perturb(X, -h * e))) / (2 * h) for e in np.eye(6)], 1)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7)
    assert np.abs(g).max() > 1e-2
    z_t, g_t = model._grad_via_torch(X)
    np.testing.assert_allclose(z, z_t, atol=1e-10)
    np.testing.assert_allclose(g, g_t, rtol=1e-8, atol=1e-10)
    gap = np.abs(model.logit(finger_swapped(X)) - z).max()
    assert (gap < 1e-12) if rotation == "axes" else (gap > 1e-3), gap


def test_thread_count_does_not_change_results():
    """Large batches run as row blocks on ``model.threads`` threads: logits, gradients and
    feasibilities equal bit for bit with 1, 2 and 3 threads (700 poses: the same two row
    blocks, one after the other or at once), the same below the block size, and a bad thread
    count is a clear ValueError. (With blocks that moved with the thread count and the
    whole batch on BLAS's own threads for one, 2 of 700 logits differed by 1e-17 on this
    workplace's AMD EPYC machine.)"""
    import torch

    from jfto_drake.grasp.mlp import make_torch_mlp, torch_mlp_weights
    from jfto_drake.grasp.model import ROW_BLOCKS, THREAD_MIN_ROWS

    enc = EncodingCfg(half_width=0.15, rotation="axes")
    torch.manual_seed(1)
    model = GraspModel(enc, (64, 64), torch_mlp_weights(make_torch_mlp(enc.dim, (64, 64))))
    rng = np.random.default_rng(5)
    X = G.make_pose(G.random_rotations(700, rng), rng.normal(size=(700, 3)) * 0.05)
    assert 700 >= ROW_BLOCKS * THREAD_MIN_ROWS
    out = {}
    for k in (1, 2, 3):
        model.threads = k
        out[k] = (model.logit(X), *model.logit_grad(X), *model.feasibility_grad(X), model.logit(X[:100]))
    for k in (2, 3):
        for a, b in zip(out[1], out[k]):
            np.testing.assert_array_equal(a, b)
    assert out[1][2].shape == (700, 6) and np.abs(out[1][2]).max() > 1e-3
    for bad in (0, 1.5, None):
        model.threads = bad
        with pytest.raises(ValueError, match="threads"):
            model.logit(X)


def test_encoding_dimensions_and_paper_case():
    import torch

    paper = EncodingCfg(rotation="rotvec", n_bands_pos=4, n_bands_rot=4, include_input=False)
    assert paper.dim == 12 * 4                      # the paper's e = 12 K
    X = G.make_pose(G.random_rotations(5, np.random.default_rng(0)), np.random.default_rng(1).normal(size=(5, 3)) * 0.05)
    E = encode(X, paper)
    u = G.pose_to_vec6(X)
    u = np.concatenate([u[:, :3] / (2 * paper.half_width), u[:, 3:] / (2 * np.pi)], 1)
    k = 2                                           # sin(2^k pi u_0) sits at column k
    np.testing.assert_allclose(E[:, k], np.sin(2**k * np.pi * u[:, 0]), atol=1e-12)
    np.testing.assert_allclose(E, encode_torch(torch.as_tensor(X), paper).numpy(), atol=1e-9)
    cfg = EncodingCfg()
    assert encode(X, cfg).shape == (5, cfg.dim) == (5, 2 * (3 * 5 + 9 * 3) + 12)


def test_save_load_round_trip_and_bad_checkpoints(fitted, tmp_path):
    fitted.save(tmp_path / "m")
    m2 = GraspModel.load(tmp_path / "m")
    _, ds, _, _ = fitted.training_data
    X = ds.X_OG[:64]
    np.testing.assert_array_equal(fitted.feasibility(X), m2.feasibility(X))
    assert m2.report["test"]["pos_recall"] == fitted.report["test"]["pos_recall"]
    with pytest.raises(CheckpointError, match="no grasp model"):
        GraspModel.load(tmp_path / "nothing")
    meta = json.loads((tmp_path / "m" / "grasp_model.json").read_text())
    meta["format_version"] = 99
    (tmp_path / "m" / "grasp_model.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="version 99"):
        GraspModel.load(tmp_path / "m")
    meta["format_version"] = 1
    meta["hidden"] = [64, 128, 128]
    (tmp_path / "m" / "grasp_model.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="layer 0"):
        GraspModel.load(tmp_path / "m")


def test_bad_pose_input(fitted):
    with pytest.raises(ValueError, match=r"\(N, 4, 4\)"):
        fitted.feasibility(np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="finite"):
        fitted.feasibility(np.full((1, 4, 4), np.nan))
