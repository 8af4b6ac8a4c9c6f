"""Checks 1-5 of the SE(3) flow density (seeded, CPU, small models).

Numbers are printed (run with -s to see them) so the closing note quotes measured values.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import spearmanr

from jfto_drake import geometry as G
from jfto_drake.density import FlowDensity
from jfto_drake.density.refine import ascend_log_prob

from _density_synth import bimodal_task, demo_task, displaced, mixture_log_density, mixture_sample, phase_modes

S_T, S_R, W = 0.02, 0.15, [0.6, 0.4]


@pytest.fixture(scope="module", autouse=True)
def _one_torch_thread():
    """Small batched ops: one thread is faster than two on a shared 2-core machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
PH1 = np.linspace(0, 1, 3)


@pytest.fixture(scope="module")
def mixture_model():
    rng = np.random.default_rng(0)
    X = np.stack([mixture_sample(rng, 300, phase_modes(s), W, S_T, S_R) for s in PH1], 1)
    return FlowDensity.fit_arrays(
        X, PH1, seed=0, fast=False, interpolate_phase=False, bandwidth_t=1e-3, bandwidth_r=1e-3,
        hidden=64, n_iters=2000,
    )


@pytest.fixture(scope="module")
def task_model():
    rng = np.random.default_rng(0)
    X, ph = demo_task(rng)
    return FlowDensity.fit_arrays(X, ph, seed=0), X, ph


# ---------------------------------------------------------------- check 1
def test_check1_density_matches_closed_form(mixture_model):
    m = mixture_model
    rng = np.random.default_rng(10)
    n = 300
    sh = np.repeat(PH1, n)
    Xh = np.concatenate([mixture_sample(rng, n, phase_modes(s), W, S_T, S_R) for s in PH1])
    Xo = np.concatenate([mixture_sample(rng, n, phase_modes(s), W, 2 * S_T, 2 * S_R) for s in PH1])
    lt = np.concatenate([mixture_log_density(Xh[sh == s], phase_modes(s), W, S_T, S_R) for s in PH1])
    lto = np.concatenate([mixture_log_density(Xo[sh == s], phase_modes(s), W, S_T, S_R) for s in PH1])
    le, leo = m.log_prob(Xh, sh, exact=True), m.log_prob(Xo, sh, exact=True)
    gap = le.mean() - lt.mean()
    rho = spearmanr(np.r_[lt, lto], np.r_[le, leo]).correlation
    # importance sampling of the total mass, proposal: the truth widened 1.3x and 3x (defensive mixture)
    n_is = 4000
    lw = []
    for s in PH1:
        modes = phase_modes(s)
        Xq = np.concatenate([mixture_sample(rng, n_is * 3 // 4, modes, W, 1.3 * S_T, 1.3 * S_R), mixture_sample(rng, n_is // 4, modes, W, 3 * S_T, 3 * S_R)])
        lq = np.logaddexp(np.log(0.75) + mixture_log_density(Xq, modes, W, 1.3 * S_T, 1.3 * S_R), np.log(0.25) + mixture_log_density(Xq, modes, W, 3 * S_T, 3 * S_R))
        lw.append(m.log_prob(Xq, np.full(len(Xq), s), exact=True) - lq)
    w = np.exp(np.concatenate(lw))
    mass, se = w.mean(), w.std() / np.sqrt(len(w))
    print(f"\ncheck1: held-out mean log p model {le.mean():.3f} true {lt.mean():.3f} gap {gap:+.3f} nats; "
          f"spearman {rho:.4f}; IS mass {mass:.4f} +- {se:.4f} (n={len(w)})")
    assert abs(gap) <= 0.3
    assert rho >= 0.9
    assert abs(mass - 1.0) <= 0.05


# ---------------------------------------------------------------- check 2
@pytest.mark.slow
def test_check2_two_modes_covered_and_separated():
    rng = np.random.default_rng(0)
    X, ph = bimodal_task(rng)
    m = FlowDensity.fit_arrays(X, ph, seed=0, n_phase=32, bandwidth_t=0.005, bandwidth_r=0.03, fast_iters=1500)
    fr = []
    for s in (0.3, 0.5, 0.7):
        y_mode = 0.15 * np.sin(np.pi * s)
        Xs = m.sample(s, 400, seed=1)
        y = Xs[:, 1, 3]
        fr.append(((y > y_mode / 2).mean(), (y < -y_mode / 2).mean()))
        i = int(round(s * (len(ph) - 1)))
        X_front, X_back = X[0::2, i].copy(), X[1::2, i].copy()
        X_mid = X[:, i].copy()
        X_mid[:, 1, 3] = 0.5 * (X_front[:, 1, 3].mean() + X_back[:, 1, 3].mean())
        X_mid[:, :3, :3] = X[0, i, :3, :3]
        for exact in (True, False):
            lf = m.log_prob(X_front[:1], [s], exact=exact)
            lb = m.log_prob(X_back[:1], [s], exact=exact)
            lm = m.log_prob(X_mid[:1], [s], exact=exact)
            print(f"\ncheck2 s={s} exact={exact}: log p front {lf[0]:.2f} back {lb[0]:.2f} midpoint {lm[0]:.2f}")
            assert lm[0] < min(lf[0], lb[0])
    print("check2 sample fractions (front, back):", [(round(a, 3), round(b, 3)) for a, b in fr])
    for a, b in fr:
        assert a >= 0.3 and b >= 0.3


# ---------------------------------------------------------------- check 3
@pytest.mark.slow  # shares the ~40 s task_model fixture
def test_check3_gradient_ascent_reaches_demonstrations(task_model):
    m, X, ph = task_model
    rng = np.random.default_rng(3)
    n = 200
    i_ph = rng.integers(0, len(ph), n)
    i_d = rng.integers(0, X.shape[0], n)
    X0 = displaced(rng, X[i_d, i_ph])
    Xf, _ = ascend_log_prob(m, X0, ph[i_ph])
    demos_at = X[:, i_ph]  # (n_demos, n, 4, 4)
    dt = np.linalg.norm(demos_at[..., :3, 3] - Xf[None, :, :3, 3], axis=-1)
    da = G.rotation_angle(demos_at[..., :3, :3], Xf[None, :, :3, :3])
    hit = ((dt <= 0.02) & (da <= np.deg2rad(10))).any(0)
    print(f"\ncheck3: {hit.mean() * 100:.1f}% of {n} starts (10-20 cm, 30-60 deg away) end within 2 cm and 10 deg of a demo; "
          f"median final distance to nearest demo {np.median(dt.min(0)) * 100:.2f} cm")
    assert hit.mean() >= 0.95


# ---------------------------------------------------------------- check 4
@pytest.mark.slow  # shares the ~40 s task_model fixture
@pytest.mark.xfail(strict=True, reason="12 demonstrations: a bandwidth from the frames the fast net alone "
                   "overshoots the exact value on some distillation points, and the guard that removes the overshoot "
                   "(from 3 of the data's standard deviations off the nearest demonstration) pulls these poses 0.71 "
                   "nats (mean) below it (the check allows 0.25; without the guard 0.18, but 310 nats over far away). "
                   "docs/decisions.md, the fast path's guard and few demonstrations")
def test_check4_fast_path_faithful(task_model):
    m, X, ph = task_model
    rng = np.random.default_rng(4)
    Xs = X.reshape(-1, 4, 4)
    ss = np.tile(ph, X.shape[0])
    idx = rng.choice(len(Xs), 400, replace=False)
    eps = np.concatenate([rng.normal(size=(400, 3)) * 0.01, rng.normal(size=(400, 3)) * 0.05], 1)  # one bandwidth
    Xp, sp = G.perturb(Xs[idx], eps), ss[idx]
    lf, gf = m.log_prob_and_grad(Xp, sp)
    le, ge = m.log_prob_and_grad(Xp, sp, exact=True)
    mae = np.abs(lf - le).mean()
    cos = (gf * ge).sum(1) / (np.linalg.norm(gf, axis=1) * np.linalg.norm(ge, axis=1))
    Xfar = displaced(rng, Xs[idx])
    ff, fe = m.log_prob(Xfar, sp), m.log_prob(Xfar, sp, exact=True)
    print(f"\ncheck4: support |fast - exact| mean {mae:.3f} nats (max {np.abs(lf - le).max():.3f}); gradient cosine mean "
          f"{cos.mean():.4f}, median {np.median(cos):.4f}, 5th pct {np.percentile(cos, 5):.4f}; far: fast - exact max "
          f"{(ff - fe).max():.1f} nats, fraction fast > exact {(ff > fe).mean():.3f}; support log p range [{le.min():.1f}, {le.max():.1f}], far exact max {fe.max():.1f}")
    assert mae <= 0.25
    assert cos.mean() >= 0.95
    assert np.all(ff <= fe)


# ---------------------------------------------------------------- check 5
@pytest.mark.slow  # shares the ~40 s task_model fixture
@pytest.mark.parametrize("exact", [False, True])
def test_check5_grad_log_prob_finite_differences(task_model, exact):
    m, X, ph = task_model
    rng = np.random.default_rng(5)
    idx = rng.choice(X.shape[0] * X.shape[1], 8, replace=False)
    Xs = X.reshape(-1, 4, 4)[idx]
    Xs = G.perturb(Xs, np.concatenate([rng.normal(size=(8, 3)) * 0.02, rng.normal(size=(8, 3)) * 0.1], 1))
    Xs = np.concatenate([Xs, displaced(rng, Xs[:2])])  # also far points (guard active)
    s = np.tile(ph, X.shape[0])[np.r_[idx, idx[:2]]]
    g = m.grad_log_prob(Xs, s, exact=exact)
    h = 1e-5
    fd = np.zeros_like(g)
    for i in range(6):
        e = np.zeros(6)
        e[i] = h
        fd[:, i] = (m.log_prob(G.perturb(Xs, e), s, exact=exact) - m.log_prob(G.perturb(Xs, -e), s, exact=exact)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-4 * np.abs(fd).max())


@pytest.mark.slow  # shares the ~40 s task_model fixture
def test_log_prob_torch_matches_numpy_and_backpropagates(task_model):
    m, X, ph = task_model
    rng = np.random.default_rng(6)
    Xs = G.perturb(X[:, ::9].reshape(-1, 4, 4), rng.normal(size=(X.shape[0] * 8, 6)) * 0.02)
    s = np.tile(ph[::9], X.shape[0])
    B = 4
    Xt = torch.as_tensor(Xs[: B * 8].reshape(B, 8, 4, 4))
    eps = torch.zeros(B, 8, 6, dtype=torch.float64, requires_grad=True)
    from jfto_drake.geometry import lie_torch as GT

    lp = m.log_prob_torch(Xt @ GT.se3_exp(eps), torch.as_tensor(s[: B * 8].reshape(B, 8)))
    assert lp.shape == (B, 8)
    lp.sum().backward()
    lnp, gnp = m.log_prob_and_grad(Xs[: B * 8], s[: B * 8])
    np.testing.assert_allclose(lp.detach().numpy().reshape(-1), lnp, atol=1e-6)
    np.testing.assert_allclose(eps.grad.numpy().reshape(-1, 6), gnp, rtol=1e-5, atol=1e-5)
    # exact torch path agrees with exact numpy path
    le = m.log_prob_torch(Xt[0], torch.as_tensor(s[:8]), exact=True)
    np.testing.assert_allclose(le.detach().numpy(), m.log_prob(Xs[:8], s[:8], exact=True), atol=1e-8)
