"""What a term of the objective and a constraint on the grasp provide."""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch


class Term:
    """One term of ``score = sum_i w_i term_i`` (maximised).

    ``key``: its name in the objective's terms and the report (``S_T``, ``S_G``, ...).
    ``weight(cfg)``: its signed weight in the score (``-gamma`` for the collision penalty).
    ``torch(k)``: (B,) values at a :class:`~.kinematics.TorchKinematics`.
    ``numpy(k)``: ``(value, d/dq (T+1, 6) or None, d/d xi (6,) or None)`` at a
    :class:`~.kinematics.NumpyKinematics`, ``xi`` the grasp's body twist (``X_OG exp(xi)``);
    only where ``has_numpy``.
    """

    key: str = ""
    has_numpy: bool = False

    def weight(self, cfg) -> float:
        raise NotImplementedError

    def torch(self, k) -> torch.Tensor:
        raise NotImplementedError

    def numpy(self, k) -> tuple[float, np.ndarray | None, np.ndarray | None]:
        raise NotImplementedError(f"the term {self.key} has no numpy form")


class Q0Constraint:
    """``lo <= g(q_0) <= hi``: a constraint on the grasp configuration (waypoint 0).

    ``name``: the binding's name in the program and in the reports.
    ``torch(X_OG, q0)``: (B, m) values from the grasp (B, 4, 4) or the configuration (B, 6).
    ``numpy(q0_grasp)``: ``q_0 (6,) -> (g (m,), J (m, 6))`` or None where it has no numpy form.
    ``penalty(X_OG, q0)``: Adam's (B,) quadratic penalty for it, or None (Adam leaves it to the
    verification).
    """

    name: str = ""
    lo: np.ndarray
    hi: np.ndarray

    @property
    def size(self) -> int:
        return len(self.lo)

    def torch(self, X_OG: torch.Tensor, q0: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def numpy(self, q0_grasp) -> Callable | None:
        return None

    def penalty(self, X_OG: torch.Tensor, q0: torch.Tensor) -> torch.Tensor | None:
        return None
