"""The phase-dependent chart that maps object poses to the flow's Euclidean coordinates.

Construction (the *reference measure* of every density in this package)
------------------------------------------------------------------------
Densities are with respect to ``Lebesgue(R^3, metres) x Haar(SO(3))`` with the Haar
measure normalised to total mass 1. In exponential coordinates ``phi`` (|phi| = t < pi)
the normalised Haar measure has density ``(1 - cos t) / (4 pi^2 t^2)``
(:func:`jfto_drake.geometry.haar_log_density_expcoords`), i.e. ``1 / (8 pi^2)`` at the
identity.

At phase ``s`` a reference pose ``X_WF(s) = (R_ref, p_ref)`` (mean of the
demonstrations at that phase) and scales ``sigma_t(s)`` [m], ``sigma_r(s)`` [rad] define

* ``z_t = R_ref^T (p - p_ref) / sigma_t``  (translation in the reference frame, a
  rotation and a scaling: Jacobian ``sigma_t^-3``);
* ``phi = log(R_ref^T R)``, angle ``t`` in [0, pi]; then a radial *tanh-ball* map
  ``w = r(t) phi / t`` with ``r(t) = pi atanh(t / pi)`` that sends the open ball of
  radius pi bijectively onto R^3 (``r(t) ~ t`` for small angles), and
  ``z_r = w / sigma_r``.

The map ``X -> z`` is a bijection from SE(3) minus the measure-zero set of rotations
exactly pi away from ``R_ref`` onto R^6, so for a density ``q(z | s)`` on R^6

    log p(X | s) = log q(z | s) + L_chart(t) - 3 log sigma_t - 3 log sigma_r,
    L_chart(t) = 2 log(r/t) + log(t^2 / (1 - cos t)) - log(1 - t^2/pi^2) + log(4 pi^2)

(``-log`` of the tanh-ball radial Jacobian ``g'(r) (g(r)/r)^2`` with ``g = r^-1`` and of
the Haar density). ``L_chart(0) = log(8 pi^2)``. Near ``t = pi`` the coordinate ``r``
goes to infinity, so any ``q`` with Gaussian tails gives ``p -> 0`` continuously from
both antipodal sides: rotations near pi from the reference are handled without a
branch cut and without double counting. All formulas use series near ``t = 0``.

Gradients use right (body-frame) perturbations ``X exp(eps)``, ``eps = (rho, phi)``,
as :func:`jfto_drake.geometry.perturb`: ``dp = R rho`` and
``log(R_rel exp(d)) = phi + J_r^{-1}(phi) d``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from jfto_drake import geometry as G
from jfto_drake.geometry import lie_torch as GT

_LOG_4PI2 = math.log(4 * math.pi ** 2)
_X_MAX = 1.0 - 1e-9  # t / pi is clamped here so atanh stays finite at exactly pi
_SMALL = 1e-3


# ----------------------------------------------------------------------------- references
@dataclass
class PhaseReference:
    """Per-phase reference poses and scales on a uniform phase grid.

    ``R_ref`` (n, 3, 3), ``p_ref`` (n, 3) [m], ``sigma_t`` (n,) [m], ``sigma_r`` (n,) [rad],
    phase grid ``linspace(0, 1, n)``. Between grid points the reference rotation is
    interpolated along the geodesic, translation and log-scales linearly.
    """

    R_ref: np.ndarray
    p_ref: np.ndarray
    sigma_t: np.ndarray
    sigma_r: np.ndarray

    def __post_init__(self) -> None:
        self.R_ref = np.asarray(self.R_ref, float)
        self.p_ref = np.asarray(self.p_ref, float)
        self.sigma_t = np.asarray(self.sigma_t, float)
        self.sigma_r = np.asarray(self.sigma_r, float)
        n = self.R_ref.shape[0]
        if n < 2 or self.R_ref.shape != (n, 3, 3) or self.p_ref.shape != (n, 3):
            raise ValueError(f"PhaseReference needs R_ref (n,3,3), p_ref (n,3) with n >= 2, got {self.R_ref.shape}, {self.p_ref.shape}")
        if self.sigma_t.shape != (n,) or self.sigma_r.shape != (n,):
            raise ValueError("PhaseReference sigma_t and sigma_r must have shape (n,)")
        # geodesic increments between neighbouring grid rotations (n-1, 3)
        self._dphi = G.so3_log(np.swapaxes(self.R_ref[:-1], -1, -2) @ self.R_ref[1:])
        self._at_cache: dict = {}

    @property
    def n(self) -> int:
        return self.R_ref.shape[0]

    @staticmethod
    def from_grid(X_WO: np.ndarray, bandwidth_t: float, bandwidth_r: float) -> "PhaseReference":
        """Reference from demonstrations resampled on the grid, X_WO (n_demos, n, 4, 4).

        ``R_ref`` is the chordal mean (SVD projection of the mean matrix), ``p_ref`` the
        mean position, ``sigma^2 = mean squared residual / 3 + bandwidth^2``.
        """
        R = X_WO[..., :3, :3]
        p = X_WO[..., :3, 3]
        R_ref = G.project_to_so3(R.mean(0))
        p_ref = p.mean(0)
        d_t = np.einsum("nji,dnj->dni", R_ref, p - p_ref)
        d_r = G.so3_log(np.swapaxes(R_ref, -1, -2)[None] @ R)
        s_t = np.sqrt((d_t ** 2).sum(-1).mean(0) / 3 + bandwidth_t ** 2)
        s_r = np.sqrt((d_r ** 2).sum(-1).mean(0) / 3 + bandwidth_r ** 2)
        return PhaseReference(R_ref, p_ref, s_t, s_r)

    def at(self, phase: np.ndarray):
        """Interpolated reference at phases (N,) -> R_ref (N,3,3), p_ref (N,3), sigma_t (N,), sigma_r (N,).

        Read-only arrays, remembered by the phases' value (a solver evaluates the density hundreds of
        times on one phase grid; the interpolation was ~0.14 ms of a ~2.5 ms cost evaluation); at
        most 8 grids are kept. The reference is not meant to change after construction (``_dphi``
        is computed once too)."""
        phase = np.clip(np.asarray(phase, float), 0.0, 1.0)
        key = (phase.shape, phase.tobytes())
        cache = self.__dict__.setdefault("_at_cache", {})  # (a reference unpickled from before it existed)
        hit = cache.get(key)
        if hit is not None:
            return hit
        out = self._interpolate(phase)
        for a in out:
            a.flags.writeable = False
        if len(cache) >= 8:
            cache.clear()
        cache[key] = out
        return out

    def _interpolate(self, phase: np.ndarray):
        u = phase * (self.n - 1)
        i0 = np.minimum(np.floor(u).astype(int), self.n - 2)
        a = u - i0
        R = self.R_ref[i0] @ G.so3_exp(a[:, None] * self._dphi[i0])
        p = (1 - a)[:, None] * self.p_ref[i0] + a[:, None] * self.p_ref[i0 + 1]
        st = np.exp((1 - a) * np.log(self.sigma_t[i0]) + a * np.log(self.sigma_t[i0 + 1]))
        sr = np.exp((1 - a) * np.log(self.sigma_r[i0]) + a * np.log(self.sigma_r[i0 + 1]))
        return R, p, st, sr


# ----------------------------------------------------------------------------- numpy chart
def _radial_np(theta: np.ndarray):
    """Return k = r/t, L_chart(t) and dL/dt / t, and dk/dt / t for angles t (N,)."""
    x = np.minimum(theta / math.pi, _X_MAX)
    small = theta < _SMALL
    xs = np.where(small, 0.5, x)
    ts = np.where(small, 1.0, theta)
    x2 = x * x
    atanh = np.arctanh(xs)
    k = np.where(small, 1 + x2 / 3 + x2 * x2 / 5, atanh / xs)
    # log(t^2/(1-cos t)) with 1 - cos t = 2 sin^2(t/2)
    lq = np.where(small, math.log(2.0) + theta ** 2 / 12, np.log(ts * ts / (1 - np.cos(ts))))
    L = 2 * np.log(k) + lq - np.log1p(-x2) + _LOG_4PI2
    # derivatives divided by t (finite at 0)
    # d/dt 2 log k = 2/pi * (1/((1-x^2) atanh x) - 1/x)
    d1 = np.where(small, 4.0 / (3 * math.pi ** 2) * (1 + 0.0 * x2), 2.0 / math.pi * (1.0 / ((1 - xs * xs) * atanh) - 1.0 / xs) / ts)
    # d/dt log(t^2/(1-cos t)) = 2/t - cot(t/2)
    d2 = np.where(small, 1.0 / 6 + theta ** 2 / 360, (2.0 / ts - 1.0 / np.tan(ts / 2)) / ts)
    d3 = 2 * x / (math.pi * (1 - x2)) / np.where(small, 1.0, theta)
    d3 = np.where(small, 2.0 / math.pi ** 2, d3)
    dL_over_t = d1 + d2 + d3
    # dk/dt / t where k = atanh(x)/x: dk/dx = (x/(1-x^2) - atanh x)/x^2
    dk = np.where(small, 2.0 / (3 * math.pi ** 2) + 4 * x2 / (5 * math.pi ** 2), ((xs / (1 - xs * xs) - atanh) / (xs * xs)) / math.pi / ts)
    return k, L, dL_over_t, dk


#: inverse right Jacobian of SO(3), (N,3) -> (N,3,3) (``geometry.so3_right_jacobian_inv``)
jr_inv = G.so3_right_jacobian_inv


def chart_np(ref: PhaseReference, X_WO: np.ndarray, phase: np.ndarray, with_jacobian: bool = False):
    """Chart coordinates of poses (N,4,4) at phases (N,).

    Returns ``z`` (N,6), ``logjac`` (N,) = L_chart - 3 log sigma_t - 3 log sigma_r, and when
    ``with_jacobian``: ``Jz`` (N,6,6) = dz/deps and ``dlogjac`` (N,6) = d logjac / deps
    for right perturbations ``X exp(eps)``.
    """
    R_ref, p_ref, st, sr = ref.at(phase)
    R = X_WO[:, :3, :3]
    p = X_WO[:, :3, 3]
    R_refT = np.swapaxes(R_ref, -1, -2)
    R_rel = R_refT @ R
    z_t = np.einsum("nij,nj->ni", R_refT, p - p_ref) / st[:, None]
    phi = G.so3_log(R_rel)
    t = np.linalg.norm(phi, axis=-1)
    k, L, dL_over_t, dk_over_t = _radial_np(t)
    z_r = (k / sr)[:, None] * phi
    z = np.concatenate([z_t, z_r], -1)
    logjac = L - 3 * np.log(st) - 3 * np.log(sr)
    if not with_jacobian:
        return z, logjac
    Jri = jr_inv(phi)  # dphi/deps_rot
    # dw/dphi = k I + (dk/dt / t) phi phi^T
    dw_dphi = k[:, None, None] * np.eye(3) + dk_over_t[:, None, None] * phi[:, :, None] * phi[:, None, :]
    Jz = np.zeros((len(z), 6, 6))
    Jz[:, :3, :3] = R_rel / st[:, None, None]
    Jz[:, 3:, 3:] = (dw_dphi @ Jri) / sr[:, None, None]
    dlogjac = np.zeros((len(z), 6))
    dlogjac[:, 3:] = np.einsum("ni,nij->nj", dL_over_t[:, None] * phi, Jri)
    return z, logjac, Jz, dlogjac


def chart_inverse_np(ref: PhaseReference, z: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Poses (N,4,4) from chart coordinates z (N,6) at phases (N,)."""
    R_ref, p_ref, st, sr = ref.at(phase)
    p = p_ref + np.einsum("nij,nj->ni", R_ref, z[:, :3] * st[:, None])
    w = z[:, 3:] * sr[:, None]
    r = np.linalg.norm(w, axis=-1)
    small = r < 1e-9
    rs = np.where(small, 1.0, r)
    scale = np.where(small, 1.0, math.pi * np.tanh(rs / math.pi) / rs)
    R = R_ref @ G.so3_exp(scale[:, None] * w)
    return G.make_pose(R, p)


# ----------------------------------------------------------------------------- torch chart
def chart_torch(ref: PhaseReference, X_WO: torch.Tensor, phase: np.ndarray):
    """Differentiable chart: X_WO (N,4,4) tensor, phase (N,) numpy -> z (N,6), logjac (N,).

    The reference depends on the phase only, so no gradient flows to the phase.
    """
    R_ref, p_ref, st, sr = (torch.tensor(a, dtype=X_WO.dtype) for a in ref.at(phase))  # copies: at() is read-only
    R = X_WO[:, :3, :3]
    p = X_WO[:, :3, 3]
    R_refT = R_ref.transpose(-1, -2)
    z_t = (R_refT @ (p - p_ref)[:, :, None])[:, :, 0] / st[:, None]
    phi = GT.so3_log(R_refT @ R)
    t2 = (phi * phi).sum(-1)
    small = t2 < _SMALL ** 2
    t = torch.sqrt(torch.where(small, torch.ones_like(t2), t2))
    x = torch.clamp(t / math.pi, max=_X_MAX)
    xs = torch.where(small, torch.full_like(x, 0.5), x)
    x2s = t2 / math.pi ** 2
    k = torch.where(small, 1 + x2s / 3 + x2s * x2s / 5, torch.atanh(xs) / xs)
    ts = torch.where(small, torch.ones_like(t), t)
    lq = torch.where(small, math.log(2.0) + t2 / 12, torch.log(ts * ts / (1 - torch.cos(ts))))
    xx = torch.where(small, x2s, x * x)
    L = 2 * torch.log(k) + lq - torch.log1p(-xx) + _LOG_4PI2
    z_r = (k / sr)[:, None] * phi
    z = torch.cat([z_t, z_r], -1)
    return z, L - 3 * torch.log(st) - 3 * torch.log(sr)
