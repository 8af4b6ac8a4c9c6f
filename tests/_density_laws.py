"""Analytic laws on SE(3) x phase with closed-form densities, for the density's accuracy checks.

A law is a Gaussian mixture over local coordinates ``(u, phi)`` in R^6 about a moving mean
pose ``M(s) = (R_M(s), p_M(s))``: ``p = p_M + R_M u``, ``R = R_M exp(phi)``. Its density with
respect to Lebesgue(R^3) x Haar(SO(3)) (Haar of mass 1, the density package's reference
measure) is ``q(u, phi) / h(phi)`` summed over the two preimages of ``log(R_M^T R)`` with norm
below 2 pi, ``h`` the Haar density in exponential coordinates (the map ``p -> u`` is a rigid
motion, Jacobian 1; left-multiplying by ``R_M^T`` preserves Haar).

Demonstrations are ``n_demos`` x ``T`` frames, every frame an independent draw at its phase
(:func:`demos`): the case in which interpolating frames along the phase changes the spread.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jfto_drake import geometry as G

_LOG_2PI = np.log(2 * np.pi)


@dataclass
class Law:
    name: str
    weights: np.ndarray  # (K,)
    means: np.ndarray  # (K, 6) local (u [m], phi [rad])
    covs: np.ndarray  # (K, 6, 6)

    # -- moments of the local coordinates
    def mean(self) -> np.ndarray:
        return self.weights @ self.means

    def cov(self) -> np.ndarray:
        m = self.mean()
        d = self.means - m
        return np.einsum("k,kij->ij", self.weights, self.covs + d[:, :, None] * d[:, None, :])

    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov()))

    def log_q(self, v: np.ndarray) -> np.ndarray:
        """log density (N,) of the local coordinates v (N, 6) (Lebesgue on R^6)."""
        out = []
        for w, mu, C in zip(self.weights, self.means, self.covs):
            L = np.linalg.cholesky(C)
            y = np.linalg.solve(L, (v - mu).T).T
            out.append(np.log(w) - 0.5 * (y * y).sum(1) - np.log(np.diag(L)).sum() - 3 * _LOG_2PI)
        return np.logaddexp.reduce(np.stack(out), axis=0)

    def sample_local(self, rng: np.random.Generator, n: int) -> np.ndarray:
        k = rng.choice(len(self.weights), size=n, p=self.weights)
        L = np.linalg.cholesky(self.covs)[k]
        return self.means[k] + np.einsum("nij,nj->ni", L, rng.normal(size=(n, 6)))


def mean_pose(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R_M (N,3,3), p_M (N,3) of the moving mean at phases s (N,)."""
    s = np.asarray(s, float)
    p = np.stack([0.3 + 0.2 * s, 0.1 * np.sin(2 * np.pi * s), 0.2 + 0.05 * s], -1)
    R = G.so3_exp(np.stack([0 * s, 0.3 * s, 1.0 * s], -1))
    return R, p


def to_poses(v: np.ndarray, s: np.ndarray) -> np.ndarray:
    R_M, p_M = mean_pose(s)
    return G.make_pose(R_M @ G.so3_exp(v[:, 3:]), p_M + np.einsum("nij,nj->ni", R_M, v[:, :3]))


def to_local(X: np.ndarray, s: np.ndarray) -> np.ndarray:
    R_M, p_M = mean_pose(s)
    RT = np.swapaxes(R_M, -1, -2)
    u = np.einsum("nij,nj->ni", RT, X[:, :3, 3] - p_M)
    return np.concatenate([u, G.so3_log(RT @ X[:, :3, :3])], 1)


def log_density(law: Law, X: np.ndarray, s: np.ndarray) -> np.ndarray:
    """log p(X | s) (N,) w.r.t. Lebesgue x normalised Haar."""
    v = to_local(X, s)
    phi = v[:, 3:]
    t = np.linalg.norm(phi, axis=1)
    # the other preimage, norm 2 pi - t (at the identity any direction: a unit vector)
    small = t < 1e-9
    unit = np.where(small[:, None], np.array([0.0, 0.0, 1.0]), phi / np.where(small, 1.0, t)[:, None])
    phi2 = phi - 2 * np.pi * unit
    lh = G.haar_log_density_expcoords(phi)
    # its Haar factor vanishes like t^2 at the identity; floored at t ~ 1e-6, where the laws
    # here put less than e^-400 on the 2 pi shell, so the term stays negligible as it is
    lh2 = np.log(np.maximum(1 - np.cos(t), 1e-12)) - np.log(4 * np.pi ** 2 * (2 * np.pi - t) ** 2)
    return np.logaddexp(law.log_q(v) - lh, law.log_q(np.concatenate([v[:, :3], phi2], 1)) - lh2)


def sample(law: Law, rng: np.random.Generator, s: np.ndarray) -> np.ndarray:
    """Poses (N,4,4) drawn from the law at phases s (N,)."""
    return to_poses(law.sample_local(rng, len(s)), s)


def demos(law: Law, rng: np.random.Generator, n_demos: int = 100, T: int = 16):
    """X (n_demos, T, 4, 4) of independent frames on the phase grid, phase (T,)."""
    ph = np.linspace(0, 1, T)
    s = np.tile(ph, n_demos)
    return sample(law, rng, s).reshape(n_demos, T, 4, 4), ph


def _diag(*std) -> np.ndarray:
    return np.diag(np.square(std))


def _linear_rotation() -> Law:
    Su = _diag(0.02, 0.015, 0.01)
    B = np.array([[0.0, 8.0, 0.0], [0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])  # phi_x = 8 u_y, phi_z = 10 u_x [rad/m]
    Se = _diag(0.03, 0.05, 0.03)
    C = np.block([[Su, Su @ B.T], [B @ Su, B @ Su @ B.T + Se]])
    law = Law("b_rotation_linear_in_translation", np.ones(1), np.zeros((1, 6)), C[None])
    law.B = B  # type: ignore[attr-defined]
    return law


#: (a) anisotropic, one axis at 5 mm; (b) rotation linear in translation; (c) two modes 5 cm
#: apart; (d) wide (10 cm, 0.5 rad)
LAWS = {
    "a": Law("a_anisotropic_5mm", np.ones(1), np.zeros((1, 6)), _diag(0.005, 0.02, 0.012, 0.05, 0.12, 0.08)[None]),
    "b": _linear_rotation(),
    "c": Law("c_two_modes_5cm", np.array([0.5, 0.5]),
             np.array([[0.025, 0, 0, 0, 0, 0.15], [-0.025, 0, 0, 0, 0, -0.15]]),
             np.stack([_diag(0.008, 0.01, 0.01, 0.06, 0.06, 0.06)] * 2)),
    "d": Law("d_wide_10cm_0.5rad", np.ones(1), np.zeros((1, 6)), _diag(0.1, 0.1, 0.1, 0.5, 0.5, 0.5)[None]),
}


def conditional_pairs(law: Law):
    """For law (b): translations u* (4,3) at +-1 std along x and y, rotations phi1 = B u* (the
    conditional mode) and phi2 = 0 (the marginal mode): local coordinates v1, v2 (4, 6)."""
    sd = law.std()
    u = np.array([[sd[0], 0, 0], [-sd[0], 0, 0], [0, sd[1], 0], [0, -sd[1], 0]])
    v1 = np.concatenate([u, u @ law.B.T], 1)
    v2 = np.concatenate([u, np.zeros_like(u)], 1)
    return v1, v2
