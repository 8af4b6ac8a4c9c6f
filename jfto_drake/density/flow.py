"""Flow matching in chart coordinates: training, sampling and the exact log-likelihood.

The base distribution is the standard normal ``N(0, I_6)`` in chart coordinates z
(see :mod:`.chart` for the map to SE(3) and the reference measure). Conditional paths
are straight lines ``z_tau = (1 - (1 - sigma_min) tau) z_0 + tau z_1`` (geodesics of the
chart's Euclidean metric), target velocity ``z_1 - (1 - sigma_min) z_0``.

Exact log-likelihood (instantaneous change of variables, integrated backward with
classical RK4 on a uniform grid of ``n_steps``; the divergence is the exact trace of
the 6x6 Jacobian carried forward-mode through the network):

    log q_1(z_1 | s) = log N(z_0; 0, I) - int_0^1 div v(z_tau, tau, s) dtau.
"""
from __future__ import annotations

import math
from typing import Callable

import torch

from .networks import VelocityNet

Tensor = torch.Tensor
_LOG_2PI = math.log(2 * math.pi)


def standard_normal_logpdf(z: Tensor) -> Tensor:
    """(N, d) -> (N,) log N(z; 0, I)."""
    return -0.5 * (z * z).sum(-1) - 0.5 * z.shape[-1] * _LOG_2PI


def train_flow_matching(
    net: VelocityNet,
    sample_batch: Callable[[int, torch.Generator], tuple[Tensor, Tensor]],
    *,
    n_iters: int,
    batch_size: int,
    lr: float,
    sigma_min: float,
    generator: torch.Generator,
    progress: Callable[[int, int, dict], None] | None = None,
    progress_offset: int = 0,
    progress_total: int | None = None,
) -> list[float]:
    """Minimise the conditional flow-matching loss; returns the loss every 50 iterations.

    ``sample_batch(n, gen)`` returns target chart coordinates z_1 (n,6) and their
    phase features (n, F). ``progress(progress_offset + it + 1, progress_total, info)`` every
    50 iterations counts the whole fit (flow matching, then distillation); ``info`` names
    the stage and its own count (``stage_done`` of ``stage_total``), from which a display
    measures this stage's rate.
    """
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=n_iters, pct_start=0.1)
    dtype = next(net.parameters()).dtype
    losses = []
    total = progress_total or n_iters
    for it in range(n_iters):
        z1, s_feat = sample_batch(batch_size, generator)
        z0 = torch.randn(z1.shape, generator=generator, dtype=dtype)
        tau = torch.rand(z1.shape[0], generator=generator, dtype=dtype)
        zt = (1 - (1 - sigma_min) * tau[:, None]) * z0 + tau[:, None] * z1
        u = z1 - (1 - sigma_min) * z0
        loss = ((net(zt, tau, s_feat) - u) ** 2).sum(-1).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if it % 50 == 0 or it == n_iters - 1:
            losses.append(float(loss.detach()))
            if progress is not None:
                progress(progress_offset + it + 1, total, {"stage": "flow matching", "loss": float(loss.detach()),
                                                           "stage_done": it + 1, "stage_total": n_iters})
    return losses


def integrate_forward(net: VelocityNet, z0: Tensor, s_feat: Tensor, n_steps: int) -> Tensor:
    """Push base samples z0 (N,6) from tau=0 to 1 with RK4 (sampling)."""
    z = z0
    h = 1.0 / n_steps
    with torch.no_grad():
        for i in range(n_steps):
            t0 = torch.full((z.shape[0],), i * h, dtype=z.dtype)
            k1 = net(z, t0, s_feat)
            k2 = net(z + 0.5 * h * k1, t0 + 0.5 * h, s_feat)
            k3 = net(z + 0.5 * h * k2, t0 + 0.5 * h, s_feat)
            k4 = net(z + h * k3, t0 + h, s_feat)
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z


def exact_log_prob_z(net: VelocityNet, z1: Tensor, s_feat: Tensor, n_steps: int) -> Tensor:
    """Exact chart log-density log q_1(z1 | s), (N,6) -> (N,), differentiable in z1.

    Backward RK4 from tau=1 to 0 on (z, int div); ``4 n_steps`` network evaluations,
    each with the full 6x6 Jacobian.
    """
    z = z1
    acc = torch.zeros(z1.shape[0], dtype=z1.dtype)
    h = -1.0 / n_steps
    for i in range(n_steps):
        t0 = torch.full((z.shape[0],), 1.0 + i * h, dtype=z.dtype)
        k1, d1 = net.forward_div(z, t0, s_feat)
        k2, d2 = net.forward_div(z + 0.5 * h * k1, t0 + 0.5 * h, s_feat)
        k3, d3 = net.forward_div(z + 0.5 * h * k2, t0 + 0.5 * h, s_feat)
        k4, d4 = net.forward_div(z + h * k3, t0 + h, s_feat)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        acc = acc + h / 6 * (d1 + 2 * d2 + 2 * d3 + d4)  # = -int div over this step
    # acc = int_1^0 div = -int_0^1 div
    return standard_normal_logpdf(z) + acc
