"""The density's smoothing, chosen from the demonstrations by held-out likelihood.

The flow is trained on a kernel density estimate of the demonstrations' chart coordinates
(:mod:`.chart`): a training draw is a demonstration frame plus Gaussian kernel noise, with
Silverman's variance correction so that the draws keep the demonstrations' covariance::

    z = m_i + A (Z_di - m_i + e),   e ~ N(0, K),   A = S^1/2 (S + K)^-1/2

``Z_di`` frame i of demonstration d, ``m_i`` the mean over demonstrations at that phase, ``S``
the pooled covariance (6x6) of the deviations ``Z_di - m_i``; then ``A (S + K) A^T = S``, so
the smoothing widens every demonstration into a blob of covariance ``A K A^T`` without
widening the density as a whole (an uncorrected kernel adds ``K`` to the covariance).

* kernel ``K = D S D``, ``D = diag(c)`` one multiplier per chart dimension: ``S`` keeps the
  translation-rotation correlations of the data, the multipliers let a dimension that the
  data resolve finely (a second mode along it) get a narrower kernel than its spread;
* score: leave-one-demonstration-out log-likelihood of frames of a demonstration under the
  corrected kernel density estimate built from the *other* demonstrations' frames within
  ``window`` grid points of its phase (the chart is normalised per phase, so neighbouring
  phases are comparable);
* search: one common multiplier on a log grid, then two coordinate sweeps per dimension
  over factors of the current value;
* floor: the blob's standard deviation in dimension k is at least ``floor[k]`` (the
  declared tracking noise, or a fraction of the spread); a dimension whose spread is not
  above its floor is decoupled, gets the floor as its kernel and no correction.

Everything is in chart units; :func:`describe` converts to metres and radians with the
chart's per-phase scales.
"""
from __future__ import annotations

import numpy as np

_LOG_2PI = np.log(2 * np.pi)
_GRID = np.exp(np.linspace(np.log(0.02), np.log(2.0), 15))
_FACTORS = np.array([0.5, 0.7, 0.85, 1.2, 1.4, 2.0])
_R_MAX = 0.98  # floor / spread above which a dimension counts as without spread of its own


def deviations(Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n_demos, T, 6) -> per-phase mean m (T, 6) and deviations Z - m (n_demos, T, 6)."""
    m = Z.mean(0)
    return m, Z - m[None]


def pooled_covariance(Z: np.ndarray) -> np.ndarray:
    """(n_demos, T, 6) -> (6, 6) covariance of the deviations from the per-phase mean."""
    _, Y = deviations(Z)
    n = Y.shape[0]
    return np.einsum("dti,dtj->ij", Y, Y) / (Y.shape[1] * max(n - 1, 1))


def _sqrtm(M: np.ndarray, power: float) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * np.maximum(w, 1e-300) ** power) @ V.T


def correction(S: np.ndarray, K: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """Variance correction ``A`` (6, 6) with ``A (S + K) A^T = S`` on the dimensions with
    spread; identity on the ``flat`` ones (boolean (6,)), which are uncorrelated with the rest."""
    A = np.eye(6)
    k = ~flat
    if k.any():
        Sk, Kk = S[np.ix_(k, k)], K[np.ix_(k, k)]
        A[np.ix_(k, k)] = _sqrtm(Sk, 0.5) @ _sqrtm(Sk + Kk, -0.5)
    return A


class _LooScore:
    """Leave-one-demonstration-out log-likelihood of corrected kernel density estimates."""

    def __init__(self, Y: np.ndarray, window: int, max_eval: int, max_pool: int, seed: int):
        n, T, _ = Y.shape
        demo = np.repeat(np.arange(n), T)
        t = np.tile(np.arange(T), n)
        flat = Y.reshape(-1, 6)
        rng = np.random.default_rng(seed)

        def subset(m):
            return np.arange(len(flat)) if len(flat) <= m else np.sort(rng.choice(len(flat), m, replace=False))

        ev, po = subset(max_eval), subset(max_pool)
        ok = (demo[ev][:, None] != demo[po][None, :]) & (np.abs(t[ev][:, None] - t[po][None, :]) <= window)
        keep = ok.any(1)
        ev, ok = ev[keep], ok[keep]
        self.ye, self.yp = flat[ev], flat[po]
        self.log_ok = np.where(ok, 0.0, -np.inf)
        self.log_count = np.log(ok.sum(1))

    def __call__(self, K: np.ndarray, A: np.ndarray) -> float:
        L = np.linalg.cholesky(A @ K @ A.T)
        ue = np.linalg.solve(L, self.ye.T).T
        up = np.linalg.solve(L, A @ self.yp.T).T
        d2 = (ue * ue).sum(1)[:, None] + (up * up).sum(1)[None, :] - 2 * ue @ up.T
        lk = -0.5 * np.maximum(d2, 0.0) + self.log_ok
        m = lk.max(1, keepdims=True)
        ll = m[:, 0] + np.log(np.exp(lk - m).sum(1)) - self.log_count
        return float(ll.mean() - np.log(np.diag(L)).sum() - 3 * _LOG_2PI)


def choose_kernel(Z: np.ndarray, floor: np.ndarray, window: int = 1, max_eval: int = 400, max_pool: int = 2000,
                  seed: int = 0) -> dict:
    """The smoothing for chart coordinates Z (n_demos, T, 6), all in chart units.

    ``floor`` (6,) the smallest blob standard deviation per chart dimension. Returns
    ``{"K", "A", "S", "m", "flat", "multipliers", "loo_log_lik", "loo_log_lik_grid"}``: the
    kernel, the correction, the pooled covariance, the per-phase mean (T, 6), the dimensions
    without spread of their own, the multipliers, the score and the common-multiplier scan.
    """
    m, Y = deviations(Z)
    S = pooled_covariance(Z)
    sd = np.sqrt(np.maximum(np.diag(S), 1e-24))
    floor = np.asarray(floor, float)
    r = floor / sd
    flat = r > _R_MAX
    S[flat, :] = 0.0
    S[:, flat] = 0.0
    S[flat, flat] = floor[flat] ** 2
    S = S + 1e-12 * np.eye(6)
    # the corrected blob of a diagonal kernel has std sd * c / sqrt(1 + c^2): at least the floor
    c_min = np.where(flat, 1.0, r / np.sqrt(1 - np.minimum(r, _R_MAX) ** 2))
    score = _LooScore(Y, window, max_eval, max_pool, seed)

    def kernel(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = np.where(flat, 1.0, np.maximum(c, c_min))
        K = c[:, None] * S * c[None, :]
        return K, correction(S, K, flat)

    grid = [(float(g), score(*kernel(np.full(6, g)))) for g in _GRID]
    c = np.where(flat, 1.0, np.maximum(np.full(6, grid[int(np.argmax([v for _, v in grid]))][0]), c_min))
    best = score(*kernel(c))
    for _ in range(2):
        for k in np.flatnonzero(~flat):
            for f in _FACTORS:
                trial = c.copy()
                trial[k] = max(c[k] * f, c_min[k])
                v = score(*kernel(trial))
                if v > best + 1e-9:
                    best, c = v, trial
    K, A = kernel(c)
    return {"K": K, "A": A, "S": S, "m": m, "flat": flat, "multipliers": c, "loo_log_lik": best,
            "loo_log_lik_grid": grid}


def describe(K: np.ndarray, A: np.ndarray, sigma_t: np.ndarray, sigma_r: np.ndarray) -> dict:
    """The blob ``A K A^T`` (each demonstration frame's spread in the trained density) in
    metres / radians per axis of the reference frame (median over the phase grid, and the
    range), and its correlation matrix."""
    B = A @ K @ A.T
    sd = np.sqrt(np.diag(B))
    st = np.outer(np.asarray(sigma_t), sd[:3])
    sr = np.outer(np.asarray(sigma_r), sd[3:])
    return {
        "std_t_m": np.median(st, 0).tolist(),
        "std_t_m_range": [float(st.min()), float(st.max())],
        "std_r_rad": np.median(sr, 0).tolist(),
        "std_r_rad_range": [float(sr.min()), float(sr.max())],
        "correlation": (B / np.outer(sd, sd)).tolist(),
    }
