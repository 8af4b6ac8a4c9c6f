"""S_T: how well the carried object's trajectory follows the demonstrations.

``FlowLikelihood``: ``S_T = mean_t floor(log p(X_WO(q_t) | s_t))``, the flow density's fast
path (torch: ``log_prob_torch``; numpy: ``log_prob_and_grad``, the gradient in the object's body
twist). With a ``log_prob_floor`` f, a waypoint's log p below f becomes ``f - log(1 + f - log p)``:
C1 at the floor and still increasing, so a few poses far from the data cannot dominate.

``DemoDistance`` (the distance baseline): ``S_T = -mean_{n,t} D(X_WO(q_t), X_WO_demo[n, t])`` with
``D = gamma ||dp|| + (1 - gamma) angle`` (torch only: the Drake cost of this baseline uses autograd).
"""
from __future__ import annotations

import numpy as np
import torch

from .base import Term


def soft_floor(lp: torch.Tensor, floor: float | None) -> torch.Tensor:
    """``lp`` above ``floor``; ``floor - log(1 + floor - lp)`` below (C1, increasing); None: ``lp``."""
    if floor is None:
        return lp
    x = torch.clamp(floor - lp, min=0.0)
    return torch.where(lp >= floor, lp, floor - torch.log1p(x))


def soft_floor_np(lp: np.ndarray, floor: float | None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`soft_floor` and its derivative, in numpy."""
    if floor is None:
        return lp, np.ones_like(lp)
    above = lp >= floor
    x = np.maximum(floor - lp, 0.0)
    return np.where(above, lp, floor - np.log1p(x)), np.where(above, 1.0, 1.0 / (1.0 + x))


def pose_geodesic_distance(X1: torch.Tensor, X2: torch.Tensor, gamma: float) -> torch.Tensor:
    """gamma ||p1 - p2|| + (1 - gamma) angle(R1, R2), smooth away from zero; shapes (..., 4, 4) -> (...)."""
    dp = X1[..., :3, 3] - X2[..., :3, 3]
    pos = torch.sqrt((dp * dp).sum(-1) + 1e-12)
    R = X1[..., :3, :3].transpose(-1, -2) @ X2[..., :3, :3]
    cos = ((R.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0) / 2.0).clamp(-1.0 + 1e-9, 1.0 - 1e-9)
    return gamma * pos + (1.0 - gamma) * torch.arccos(cos)


class FlowLikelihood(Term):
    """S_T of the joint method. ``log_prob(X (N,4,4), s (N,)) -> (N,)`` (torch); ``density`` the
    ``FlowDensity`` for the numpy form (None: torch only)."""

    key = "S_T"

    def __init__(self, log_prob, phase: torch.Tensor, floor: float | None, density=None) -> None:
        self.log_prob, self.phase, self.floor = log_prob, phase, floor
        self.density = density
        self.has_numpy = density is not None and hasattr(density, "log_prob_and_grad") \
            and getattr(density, "fnet", None) is not None
        self.phase_np = phase.detach().cpu().numpy()

    def weight(self, cfg) -> float:
        return cfg.alpha

    def torch(self, k) -> torch.Tensor:
        B, T1 = k.X_WO.shape[:2]
        lp = self.log_prob(k.X_WO.reshape(B * T1, 4, 4), self.phase.repeat(B))
        return soft_floor(lp, self.floor).reshape(B, T1).mean(1)

    def numpy(self, k):
        T1 = k.q.shape[0]
        lp, g_eps = self.density.log_prob_and_grad(k.X_WG @ k.X_GO, self.phase_np)
        lp_f, dlp = soft_floor_np(lp, self.floor)
        g_G = ((dlp / T1)[:, None] * g_eps) @ k.Ad          # per waypoint, in G's body twist
        return float(lp_f.mean()), np.einsum("ti,tij->tj", g_G, k.Jb), -g_G.sum(0)


class DemoDistance(Term):
    """S_T of the distance baseline: minus the mean distance to ``X_WO_demos`` (n, T+1, 4, 4)."""

    key = "S_T"

    def __init__(self, X_WO_demos: torch.Tensor, gamma: float) -> None:
        self.X_WO_demos, self.gamma = X_WO_demos, gamma

    def weight(self, cfg) -> float:
        return cfg.alpha

    def torch(self, k) -> torch.Tensor:
        d = pose_geodesic_distance(k.X_WO[:, None], self.X_WO_demos[None], self.gamma)  # (B, n, T1)
        return -d.mean(dim=(1, 2))
