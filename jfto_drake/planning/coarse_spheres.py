"""A coarse sphere set of the Piper for the optimizer's collision cost.

The fine set (``Piper.sphere_set``, 180 spheres, 64 on link2) is what the verification's
sphere checks and the collision module were fitted with; the optimizer's S_C evaluates
every sphere at every waypoint, so its cost grows with the sphere count. This module
covers each link's fine spheres with fewer, larger ones:

- per link, the fine centres are split by k-means (seeded) into k clusters;
- each cluster gets the smallest sphere (SLSQP on its centre and radius) that *contains* every
  fine sphere of the cluster: radius ``max_i |c - c_i| + r_i`` (m), so the coarse set is
  conservative (any point clear of the coarse spheres is clear of the fine ones);
- k is the smallest number (up to ``max_per_link``) with every coarse radius at most
  ``excess_m`` over the largest fine radius of its cluster; links in ``keep_fine`` (the
  fingers, which work next to the object and the table at the grasp) and links with at
  most ``min_fine`` spheres keep their fine spheres.

The verification keeps the exact Drake geometry; only the optimizer's cost (and its
clearance constraints, which share ``RobotSceneCollision``) see the coarse set.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize


@dataclass(frozen=True)
class CoarseSphereCfg:
    """How coarse the optimizer's sphere set is.

    excess_m: a coarse sphere's radius is at most this over the largest fine radius it covers, m.
    max_per_link: at most this many coarse spheres per link.
    keep_fine: links whose fine spheres are kept unchanged.
    min_fine: links with at most this many fine spheres are kept unchanged.
    seed: k-means seed.
    """

    excess_m: float = 0.015
    max_per_link: int = 12
    keep_fine: tuple[str, ...] = ("link7", "link8")
    min_fine: int = 3
    seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.excess_m) and self.excess_m >= 0):
            raise ValueError(f"CoarseSphereCfg.excess_m must be a length >= 0 in metres, got {self.excess_m}")
        if self.max_per_link < 1 or self.min_fine < 0:
            raise ValueError("CoarseSphereCfg.max_per_link must be >= 1 and min_fine >= 0")


def enclosing_sphere(centers: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, float]:
    """Smallest (to the solver's tolerance) sphere containing the spheres ``centers`` (k, 3), ``radii`` (k,), m.

    Solved in epigraph form, min t subject to t >= |c - c_i| + r_i, by SLSQP with exact gradients:
    a convex problem, so a local optimum is the global one, in about ten iterations. The returned
    radius is ``max_i |c - c_i| + r_i`` at the returned centre, so containment is exact whatever the
    solver's accuracy."""
    C, R = np.asarray(centers, float).reshape(-1, 3), np.asarray(radii, float).reshape(-1)
    if len(C) == 0 or len(C) != len(R):
        raise ValueError(f"enclosing_sphere needs k >= 1 centres (k, 3) and radii (k,), got {C.shape}, {R.shape}")
    f = lambda c: float(np.max(np.linalg.norm(C - c, axis=1) + R))  # noqa: E731
    c0 = C.mean(0)
    if len(C) == 1:
        return C[0].copy(), float(R[0])

    def margins(x: np.ndarray) -> np.ndarray:  # t - |c - c_i| - r_i >= 0
        return x[3] - np.linalg.norm(C - x[:3], axis=1) - R

    def margins_jac(x: np.ndarray) -> np.ndarray:
        d = x[:3] - C
        n = np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        return np.hstack([-d / n, np.ones((len(C), 1))])

    res = minimize(lambda x: x[3], np.r_[c0, f(c0)], jac=lambda x: np.array([0.0, 0.0, 0.0, 1.0]), method="SLSQP",
                   constraints=[{"type": "ineq", "fun": margins, "jac": margins_jac}],
                   options={"ftol": 1e-10, "maxiter": 200})
    c = res.x[:3] if np.all(np.isfinite(res.x)) and f(res.x[:3]) <= f(c0) else c0
    return c, f(c)


def _kmeans(X: np.ndarray, k: int, rng: np.random.Generator, iters: int = 30) -> np.ndarray:
    """(n,) labels of a k-means of X (n, 3) (k-means++ seeding)."""
    cent = [X[rng.integers(len(X))]]
    for _ in range(1, k):
        d = np.min(((X[:, None] - np.array(cent)[None]) ** 2).sum(-1), axis=1)
        cent.append(X[rng.choice(len(X), p=d / d.sum())] if d.sum() > 0 else X[rng.integers(len(X))])
    cent = np.array(cent)
    lab = np.zeros(len(X), dtype=int)
    for _ in range(iters):
        lab = np.argmin(((X[:, None] - cent[None]) ** 2).sum(-1), axis=1)
        new = np.array([X[lab == j].mean(0) if np.any(lab == j) else cent[j] for j in range(k)])
        if np.allclose(new, cent):
            break
        cent = new
    return lab


def coarse_sphere_set(fine, cfg: CoarseSphereCfg | None = None):  # noqa: ANN001, ANN201
    """A ``SphereSet`` covering ``fine`` (a ``jfto_drake.robot.spheres.SphereSet``) link by link.

    Returns ``(coarse, members)``: the coarse ``SphereSet`` and, per coarse sphere, the
    indices (into ``fine``) of the fine spheres it contains."""
    from jfto_drake.robot.spheres import SphereSet

    cfg = cfg or CoarseSphereCfg()
    names = np.array(fine.link_names)
    out_l, out_c, out_r, members = [], [], [], []
    for link in dict.fromkeys(fine.link_names):
        idx = np.flatnonzero(names == link)
        C, R = fine.centers_L[idx], fine.radii[idx]
        if link in cfg.keep_fine or len(idx) <= cfg.min_fine:
            groups = [np.array([i]) for i in range(len(idx))]
        else:
            rng = np.random.default_rng(cfg.seed)
            groups = None
            for k in range(1, min(cfg.max_per_link, len(idx)) + 1):
                lab = _kmeans(C, k, rng)
                cand = [np.flatnonzero(lab == j) for j in range(k) if np.any(lab == j)]
                ok = all(enclosing_sphere(C[g], R[g])[1] <= R[g].max() + cfg.excess_m + 1e-12 for g in cand)
                groups = cand
                if ok:
                    break
        for g in groups:
            c, r = enclosing_sphere(C[g], R[g])
            out_l.append(link)
            out_c.append(c)
            out_r.append(r)
            members.append(idx[g])
    coarse = SphereSet(tuple(out_l), np.array(out_c, float).reshape(-1, 3), np.array(out_r, float))
    return coarse, members


class CoarseSpherePiper:
    """A ``Piper`` whose ``sphere_set`` is a coarse one; every other attribute is the Piper's.

    Passed as ``piper`` to ``RobotSceneCollision`` (which reads the spheres from
    ``piper.sphere_set``) so the optimizer's collision cost uses the coarse set while the FK,
    plant and verification keep the real robot."""

    def __init__(self, piper, sphere_set) -> None:  # noqa: ANN001
        self._piper = piper
        self.sphere_set = sphere_set

    def __getattr__(self, name: str):  # noqa: ANN204
        return getattr(self._piper, name)
