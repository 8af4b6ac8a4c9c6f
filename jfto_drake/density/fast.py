"""The fast path: a small network distilled from the exact flow log-density.

The exact likelihood needs ``4 n_steps`` Jacobian-carrying network passes; an
optimizer calls it hundreds of times. After the flow is trained we evaluate the exact
chart log-density ``log q_1(z | s)`` and its gradient at a few thousand points and fit
``f(z, s) = -|z|^2 / 2 + MLP(z, s)`` (:class:`.networks.ScalarNet`) to both
(Sobolev / gradient-matching regression). Points come from four shells:

* *support*: demonstrations at random phases plus noise of about one kernel bandwidth;
* *middle*: the demonstrations plus unit chart noise, and the base N(0, I);
* *far*: demonstrations displaced by 2 to ``far_radius`` chart units in translation
  and/or rotation (10 to 20 cm and 30 to 60 degrees away is inside this range for
  centimetre-scale demonstration spread);
* *near*: demonstrations displaced by 0.5 to ``near_radius`` chart units, the distances
  (a few centimetres, a few tenths of a radian) at which the exact density falls off
  fastest and a net fitted only to the other shells overshoots it.

Errors are weighted by ``1 / (1 + |y - y_max| / 10)^2`` so the far field (values of
-100 and below) does not swamp the support, and over-estimates on the far and near
shells are penalised ``over_penalty`` times more than under-estimates, so the fast density errs
low away from the data. A guard then caps what is left (:func:`calibrate_guard`): beyond a
few of the data's standard deviations from the nearest demonstration the value falls by a
quadratic in that distance, steep enough that the fast value stays within 0.5 nats of the
exact one, or below it, on every distillation point out there.
"""
from __future__ import annotations

from typing import Callable

import torch

from .flow import exact_log_prob_z
from .networks import ScalarNet, VelocityNet

Tensor = torch.Tensor


def _displaced(z_support: Tensor, k: Tensor, lo: float, hi: float, gen: torch.Generator) -> Tensor:
    """Support points ``z_support[k]`` moved by ``lo`` to ``hi`` chart units in a random
    direction, in translation, rotation or both (a third each)."""
    dtype, n = z_support.dtype, k.shape[0]
    d = torch.randn(n, 6, generator=gen, dtype=dtype)
    d_t = d[:, :3] / d[:, :3].norm(dim=-1, keepdim=True)
    d_r = d[:, 3:] / d[:, 3:].norm(dim=-1, keepdim=True)
    a = lo + (hi - lo) * torch.rand(n, 2, generator=gen, dtype=dtype)
    mode = torch.randint(0, 3, (n,), generator=gen)  # translation only, rotation only, both
    a[mode == 0, 1] = 0.0
    a[mode == 1, 0] = 0.0
    return z_support[k] + torch.cat([a[:, :1] * d_t, a[:, 1:] * d_r], -1)


def distillation_points(
    z_support: Tensor, s_support: Tensor, bw_z: Tensor, n_points: int, far_radius: float, gen: torch.Generator,
    near_radius: float = 6.0, near_frac: float = 0.0,
) -> tuple[Tensor, Tensor, Tensor]:
    """Chart points (n,6), phases (n,), shell id (n,) (0 support, 1 middle, 2 far, 3 near).

    ``z_support`` (M,6) demonstration chart coordinates at phases ``s_support`` (M,);
    ``bw_z`` (M,6) the kernel bandwidth in chart units at those points. The near shell
    (``near_frac`` of the points) is the support moved 0.5 to ``near_radius`` chart units.
    """
    dtype = z_support.dtype
    n_sup, n_mid = n_points // 2, n_points // 4
    n_near = int(round(near_frac * n_points))
    n_mid -= n_near
    n_far = n_points - n_sup - n_mid - n_near
    M = z_support.shape[0]

    def pick(n):
        return torch.randint(0, M, (n,), generator=gen)

    i = pick(n_sup)
    scale = torch.rand(n_sup, 1, generator=gen, dtype=dtype) * 2.0
    z_sup = z_support[i] + scale * bw_z[i] * torch.randn(n_sup, 6, generator=gen, dtype=dtype)
    j = pick(n_mid)
    z_mid = z_support[j] + torch.randn(n_mid, 6, generator=gen, dtype=dtype)
    z_mid[: n_mid // 2] = torch.randn(n_mid // 2, 6, generator=gen, dtype=dtype) * 1.5
    k = pick(n_far)
    z_far = _displaced(z_support, k, 2.0, far_radius, gen)
    q = pick(n_near)
    z_near = _displaced(z_support, q, 0.5, near_radius, gen)
    z = torch.cat([z_sup, z_mid, z_far, z_near])
    s = torch.cat([s_support[i], s_support[j], s_support[k], s_support[q]])
    shell = torch.cat([torch.zeros(n_sup), torch.ones(n_mid), torch.full((n_far,), 2.0), torch.full((n_near,), 3.0)]).long()
    return z, s, shell


def exact_targets(
    net: VelocityNet, z: Tensor, s_feat: Tensor, n_steps: int, chunk: int = 512
) -> tuple[Tensor, Tensor]:
    """Exact log q (n,) and d/dz (n,6) in chunks."""
    vals, grads = [], []
    for a in range(0, z.shape[0], chunk):
        zc = z[a : a + chunk].detach().clone().requires_grad_(True)
        lq = exact_log_prob_z(net, zc, s_feat[a : a + chunk], n_steps)
        (g,) = torch.autograd.grad(lq.sum(), zc)
        vals.append(lq.detach())
        grads.append(g)
    return torch.cat(vals), torch.cat(grads)


def initial_curvature(z_support: Tensor) -> Tensor:
    """Start of :class:`.networks.ScalarNet`'s ``curv`` (6, 6): ``P = 0.1 I + L L^T`` is the
    precision of the demonstrations' chart coordinates (M, 6) (eigenvalues 0.2 to 100), so the
    quadratic term already falls off along the directions the data are narrow in."""
    w, V = torch.linalg.eigh(torch.cov(z_support.double().T))
    prec = 1.0 / w.clamp(min=1e-2, max=5.0)
    return torch.linalg.cholesky((V * (prec - 0.1)) @ V.T).float()


def fit_scalar_net(
    fnet: ScalarNet,
    z: Tensor,
    s_feat: Tensor,
    shell: Tensor,
    y: Tensor,
    g: Tensor,
    *,
    n_iters: int,
    lr: float,
    over_penalty: float,
    grad_weight: float,
    batch_size: int = 1024,
    generator: torch.Generator | None = None,
    progress: Callable[[int, int, dict], None] | None = None,
    progress_offset: int = 0,
    progress_total: int | None = None,
) -> float:
    """Gradient-matching regression of ``fnet`` onto (y, g); returns the final loss.

    On the far and near shells (``shell`` >= 2) an excess over the exact value costs
    ``over_penalty`` times a deficit, so the fast value errs below the exact one there."""
    y_max = y[shell == 0].max()
    w = 1.0 / (1.0 + (y_max - y).clamp(min=0) / 10.0) ** 2
    far = (shell >= 2).to(z.dtype)
    opt = torch.optim.Adam(fnet.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=n_iters, pct_start=0.1)
    total = progress_total or n_iters
    loss = torch.zeros(())
    n = z.shape[0]
    for it in range(n_iters):
        idx = torch.randint(0, n, (min(batch_size, n),), generator=generator)
        zr = z[idx].detach().clone().requires_grad_(True)
        f = fnet(zr, s_feat[idx])
        (gf,) = torch.autograd.grad(f.sum(), zr, create_graph=True)
        err = f - y[idx]
        over = 1.0 + (over_penalty - 1.0) * far[idx] * (err > 0).to(z.dtype)
        wi = w[idx]
        loss = (wi * over * err * err).mean() + grad_weight * (wi[:, None] * (gf - g[idx]) ** 2).sum(-1).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if progress is not None and (it % 50 == 0 or it == n_iters - 1):
            progress(progress_offset + it + 1, total, {"stage": "distillation", "loss": float(loss.detach()),
                                                      "stage_done": it + 1, "stage_total": n_iters})
    return float(loss.detach())


def guard_whitening(z_support: Tensor) -> Tensor:
    """``G`` (6, 6) with ``|d G|^2 = d^T S^-1 d``, ``S`` the covariance of the demonstrations'
    chart coordinates (M, 6), its eigenvalues floored at 1e-2 (a dimension without spread):
    the guard counts distance from the nearest demonstration in the data's own standard
    deviations, per direction, correlations included, the scale on which the exact density
    spreads around the demonstrations."""
    w, V = torch.linalg.eigh(torch.cov(z_support.double().T))
    return V * w.clamp(min=1e-2).rsqrt()


def calibrate_guard(
    fnet: ScalarNet, z: Tensor, s_feat: Tensor, y: Tensor, rho0: float, whitening: Tensor, support: Tensor,
    tol: float = 0.5, safety: float = 1.2,
) -> float:
    """Set the guard so that f <= y + ``tol`` on every distillation point beyond ``rho0``.

    The guard is ``kappa * relu(r - rho0)^2`` in ``r``, the whitened (``G = whitening``,
    :func:`guard_whitening`) distance to the nearest path of ``support`` (n_demos, T, 6),
    the demonstrations' chart coordinates (:meth:`.networks.ScalarNet.guard_radius`);
    ``kappa = safety * max_i relu(f_i - y_i - tol) / (r_i - rho0)^2`` over points with
    ``r_i > rho0 + 0.5``; returns kappa. Measured from the demonstrations themselves, the guard
    never holds down a demonstrated mode, however far it lies from the others (a radius from
    the chart's origin does, for a mode off to one side).
    """
    with torch.no_grad():
        fnet.guard_w.copy_(whitening.to(fnet.guard_w.dtype))
        fnet.guard_support = support.to(fnet.guard_w.dtype).clone()
        f = fnet(z, s_feat, guard=False)
        u = fnet.guard_radius(z, s_feat[:, 0])
        m = u > rho0 + 0.5
        ratio = torch.clamp(f - y - tol, min=0.0)[m] / (u[m] - rho0) ** 2
        kappa = safety * float(ratio.max()) if bool(m.any()) else 0.0
        fnet.guard.copy_(torch.tensor([kappa, rho0]))
    return kappa
