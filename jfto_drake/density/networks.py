"""Small MLPs written out by hand so their input Jacobians are cheap and exact.

``VelocityNet`` is the flow's velocity field v(z, tau, s) in chart coordinates (6 in,
6 out). Its forward pass can carry the 6 input-tangent columns alongside the
activations (forward-mode), which gives the exact 6x6 Jacobian and its trace (the
divergence) in one pass that autograd can differentiate again.

``ScalarNet`` is the distilled log-density f(z, s) (6 in, 1 out), evaluated either in
torch (autograd) or in numpy with a hand-written backward pass (the optimizer path).
"""
from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

Tensor = torch.Tensor

#: temperature of the guard's soft minimum over support paths [whitened units squared]
SUPPORT_TEMPERATURE = 1.0


def phase_features(s: Tensor, n_freq: int) -> Tensor:
    """(N,) phase in [0, 1] -> (N, 1 + 2 n_freq): s, sin(pi k s), cos(pi k s)."""
    k = torch.arange(1, n_freq + 1, dtype=s.dtype)
    a = math.pi * s[:, None] * k
    return torch.cat([s[:, None], torch.sin(a), torch.cos(a)], -1)


def phase_features_np(s: np.ndarray, n_freq: int) -> np.ndarray:
    k = np.arange(1, n_freq + 1)
    a = np.pi * s[:, None] * k
    return np.concatenate([s[:, None], np.sin(a), np.cos(a)], -1)


def _silu_and_grad(h: Tensor):
    sg = torch.sigmoid(h)
    return h * sg, sg * (1 + h * (1 - sg))


class _MLP(nn.Module):
    def __init__(self, n_in: int, hidden: int, n_layers: int, n_out: int):
        super().__init__()
        sizes = [n_in] + [hidden] * n_layers + [n_out]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))

    def forward_plain(self, x: Tensor) -> Tensor:
        for lin in self.layers[:-1]:
            x = nn.functional.silu(lin(x))
        return self.layers[-1](x)

    def forward_jac(self, x: Tensor, n_tan: int):
        """Output (N, n_out) and its Jacobian (N, n_out, n_tan) w.r.t. x[:, :n_tan]."""
        lin0 = self.layers[0]
        h = lin0(x)
        J = lin0.weight[:, :n_tan].expand(x.shape[0], -1, -1)  # (N, H, n_tan)
        a, da = _silu_and_grad(h)
        J = da[:, :, None] * J
        for lin in self.layers[1:-1]:
            h = lin(a)
            J = torch.matmul(lin.weight, J)
            a, da = _silu_and_grad(h)
            J = da[:, :, None] * J
        out = self.layers[-1]
        return out(a), torch.matmul(out.weight, J)


class VelocityNet(nn.Module):
    """v(z, tau, s): chart coordinates z (N,6), flow time tau (N,), phase s (N,) -> (N,6)."""

    def __init__(self, hidden: int = 128, n_layers: int = 3, n_freq: int = 4):
        super().__init__()
        self.hidden, self.n_layers, self.n_freq = hidden, n_layers, n_freq
        self.mlp = _MLP(6 + 1 + 2 * 2 + 1 + 2 * n_freq, hidden, n_layers, 6)

    def _inputs(self, z: Tensor, tau: Tensor, s_feat: Tensor) -> Tensor:
        a = math.pi * tau[:, None] * torch.arange(1, 3, dtype=z.dtype)
        return torch.cat([z, tau[:, None], torch.sin(a), torch.cos(a), s_feat], -1)

    def forward(self, z: Tensor, tau: Tensor, s_feat: Tensor) -> Tensor:
        return self.mlp.forward_plain(self._inputs(z, tau, s_feat))

    def forward_div(self, z: Tensor, tau: Tensor, s_feat: Tensor):
        """Velocity (N,6) and its exact divergence tr(dv/dz) (N,)."""
        v, J = self.mlp.forward_jac(self._inputs(z, tau, s_feat), 6)
        return v, torch.diagonal(J, dim1=-2, dim2=-1).sum(-1)


def _eye6(value: float = 1.0) -> Tensor:
    """``value`` times the 6x6 identity on the current default device, by filling a zero matrix:
    on the meta device (:func:`.checkpoint.load_density` builds the nets there first)
    ``torch.eye`` and arithmetic import torch's reference implementations, about 2 s of a
    checkpoint's first load."""
    a = torch.zeros(6, 6)
    a.diagonal().fill_(value)
    return a


class ScalarNet(nn.Module):
    """Distilled chart log-density f(z, s) = -z^T P z / 2 + MLP(z, features(s)).

    (N,6), (N,F) -> (N,). ``P = 0.1 I + L L^T``, ``L`` lower triangular (``curv``, initially
    ``sqrt(0.9) I``; :meth:`FlowDensity._distil` starts it at the data's precision), keeps a
    quadratic decay in every direction whatever the MLP (SiLU, at most linear growth) does
    far from the data, also along correlated directions (a rotation tied to the translation)
    that a diagonal curvature leaves to the MLP. Minus the guard :meth:`guard_term`, which
    holds the value below the exact density away from the data (:func:`.fast.calibrate_guard`).
    """

    def __init__(self, hidden: int = 64, n_layers: int = 2, n_freq: int = 4, n_support: int = 1, n_grid: int = 2):
        super().__init__()
        self.hidden, self.n_layers, self.n_freq = hidden, n_layers, n_freq
        self.mlp = _MLP(6 + 1 + 2 * n_freq, hidden, n_layers, 1)
        self.curv = nn.Parameter(_eye6(math.sqrt(0.9)))
        # guard -kappa * relu(r - rho0)^2, r the whitened distance to the nearest support path
        # (buffers, calibrated after fitting). The support (n_support, n_grid, 6) holds the
        # demonstrations' chart coordinates on a uniform phase grid; a single path at the chart
        # origin (the default, and checkpoints saved before the support existed) makes r the
        # whitened radius |z G|.
        self.register_buffer("guard", torch.tensor([0.0, 1e9]))
        self.register_buffer("guard_w", _eye6())
        self.register_buffer("guard_support", torch.zeros(n_support, n_grid, 6))

    def curvature(self) -> Tensor:
        """The precision P (6, 6) of the quadratic term."""
        L = torch.tril(self.curv)
        return 0.1 * torch.eye(6, dtype=L.dtype, device=L.device) + L @ L.T

    def forward(self, z: Tensor, s_feat: Tensor, guard: bool = True) -> Tensor:
        f = self.mlp.forward_plain(torch.cat([z, s_feat], -1))[:, 0] - 0.5 * ((z @ self.curvature().to(z.dtype)) * z).sum(-1)
        if guard:
            f = f - self.guard_term(z, s_feat[:, 0])
        return f

    def guard_radius(self, z: Tensor, s: Tensor) -> Tensor:
        """The guard's distance r (N,) of chart points z (N, 6) at phases s (N,) from the
        support: a soft minimum over the support paths of the whitened distance |(z - Z_k(s)) G|."""
        S = self.guard_support.to(z.dtype)
        n, T = S.shape[:2]
        u = torch.clamp(s.to(z.dtype), 0.0, 1.0) * (T - 1)
        i0 = torch.clamp(u.detach().floor().long(), max=T - 2)
        a = (u - i0)[None, :, None]
        d = (z[None] - ((1 - a) * S[:, i0] + a * S[:, i0 + 1])) @ self.guard_w.to(z.dtype)  # (n, N, 6)
        d2 = (d * d).sum(-1)
        r2 = -torch.logsumexp(-d2 / SUPPORT_TEMPERATURE, 0) * SUPPORT_TEMPERATURE if n > 1 else d2[0]
        return torch.sqrt(torch.clamp(r2, min=0.0) + 1e-12)

    def guard_term(self, z: Tensor, s: Tensor) -> Tensor:
        """``kappa * relu(r - rho0)^2`` (N,), subtracted from the value (:meth:`guard_radius`)."""
        kappa, rho0 = self.guard[0].to(z.dtype), self.guard[1].to(z.dtype)
        return kappa * torch.clamp(self.guard_radius(z, s) - rho0, min=0.0) ** 2

    def numpy_weights(self) -> list:
        """[(W, b) per layer] + [precision P (6, 6), guard (2,), whitening G (6, 6), support
        (n, T, 6)] as float64 arrays."""
        layers = [(l.weight.detach().double().numpy().copy(), l.bias.detach().double().numpy().copy()) for l in self.mlp.layers]
        return layers + [self.curvature().detach().double().numpy().copy(), self.guard.detach().double().numpy().copy(),
                         self.guard_w.detach().double().numpy().copy(), self.guard_support.detach().double().numpy().copy()]


def _guard_radius_np(Gw: np.ndarray, support: np.ndarray, z: np.ndarray, s: np.ndarray):
    """numpy twin of :meth:`ScalarNet.guard_radius`: r (N,) and d r^2 / d z (N, 6)."""
    n, T = support.shape[:2]
    u = np.clip(s, 0.0, 1.0) * (T - 1)
    i0 = np.minimum(np.floor(u).astype(int), T - 2)
    a = (u - i0)[None, :, None]
    d = (z[None] - ((1 - a) * support[:, i0] + a * support[:, i0 + 1])) @ Gw  # (n, N, 6)
    d2 = (d * d).sum(-1)
    if n > 1:
        m = d2.min(0)
        e = np.exp(-(d2 - m) / SUPPORT_TEMPERATURE)
        tot = e.sum(0)
        r2 = m - SUPPORT_TEMPERATURE * np.log(tot)
        w = e / tot  # softmax weights of the support paths
    else:
        r2, w = d2[0], np.ones((1, len(z)))
    dr2 = 2 * np.einsum("kn,kni->ni", w, d) @ Gw.T
    dr2[r2 <= 0.0] = 0.0
    return np.sqrt(np.maximum(r2, 0.0) + 1e-12), dr2


def scalar_net_np(weights, z: np.ndarray, s_feat: np.ndarray, need_grad: bool = True):
    """numpy twin of :class:`ScalarNet`: value (N,) and d/dz (N,6) by a hand-written backward."""
    x = np.concatenate([z, s_feat], -1)
    curv, (kappa, rho0), Gw, support = weights[-4], weights[-3], weights[-2], weights[-1]
    weights = weights[:-4]
    acts = []
    a = x
    for W, b in weights[:-1]:
        h = a @ W.T + b
        sg = 1.0 / (1.0 + np.exp(-h))
        acts.append((h, sg))
        a = h * sg
    W, b = weights[-1]
    zP = z @ curv
    f = (a @ W.T + b)[:, 0] - 0.5 * (zP * z).sum(-1)
    u, du2 = _guard_radius_np(Gw, support, z, s_feat[:, 0])
    ex = np.maximum(u - rho0, 0.0)
    f = f - kappa * ex * ex
    if not need_grad:
        return f, None
    g = np.broadcast_to(W, (len(z), W.shape[1]))
    for (h, sg), (Wl, _) in zip(reversed(acts), reversed(weights[:-1])):
        g = (g * (sg * (1 + h * (1 - sg)))) @ Wl
    return f, g[:, :6] - zP - (kappa * ex / u)[:, None] * du2
