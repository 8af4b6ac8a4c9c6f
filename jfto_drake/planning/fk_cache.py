"""One torch FK pass per evaluation, shared by every term that needs the robot's poses.

The objective asks the FK for ``X_WG(q)`` (the grasp and the carried object) and the
collision module asks it for ``link_poses(q, opening)`` (the sphere set) of the same
joints: two chain passes per evaluation. :class:`SharedFK` wraps a ``PiperTorchFK``
and answers both from one ``link_poses`` pass: ``X_WG = X_W6 X_6G`` with the fixed
``X_6G`` read once from the wrapped FK.

Sharing happens only inside ``with fk.shared():`` (the objective opens it around one
evaluation of all its terms), never across evaluations: a caller that backpropagates
twice through the same leaf gets two graphs. Inside the scope the cache holds the last
input tensor (so its storage cannot be reused by another tensor) and matches a request
by storage pointer, shape, strides, version counter (in-place changes), dtype and grad
mode, so two views of the same joints (``q.reshape(-1, 6)`` in the objective and in the
collision module) share one pass and autograd sees one graph from the same leaf.
Anything else is delegated unchanged.
"""
from __future__ import annotations

from contextlib import contextmanager

import torch


class SharedFK:
    """``PiperTorchFK`` with ``X_WG`` and ``link_poses`` of the same joints from one chain pass.

    Args:
        fk: a ``PiperTorchFK`` (``link_poses``, ``X_WG``, ``link_names``).
        opening: gripper opening (m) used when ``X_WG`` is asked first (fingers do not move G).
    """

    def __init__(self, fk, opening: float = 0.0) -> None:
        self._fk = fk
        self._opening = float(opening)
        names = list(fk.link_names)
        self._i6 = names.index("link6")
        q = torch.zeros(1, 6, dtype=fk.dtype, device=fk.device)
        with torch.no_grad():
            X_W6 = fk.link_poses(q, self._opening)[0, self._i6]
            X_WG = fk.X_WG(q)[0]
        self._X_6G = torch.linalg.solve(X_W6, X_WG)        # (4, 4), constant
        self._last = None
        self._scope = 0
        self.passes = 0                                     # chain passes computed (for tests)

    @contextmanager
    def shared(self):
        """Scope in which ``X_WG`` and ``link_poses`` of the same joints share one pass."""
        self._scope += 1
        try:
            yield self
        finally:
            self._scope -= 1
            if self._scope == 0:
                self._last = None

    def __getattr__(self, name):
        return getattr(self._fk, name)

    @staticmethod
    def _key(q: torch.Tensor, opening: float):
        return (q.data_ptr(), tuple(q.shape), tuple(q.stride()), q._version, q.dtype, torch.is_grad_enabled(),
                float(opening))

    def _poses(self, q: torch.Tensor, opening: float) -> torch.Tensor:
        if not isinstance(q, torch.Tensor) or self._scope == 0:
            self.passes += 1
            return self._fk.link_poses(q, opening)
        key = self._key(q, opening)
        last = self._last
        if last is not None and last[0] == key:
            return last[2]
        X = self._fk.link_poses(q, opening)
        self.passes += 1
        self._last = (key, q, X)
        return X

    def link_poses(self, q: torch.Tensor, opening=0.0) -> torch.Tensor:
        """(B, L, 4, 4) poses of the links (cached; see the module docstring)."""
        if not isinstance(opening, (int, float)):
            return self._fk.link_poses(q, opening)
        return self._poses(q, float(opening))

    def X_WG(self, q: torch.Tensor) -> torch.Tensor:
        """(B, 4, 4) pose of G, from the cached link poses when the same joints were just used."""
        if self._scope == 0:
            return self._fk.X_WG(q)
        if isinstance(q, torch.Tensor) and self._last is not None:
            k = self._last[0]
            if k[:6] == self._key(q, 0.0)[:6]:
                return self._last[2][:, self._i6] @ self._X_6G.to(self._last[2].dtype)
        return self._poses(q, self._opening)[:, self._i6] @ self._X_6G

    def clear(self) -> None:
        """Forget the cached pass."""
        self._last = None
