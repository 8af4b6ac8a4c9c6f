"""SE(3) flow matching: a phase-conditioned density over object poses (the paper's S_T).

``FlowDensity.fit(demos)``, ``log_prob`` (fast by default, ``exact=True`` for the ODE
likelihood), ``log_prob_torch``, ``grad_log_prob``, ``sample``, ``save`` / ``load``.
The chart, base distribution and reference measure are documented in :mod:`.chart`.
"""
from .model import DensityInputError, FlowDensity, FlowDensityCfg

__all__ = ["FlowDensity", "FlowDensityCfg", "DensityInputError"]
