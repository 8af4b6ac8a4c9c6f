"""S_G, the grasp score, and the ``grasp_feasibility`` constraint.

``S_G(X_OG) = sigma(f(E(X_OG))) - lambda D_H(X_OG)``: the grasp classifier's probability and the
smooth-minimum distance to the human grasps (``jfto_drake.grasp.score``; the classifier alone when
the task has no human grasp). Torch: ``grasp_score_torch``; numpy: ``grasp_score_grad``, the
gradient in the grasp's body twist.

``grasp_feasibility``: the classifier's logit at X_OG(q_0) >= ``grasp_min_logit``, so the grasp the
verification checks is one the classifier accepts. S_G rises with the logit, so the floor seldom
binds. Adam's form: ``10 relu(min_logit - logit)^2``.
"""
from __future__ import annotations

import numpy as np
import torch

from .base import Q0Constraint, Term

#: Adam's penalty weight per squared logit below the floor
FEASIBILITY_PENALTY = 10.0


class GraspScore(Term):
    """``score(X_OG (B,4,4)) -> (B,)`` torch; ``score_grad(X_OG (4,4)) -> (S_G, dS_G/dxi (6,))`` numpy
    (None: torch only)."""

    key = "S_G"

    def __init__(self, score, score_grad=None) -> None:
        self.score, self.score_grad = score, score_grad
        self.has_numpy = score_grad is not None

    def weight(self, cfg) -> float:
        return cfg.beta

    def torch(self, k) -> torch.Tensor:
        return self.score(k.X_OG)

    def numpy(self, k):
        S, g = self.score_grad(k.X_OG)
        return float(S), None, np.asarray(g, float).reshape(6)


def numpy_grasp_score(model, X_OG_human: np.ndarray, lam: float, gamma: float, tau: float | None, wrap: bool):
    """``X_OG (4,4) -> (S_G, dS_G/dxi)`` of ``model`` and the human grasps, or None where the model
    has no numpy gradient."""
    if model is None or not hasattr(model, "feasibility_grad"):
        return None
    from jfto_drake.grasp import grasp_score_grad

    X_h = np.asarray(X_OG_human, float)
    if len(X_h) == 0:  # no human grasp: the classifier term alone
        def fn(X_OG):
            f, g = model.feasibility_grad(X_OG[None])
            return f[0], g[0]
    else:
        def fn(X_OG):
            S, g = grasp_score_grad(model, X_OG[None], X_h, lam, gamma, tau, wrap)
            return S[0], g[0]
    return fn


class GraspFeasibility(Q0Constraint):
    """``logit(X_OG) >= min_logit`` for a classifier with ``logit_torch`` (and ``logit_grad`` for numpy)."""

    name = "grasp_feasibility"

    def __init__(self, model, min_logit: float, logit=None) -> None:
        self.model, self.min_logit = model, float(min_logit)
        self.logit = logit if logit is not None else model.logit_torch
        self.lo, self.hi = np.array([self.min_logit]), np.array([np.inf])

    def torch(self, X_OG, q0):
        return self.logit(X_OG)[:, None]

    def numpy(self, q0_grasp):
        if not hasattr(self.model, "logit_grad") or self.logit != getattr(self.model, "logit_torch", None):
            return None
        model = self.model

        def value_and_jac(q0: np.ndarray):
            X_OG, J_xi = q0_grasp(q0)
            z, g = model.logit_grad(X_OG[None])
            return np.asarray(z, float).reshape(1), (np.asarray(g, float).reshape(1, 6) @ J_xi)

        return value_and_jac

    def penalty(self, X_OG, q0):
        return FEASIBILITY_PENALTY * torch.relu(self.min_logit - self.logit(X_OG)) ** 2
