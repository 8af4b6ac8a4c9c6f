"""The smoothness term ``sum_t ||q_{t+1} - q_t||^2`` (rad^2), subtracted with ``smooth_weight``."""
from __future__ import annotations

import numpy as np
import torch

from .base import Term


class Smoothness(Term):
    key = "smooth"
    has_numpy = True

    def weight(self, cfg) -> float:
        return -cfg.smooth_weight

    def torch(self, k) -> torch.Tensor:
        dq = k.q[:, 1:] - k.q[:, :-1]
        return (dq * dq).sum(dim=(1, 2))

    def numpy(self, k):
        dq = k.q[1:] - k.q[:-1]
        g = np.zeros_like(k.q)
        g[1:] += 2 * dq
        g[:-1] -= 2 * dq
        return float((dq * dq).sum()), g, None
