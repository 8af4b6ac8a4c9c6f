"""Gradient ascent on the learned feasibility over SE(3) (grasp refinement, hard-negative mining).

Each step moves every pose along its body-frame logit gradient g (twist order
(rho, phi)): ``X <- X exp(xi)``, ``xi = s D g / sqrt(g^T D g)`` with the metric
D = diag(l_t^2 I3, l_r^2 I3) (``l_t`` metres, ``l_r`` radians), i.e. a step of length s
in units of (l_t, l_r). The logit z = f(E(X)) is climbed rather than sigma(z): its
gradient does not vanish where the classifier is confidently negative.

Step control: each pose keeps its own step length, starting at ``step``. With
``line_search`` (default) a step that does not raise the pose's logit is refused and
that pose's step halved (down to ``min_step``), and an accepted step grows the next one
by ``grow`` (up to ``step``): the logit never decreases, and the ascent neither
oscillates across a narrow ridge nor crawls. Without it the step shrinks linearly to
10 % of ``step`` over the iterations (the plain schedule).

Restarts: with ``restarts = k > 0`` each pose is also climbed from k jittered copies
``X exp(eps)``, ``eps ~ N(0, (restart_scale l)^2)`` per axis (l = (l_t, l_t, l_t, l_r,
l_r, l_r)), all in one batch, and the end with the highest logit is returned (the
classifier chooses, never the independent check): a narrow false-positive peak of the
classifier loses to a broader, higher one nearby. The plain ascent from X itself is
one of the candidates, so the returned logit is not below its (up to rounding).
"""
from __future__ import annotations

import numpy as np

from jfto_drake import geometry as G


def ascend_feasibility(
    model,
    X_OG: np.ndarray,
    steps: int = 100,
    step: float = 0.05,
    l_t: float = 0.01,
    l_r: float = 0.15,
    line_search: bool = True,
    min_step: float = 1e-3,
    grow: float = 1.5,
    restarts: int = 0,
    restart_scale: float = 0.3,
    seed: int = 0,
) -> np.ndarray:
    """Poses (N, 4, 4) after ``steps`` ascent steps on the feasibility logit from X_OG (N, 4, 4)
    (with ``restarts`` > 0: the best of 1 + restarts ascents per pose, see the module doc)."""
    if restarts < 0 or not restart_scale >= 0:
        raise ValueError(f"need restarts >= 0 and restart_scale >= 0, got {restarts}, {restart_scale}")
    if restarts > 0:
        X0 = np.array(X_OG, dtype=float).reshape(-1, 4, 4)
        n, k = len(X0), 1 + int(restarts)
        rng = np.random.default_rng(seed)
        l = np.array([l_t] * 3 + [l_r] * 3)
        starts = np.repeat(X0, k, axis=0)
        jitter = rng.standard_normal((n * k, 6)) * (restart_scale * l)
        jitter[::k] = 0.0                                   # candidate 0 of each pose: the pose itself
        X_end = ascend_feasibility(model, G.perturb(starts, jitter), steps, step, l_t, l_r, line_search,
                                   min_step, grow).reshape(n, k, 4, 4)
        best = model.logit(X_end.reshape(-1, 4, 4)).reshape(n, k).argmax(axis=1)
        return X_end[np.arange(n), best]
    if steps < 0 or not step > 0:
        raise ValueError(f"need steps >= 0 and step > 0, got {steps}, {step}")
    if not (0 < min_step <= step and grow >= 1.0):
        raise ValueError(f"need 0 < min_step <= step and grow >= 1, got {min_step}, {grow}")
    X = np.array(X_OG, dtype=float).reshape(-1, 4, 4)
    D = np.array([l_t * l_t] * 3 + [l_r * l_r] * 3)
    s = np.full(len(X), float(step))
    if not line_search:
        for k in range(steps):
            _, g = model.logit_grad(X)
            norm = np.sqrt(np.einsum("ni,i,ni->n", g, D, g))[:, None]
            s_k = step * (1.0 - 0.9 * k / max(1, steps - 1))
            X = G.perturb(X, s_k * D * g / np.maximum(norm, 1e-12))
        return X
    if steps == 0:
        return X
    # one model evaluation per step: the value and gradient at the trial point, kept for the
    # poses that move there (the others keep theirs); the last trial needs only the value
    z_now, g = (np.array(a) for a in model.logit_grad(X))
    for k in range(steps):
        norm = np.sqrt(np.einsum("ni,i,ni->n", g, D, g))[:, None]
        X_try = G.perturb(X, s[:, None] * D * g / np.maximum(norm, 1e-12))
        last = k == steps - 1
        z_try, g_try = (model.logit(X_try), None) if last else model.logit_grad(X_try)
        up = z_try >= z_now
        X[up] = X_try[up]
        if not last:
            z_now[up], g[up] = z_try[up], g_try[up]
        s = np.where(up, np.minimum(s * grow, step), np.maximum(s * 0.5, min_step))
    return X
