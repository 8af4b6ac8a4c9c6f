"""The flow density at its default settings on analytic laws (``tests/_density_laws.py``), and
the pieces that set its width: the smoothing chosen by leave-one-demonstration-out likelihood,
the variance-corrected training draws, the phase interpolation, and checkpoints of any frame
count. The fits at default settings are slow (~40 s each); the rest runs in seconds.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from scipy.stats import spearmanr

from jfto_drake import geometry as G
from jfto_drake.density import DensityInputError, FlowDensity, FlowDensityCfg
from jfto_drake.density import chart as C
from jfto_drake.density import model as M
from jfto_drake.density import smoothing as SM
from jfto_drake.errors import CheckpointError

import _density_laws as DL

TINY = dict(hidden=16, n_layers=2, n_iters=40, batch_size=64, fast_hidden=8, fast_points=256, fast_iters=30,
            fast_steps=2, exact_steps=2, sample_steps=2)


@pytest.fixture(scope="module", autouse=True)
def _one_torch_thread():
    """Small batched ops: one thread is faster than two on a shared 2-core machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _chart_coords(X: np.ndarray, ph: np.ndarray):
    """Reference and chart coordinates (n_demos, T, 6) of demonstrations, as the fit builds them."""
    ref = C.PhaseReference.from_grid(X, M._CHART_FLOOR_T, M._CHART_FLOOR_R)
    z, _ = C.chart_np(ref, X.reshape(-1, 4, 4), np.tile(ph, X.shape[0]))
    return ref, z.reshape(X.shape[0], len(ph), 6)


# ---------------------------------------------------------------- the laws themselves
def test_law_density_normalised_against_uniform_haar():
    """Law (d)'s closed form integrates to 1: translation drawn from its exact marginal, rotation
    uniform on SO(3) (Haar of mass 1, density 1), so the mean weight is the rotation law's mass."""
    law = DL.LAWS["d"]
    rng = np.random.default_rng(0)
    n = 200_000
    s = rng.random(n)
    u = rng.normal(size=(n, 3)) * law.std()[:3]
    R_M, p_M = DL.mean_pose(s)
    R = Rotation.random(n, random_state=1).as_matrix()
    X = G.make_pose(R, p_M + np.einsum("nij,nj->ni", R_M, u))
    log_u = -0.5 * ((u / law.std()[:3]) ** 2).sum(1) - np.log(law.std()[:3]).sum() - 1.5 * np.log(2 * np.pi)
    w = np.exp(DL.log_density(law, X, s) - log_u)
    mass, se = w.mean(), w.std() / np.sqrt(n)
    assert abs(mass - 1.0) < max(4 * se, 0.02), (mass, se)


# ---------------------------------------------------------------- smoothing choice
@pytest.mark.parametrize("key", ["a", "c"])
def test_chosen_smoothing_beats_the_fixed_floor_held_out(key):
    """On held-out demonstrations the chosen kernel scores higher than the former fixed
    1 cm / 0.05 rad kernel, and no common multiplier of the scan scores higher."""
    X, ph = DL.demos(DL.LAWS[key], np.random.default_rng(0), n_demos=60)
    ref, Z = _chart_coords(X, ph)
    floor = M._smoothing_floor(FlowDensityCfg(), ref, Z)
    sel = SM.choose_kernel(Z, floor, window=1, max_eval=300, max_pool=900)
    _, Y = SM.deviations(Z)
    score = SM._LooScore(Y, 1, 300, 900, 0)
    st, sr = np.median(ref.sigma_t), np.median(ref.sigma_r)
    K_old = np.diag(np.r_[[0.01 / st] * 3, [0.05 / sr] * 3] ** 2)
    old = score(K_old, np.eye(6))
    assert sel["loo_log_lik"] > old + 0.1, (sel["loo_log_lik"], old)
    assert sel["loo_log_lik"] >= max(v for _, v in sel["loo_log_lik_grid"]) - 1e-9
    np.testing.assert_allclose(sel["A"] @ (sel["S"] + sel["K"]) @ sel["A"].T, sel["S"], atol=1e-9)


def test_chosen_smoothing_resolves_two_modes():
    """Law (c): modes 5 cm apart along x (8 mm wide): the blob around each demonstration frame
    is narrower along x than the modes' half distance, and the x multiplier is the smallest
    translation multiplier (the other axes have no structure finer than their spread)."""
    law = DL.LAWS["c"]
    X, ph = DL.demos(law, np.random.default_rng(0), n_demos=60)
    ref, Z = _chart_coords(X, ph)
    sel = SM.choose_kernel(Z, M._smoothing_floor(FlowDensityCfg(), ref, Z), window=1, max_eval=300, max_pool=900)
    d = SM.describe(sel["K"], sel["A"], ref.sigma_t, ref.sigma_r)
    assert d["std_t_m"][0] < 0.0125, d["std_t_m"]
    assert sel["multipliers"][0] < min(sel["multipliers"][1:3]), sel["multipliers"]


def test_floor_from_declared_tracking_noise():
    """A declared tracking noise of 8 mm is the smallest blob: law (a)'s 5 mm axis has no spread
    above it (its kernel is the floor, uncorrected); the other translation axes stay >= 8 mm."""
    X, ph = DL.demos(DL.LAWS["a"], np.random.default_rng(0), n_demos=60)
    ref, Z = _chart_coords(X, ph)
    floor = M._smoothing_floor(FlowDensityCfg(tracking_noise_t=0.008), ref, Z)
    sel = SM.choose_kernel(Z, floor, window=1, max_eval=300, max_pool=900)
    d = SM.describe(sel["K"], sel["A"], ref.sigma_t, ref.sigma_r)
    assert sel["flat"].tolist() == [True, False, False, False, False, False]
    assert d["std_t_m_range"][0] >= 0.008 * 0.999 * ref.sigma_t.min() / np.median(ref.sigma_t)
    np.testing.assert_allclose(d["std_t_m"][0], 0.008, rtol=1e-6)
    assert min(d["std_t_m"][1:]) >= 0.008 * 0.999


def test_declared_tracking_noise_read_and_checked():
    class Meta:
        extra = {"tracking_noise": {"position_m": 0.002, "rotation_rad": 0.01}}

    class Demos:
        metadata = Meta()

    cfg = FlowDensityCfg()
    M._declared_tracking_noise(cfg, Demos())
    assert (cfg.tracking_noise_t, cfg.tracking_noise_r) == (0.002, 0.01)
    Meta.extra = {"tracking_noise": {"position_m": -1.0}}
    with pytest.raises(DensityInputError, match="position_m"):
        M._declared_tracking_noise(FlowDensityCfg(), Demos())
    Meta.extra = {"tracking_noise": {"pos": 0.1}}
    with pytest.raises(DensityInputError, match="tracking_noise must be"):
        M._declared_tracking_noise(FlowDensityCfg(), Demos())
    with pytest.raises(DensityInputError, match="both bandwidth_t and bandwidth_r"):
        FlowDensity.fit_arrays(*DL.demos(DL.LAWS["a"], np.random.default_rng(0), 3, 4), bandwidth_t=0.01, **TINY)


# ---------------------------------------------------------------- training draws
def _draws(Z, L, A, m, interpolate, n=200_000, seed=0):
    T = Z.shape[1]
    d = M._TrainingDraws(Z, np.linspace(0, 1, T), L, A, m, interpolate)
    z, s = d(n, torch.Generator().manual_seed(seed))
    return z.double().numpy(), s.double().numpy()


def test_phase_interpolation_keeps_the_spread_of_independent_frames():
    """Frames drawn independently, N(0, 1) per coordinate: the draws at continuous phases keep
    variance 1 (averaging two neighbouring frames with weights (1-a, a), the former scheme, gives
    E[(1-a)^2 + a^2] = 2/3, computed here too so the check can tell them apart)."""
    rng = np.random.default_rng(0)
    n_demos, T = 50, 9
    Z = rng.normal(size=(n_demos, T, 6))
    Z = (Z - Z.mean(0)) / Z.std(0, ddof=0)  # exactly mean 0, variance 1 per frame
    zero = np.zeros((T, 6, 6))
    z, s = _draws(Z, zero, np.eye(6), np.zeros((T, 6)), True)
    np.testing.assert_allclose(z.var(0), 1.0, atol=0.02)
    mid = np.abs((s * (T - 1)) % 1 - 0.5) < 0.1  # the middle of grid intervals
    np.testing.assert_allclose(z[mid].var(0), 1.0, atol=0.04)
    a = rng.random(200_000)
    i0 = rng.integers(0, T - 1, 200_000)
    d = rng.integers(0, n_demos, 200_000)
    avg = (1 - a)[:, None] * Z[d, i0] + a[:, None] * Z[d, i0 + 1]
    assert avg.var(0).max() < 0.72
    # the frame drawn at phase s is a neighbour of s, with the interpolation weights
    Zc = np.broadcast_to(np.arange(T, dtype=float)[None, :, None], (n_demos, T, 6)).copy()
    zc, sc = _draws(Zc, zero, np.eye(6), np.zeros((T, 6)), True, n=100_000)
    u = sc * (T - 1)
    assert np.all((zc[:, 0] == np.floor(u)) | (zc[:, 0] == np.floor(u) + 1))
    bins = np.digitize(u, np.linspace(0, T - 1, 33))
    for b in np.unique(bins)[1:-1]:
        assert abs(zc[bins == b, 0].mean() - u[bins == b].mean()) < 0.05


def test_variance_corrected_draws_keep_the_covariance():
    """Correlated Gaussian frames smoothed with K = c^2 S: the uncorrected draws have covariance
    S + K, the corrected ones S (``A (S + K) A^T = S``)."""
    rng = np.random.default_rng(1)
    n_demos, T = 200, 5
    Lc = np.tril(rng.normal(size=(6, 6))) + 3 * np.eye(6)
    Z = rng.normal(size=(n_demos, T, 6)) @ Lc.T
    S = SM.pooled_covariance(Z)
    K = 0.5 ** 2 * S
    A = SM.correction(S, K, np.zeros(6, bool))
    m, _ = SM.deviations(Z)
    L = np.broadcast_to(np.linalg.cholesky(K), (T, 6, 6))
    zc, _ = _draws(Z, L, A, m, False)
    zu, _ = _draws(Z, L, np.eye(6), np.zeros((T, 6)), False)
    sd = np.sqrt(np.diag(S))
    assert np.abs(np.cov(zc.T) - S).max() / sd.max() ** 2 < 0.03
    np.testing.assert_allclose(np.diag(np.cov(zu.T)) / np.diag(S), 1.25, rtol=0.03)


# ---------------------------------------------------------------- checkpoints
def test_checkpoint_reload_with_60_frames(tmp_path):
    """fit_arrays with 60 frames (the config's default n_phase is 64) saves a checkpoint that
    loads and evaluates identically, smoothing record included."""
    X, ph = DL.demos(DL.LAWS["a"], np.random.default_rng(0), n_demos=6, T=60)
    m = FlowDensity.fit_arrays(X, ph, seed=0, **TINY)
    assert m.config.n_phase == 60 and m.ref.n == 60
    m.save(tmp_path)
    m2 = FlowDensity.load(tmp_path)
    assert m2.config.n_phase == 60
    assert m2.smoothing == m.smoothing and m.smoothing["mode"] == "chosen"
    assert len(m2.smoothing["std_t_m"]) == 3 and len(m2.smoothing["std_r_rad"]) == 3
    Xs, s = X.reshape(-1, 4, 4), np.tile(ph, X.shape[0])
    np.testing.assert_allclose(m2.log_prob(Xs, s), m.log_prob(Xs, s), atol=1e-10)
    np.testing.assert_allclose(m2.log_prob(Xs[:20], s[:20], exact=True), m.log_prob(Xs[:20], s[:20], exact=True), atol=1e-10)
    # a smoothing record that is not a JSON object is refused, naming the file and the field
    meta = json.loads((tmp_path / "density.json").read_text())
    meta["smoothing"] = [0.01, 0.05]
    (tmp_path / "density.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=r"density\.json.*smoothing"):
        FlowDensity.load(tmp_path)


# ---------------------------------------------------------------- the laws at default settings
def _held_out(law, seed=1, n=1000):
    rng = np.random.default_rng(seed)
    s = rng.random(n)
    Xh = DL.sample(law, rng, s)
    Xp = G.perturb(Xh, rng.normal(size=(n, 6)) * law.std())
    return rng, s, Xh, Xp


@pytest.fixture(scope="module", params=sorted(DL.LAWS))
def fitted(request):
    law = DL.LAWS[request.param]
    X, ph = DL.demos(law, np.random.default_rng(0))
    return law, FlowDensity.fit_arrays(X, ph, seed=0)


@pytest.mark.slow
def test_laws_at_default_settings(fitted):
    """Held-out mean log p within 0.3 nats of the truth and Spearman >= 0.9 (held-out plus
    perturbed poses), both paths; law (b)'s conditional log-ratio within 30%; samples' mean and
    covariance within 10% (worst entry, in the law's standard deviations)."""
    law, m = fitted
    rng, s, Xh, Xp = _held_out(law)
    lt, ltp = DL.log_density(law, Xh, s), DL.log_density(law, Xp, s)
    msg = [law.name]
    for exact in (True, False):
        le, lep = m.log_prob(Xh, s, exact=exact), m.log_prob(Xp, s, exact=exact)
        gap = le.mean() - lt.mean()
        rho = spearmanr(np.r_[lt, ltp], np.r_[le, lep]).correlation
        msg.append(f"exact={exact}: gap {gap:+.3f} spearman {rho:.3f}")
        assert abs(gap) <= 0.3 and rho >= 0.9, msg
    if hasattr(law, "B"):
        v1, v2 = DL.conditional_pairs(law)
        ph = np.repeat(np.linspace(0.05, 0.95, 5), len(v1))
        X1, X2 = DL.to_poses(np.tile(v1, (5, 1)), ph), DL.to_poses(np.tile(v2, (5, 1)), ph)
        true = (DL.log_density(law, X1, ph) - DL.log_density(law, X2, ph)).mean()
        for exact in (True, False):
            ratio = (m.log_prob(X1, ph, exact=exact) - m.log_prob(X2, ph, exact=exact)).mean() / true
            msg.append(f"conditional log-ratio exact={exact}: {ratio:.3f} of {true:.2f}")
            assert abs(ratio - 1) <= 0.3, msg
    phs = np.linspace(0.05, 0.95, 5)
    V = np.concatenate([DL.to_local(m.sample(p, 800, seed=int(100 * p)), np.full(800, p)) for p in phs])
    sd = law.std()
    mean_err = np.max(np.abs(V.mean(0) - law.mean()) / sd)
    cov_err = np.max(np.abs(np.cov(V.T) - law.cov()) / np.outer(sd, sd))
    msg.append(f"samples: mean {mean_err:.3f} cov {cov_err:.3f}")
    assert mean_err <= 0.1 and cov_err <= 0.1, msg
    print("\n" + "; ".join(msg))


@pytest.mark.slow
@pytest.mark.parametrize("d_t, d_r", [(0.01, 0.1), (0.03, 0.3), (0.05, 0.5), (0.1, 1.0)])
def test_laws_fast_path_below_exact_near_the_data(fitted, d_t, d_r):
    """At d_t [m] and d_r [rad] from held-out poses (random directions) the fast path exceeds
    the exact one by > 1 nat on <= 0.5% of poses; 3 cm / 0.3 rad is where the fast net alone
    overshoots most (6-16% of poses on laws a-c without the whitened guard)."""
    law, m = fitted
    rng, s, Xh, _ = _held_out(law)
    n = 1000
    a, b = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    a *= (d_t / np.linalg.norm(a, axis=1))[:, None]
    b *= (d_r / np.linalg.norm(b, axis=1))[:, None]
    Xf = G.make_pose(Xh[:n, :3, :3] @ G.so3_exp(b), Xh[:n, :3, 3] + a)
    over = ((m.log_prob(Xf, s[:n]) - m.log_prob(Xf, s[:n], exact=True)) > 1.0).mean()
    print(f"\n{law.name}: fast > exact + 1 nat at {d_t} m / {d_r} rad on {over:.4f} of poses")
    assert over <= 0.005, (law.name, d_t, d_r, over)


# ---------------------------------------------------------------- the fast net's quadratic term
def test_fast_net_full_precision_numpy_matches_torch():
    """A correlated precision P = 0.1 I + L L^T and a guard measured from three support paths:
    the numpy twin's value and gradient equal torch's (autograd) to float64 rounding."""
    from jfto_drake.density.networks import ScalarNet, phase_features, phase_features_np, scalar_net_np

    torch.manual_seed(0)
    net = ScalarNet(16, 2, 2, n_support=3, n_grid=5).double()
    with torch.no_grad():
        net.curv.copy_(torch.tril(torch.randn(6, 6, dtype=torch.float64)))
        net.guard.copy_(torch.tensor([0.3, 1.0], dtype=torch.float64))
        net.guard_w.copy_(torch.tril(torch.randn(6, 6, dtype=torch.float64)) + 2 * torch.eye(6, dtype=torch.float64))
        net.guard_support.copy_(torch.randn(3, 5, 6, dtype=torch.float64) * 0.5)
    rng = np.random.default_rng(0)
    z, s = rng.normal(size=(50, 6)) * 1.5, rng.random(50)
    s[:3] = [0.0, 1.0, 0.5]  # the grid's ends and a grid point
    zt = torch.as_tensor(z).requires_grad_(True)
    f = net(zt, phase_features(torch.as_tensor(s), 2).double())
    (g,) = torch.autograd.grad(f.sum(), zt)
    fn, gn = scalar_net_np(net.numpy_weights(), z, phase_features_np(s, 2))
    np.testing.assert_allclose(fn, f.detach().numpy(), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(gn, g.numpy(), rtol=1e-9, atol=1e-9)
    P = net.curvature().detach().numpy()
    assert np.abs(P - np.diag(np.diag(P))).max() > 0.1  # the test exercises off-diagonal terms
    assert (net.guard_radius(torch.as_tensor(z), torch.as_tensor(s)) > 1.0).float().mean() > 0.5  # and the guard


def test_checkpoint_with_diagonal_curvature_loads_as_the_same_precision(tmp_path):
    """A fast net saved with the former diagonal curvature 0.1 + softplus(c) (fnet.curv of
    shape (6,)) loads as the precision P = diag(0.1 + softplus(c)) it stood for."""
    from safetensors.torch import load_file, save_file

    X, ph = DL.demos(DL.LAWS["a"], np.random.default_rng(0), n_demos=6, T=8)
    m = FlowDensity.fit_arrays(X, ph, seed=0, **TINY)
    m.save(tmp_path)
    tensors = load_file(str(tmp_path / "density.safetensors"))
    c = torch.linspace(-1.0, 2.0, 6)
    tensors["fnet.curv"] = c
    save_file(tensors, str(tmp_path / "density.safetensors"))
    meta = json.loads((tmp_path / "density.json").read_text())
    meta["shapes"]["fnet.curv"] = [6]
    (tmp_path / "density.json").write_text(json.dumps(meta))
    m2 = FlowDensity.load(tmp_path)
    np.testing.assert_allclose(m2.fnet.curvature().detach().numpy(),
                               np.diag(0.1 + torch.nn.functional.softplus(c).numpy()), rtol=1e-6, atol=1e-7)


def test_checkpoint_with_plain_radius_guard_loads_unchanged(tmp_path):
    """A checkpoint saved before the guard was whitened (no fnet.guard_w, a config with
    fast_guard_margin) loads with its guard in the plain radius |z| and the same values."""
    from safetensors.torch import load_file, save_file

    X, ph = DL.demos(DL.LAWS["a"], np.random.default_rng(0), n_demos=6, T=8)
    m = FlowDensity.fit_arrays(X, ph, seed=0, **TINY)
    assert not torch.equal(m.fnet.guard_w, torch.eye(6))
    m.fnet.guard_w.copy_(torch.eye(6))
    m.fnet.guard_support = torch.zeros(1, 2, 6)
    m.fnet.guard.copy_(torch.tensor([0.5, 1.5]))  # a guard active on most of the poses below
    m._refresh()
    m.save(tmp_path)
    tensors = load_file(str(tmp_path / "density.safetensors"))
    del tensors["fnet.guard_w"], tensors["fnet.guard_support"]
    save_file(tensors, str(tmp_path / "density.safetensors"))
    meta = json.loads((tmp_path / "density.json").read_text())
    del meta["shapes"]["fnet.guard_w"], meta["shapes"]["fnet.guard_support"]
    meta["config"]["fast_guard_margin"] = 2.5
    for k in ("fast_guard_start", "fast_guard_tol"):
        del meta["config"][k]
    (tmp_path / "density.json").write_text(json.dumps(meta))
    m2 = FlowDensity.load(tmp_path)
    np.testing.assert_array_equal(m2.fnet.guard_w.numpy(), np.eye(6))
    Xs, s = X.reshape(-1, 4, 4), np.tile(ph, X.shape[0])
    z, _ = C.chart_np(m.ref, Xs, s)
    assert (np.linalg.norm(z, axis=1) > 1.5).mean() > 0.5
    np.testing.assert_allclose(m2.log_prob(Xs, s), m.log_prob(Xs, s), atol=1e-10)


def test_checkpoint_with_origin_radius_guard_loads_unchanged(tmp_path):
    """A checkpoint whose guard is a whitened radius from the chart origin (no
    fnet.guard_support, a config with fast_guard_quantile) loads with the same values."""
    from safetensors.torch import load_file, save_file

    X, ph = DL.demos(DL.LAWS["a"], np.random.default_rng(0), n_demos=6, T=8)
    m = FlowDensity.fit_arrays(X, ph, seed=0, **TINY)
    m.fnet.guard_support = torch.zeros(1, 2, 6)
    m.fnet.guard.copy_(torch.tensor([0.5, 1.5]))
    m._refresh()
    m.save(tmp_path)
    tensors = load_file(str(tmp_path / "density.safetensors"))
    del tensors["fnet.guard_support"]
    save_file(tensors, str(tmp_path / "density.safetensors"))
    meta = json.loads((tmp_path / "density.json").read_text())
    del meta["shapes"]["fnet.guard_support"], meta["config"]["fast_guard_start"]
    meta["config"]["fast_guard_quantile"] = 0.99
    (tmp_path / "density.json").write_text(json.dumps(meta))
    m2 = FlowDensity.load(tmp_path)
    Xs, s = X.reshape(-1, 4, 4), np.tile(ph, X.shape[0])
    z, _ = C.chart_np(m.ref, Xs, s)
    assert (m.fnet.guard_radius(torch.as_tensor(z).float(), torch.as_tensor(s).float()) > 1.5).float().mean() > 0.3
    np.testing.assert_allclose(m2.log_prob(Xs, s), m.log_prob(Xs, s), atol=1e-10)


def test_checkpoint_support_of_wrong_shape_is_refused(tmp_path):
    from safetensors.torch import load_file, save_file

    X, ph = DL.demos(DL.LAWS["a"], np.random.default_rng(0), n_demos=6, T=8)
    FlowDensity.fit_arrays(X, ph, seed=0, **TINY).save(tmp_path)
    tensors = load_file(str(tmp_path / "density.safetensors"))
    tensors["fnet.guard_support"] = torch.zeros(6, 8, 5)
    save_file(tensors, str(tmp_path / "density.safetensors"))
    with pytest.raises(CheckpointError, match=r"fnet\.guard_support.*\(n_demos, n_phase, 6\)"):
        FlowDensity.load(tmp_path)


def test_guard_spares_a_mode_far_from_the_others():
    """Two modes 30 cm apart, one with a fifth of the demonstrations: the chart origin lies
    near the larger mode, and a guard on the radius from it lands on the smaller mode. The
    guard, measured from the nearest demonstration, is zero on every demonstration frame and
    on most of the small mode's held-out poses (above 0.5 nats on at most a tenth of them;
    four demonstrations leave some held-out poses 3 standard deviations from all of them)."""
    rng = np.random.default_rng(0)
    law = DL.LAWS["a"]
    X, ph = DL.demos(law, rng, n_demos=20, T=16)
    X[:4, :, 0, 3] += 0.30  # the small mode: four demonstrations moved 30 cm along x
    m = FlowDensity.fit_arrays(X, ph, seed=0, **dict(TINY, n_iters=300, fast_iters=300, fast_points=2048))
    Xs, s = X.reshape(-1, 4, 4), np.tile(ph, X.shape[0])
    z, _ = C.chart_np(m.ref, Xs, s)
    zt, st = torch.as_tensor(z).float(), torch.as_tensor(s).float()
    assert float(m.fnet.guard_term(zt, st).abs().max()) == 0.0
    assert m.info["guard_kappa"] > 0  # the guard is active away from the data
    origin = (zt @ m.fnet.guard_w).norm(dim=-1)  # the whitened radius from the chart origin
    # a guard starting at its 99% quantile (the rule this replaces) holds down small-mode frames
    assert bool((origin[: 4 * 16] > torch.quantile(origin, 0.99)).any())
    Xh = DL.sample(law, rng, np.linspace(0.05, 0.95, 50))
    Xh[:, 0, 3] += 0.30
    zh, _ = C.chart_np(m.ref, Xh, np.linspace(0.05, 0.95, 50))
    held = m.fnet.guard_term(torch.as_tensor(zh).float(), torch.linspace(0.05, 0.95, 50)).detach().numpy()
    assert np.median(held) == 0.0 and (held > 0.5).mean() <= 0.1, held
