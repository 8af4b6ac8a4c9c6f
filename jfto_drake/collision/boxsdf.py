"""Exact distance from query points to a union of axis-aligned boxes (numpy, vectorised).

The distance from p to a box [lo, hi] is ``|p - clip(p, lo, hi)|`` (0 inside it); the
distance to a union of boxes is the minimum over the boxes, and the nearest point is
the clip onto the minimising box. :class:`BoxSet` computes it for many points without
evaluating every (point, box) pair: the query points are bucketed into cubic tiles of
side ``tile`` and, per tile T, only the boxes B_k that can be nearest somewhere in T are
kept:

    U_T  = min_k max_{x in T} d(x, B_k)       (d^2 is a sum of per-axis terms: max at a corner)
    keep B_k  iff  d(T, B_k) <= U_T           (box-to-box distance: a lower bound on T)

A box that is dropped is farther from every point of T than some kept box, so the
result is exact (not an approximation); the pruning only saves work.
"""
from __future__ import annotations

import numpy as np

_FAR = 1e6  # "infinite" extent, m (finite so that differences never give inf - inf)


class BoxSet:
    """A union of K axis-aligned boxes in W.

    Args:
        lo, hi: (K, 3) lower and upper corners, m (extents may be +-1e6 for unbounded).
        tile: side of the query tiles used for pruning, m.
    """

    def __init__(self, lo: np.ndarray, hi: np.ndarray, tile: float = 0.05) -> None:
        lo = np.asarray(lo, dtype=np.float64).reshape(-1, 3)
        hi = np.asarray(hi, dtype=np.float64).reshape(-1, 3)
        if lo.shape != hi.shape or np.any(hi < lo):
            raise ValueError(f"box corners must be (K, 3) with hi >= lo, got {lo.shape}, {hi.shape}")
        self.K = len(lo)
        # one dummy box far away pads the candidate lists
        self.lo = np.concatenate([lo, np.full((1, 3), _FAR)])
        self.hi = np.concatenate([hi, np.full((1, 3), _FAR)])
        self.tile = float(tile)

    def _candidates(self, t_lo: np.ndarray) -> list[np.ndarray]:
        """Per tile (lower corners (n_t, 3)), the indices of the boxes that can be nearest."""
        lo, hi = self.lo[: self.K], self.hi[: self.K]
        out = []
        step = max(1, 2_000_000 // max(1, self.K))
        for a in range(0, len(t_lo), step):
            tl = t_lo[a:a + step]
            th = tl + self.tile
            # d(x, B)^2 is a sum of per-axis terms, each largest at one end of the tile's
            # extent along that axis: the max over the tile is at a corner chosen per axis
            g_lo = np.maximum(np.maximum(lo[None] - tl[:, None], 0.0), tl[:, None] - hi[None])
            g_hi = np.maximum(np.maximum(lo[None] - th[:, None], 0.0), th[:, None] - hi[None])
            ub = np.sqrt((np.maximum(g_lo, g_hi) ** 2).sum(-1))                           # (n, K)
            U = ub.min(axis=1)                                                          # (n,)
            gap = np.maximum(np.maximum(lo[None] - th[:, None], 0.0), tl[:, None] - hi[None])
            lb = np.sqrt((gap ** 2).sum(-1))                                            # (n, K)
            keep = lb <= U[:, None] + 1e-12
            out += [np.flatnonzero(r) for r in keep]
        return out

    def nearest(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance (N,) m from each point p (N, 3) to the union and the nearest point (N, 3)."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
        N = len(p)
        dist = np.full(N, np.inf)
        near = np.zeros((N, 3))
        if N == 0 or self.K == 0:
            return dist, near
        tid = np.floor(p / self.tile).astype(np.int64)
        tiles, inv = np.unique(tid, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        cands = self._candidates(tiles * self.tile)
        counts = np.array([len(c) for c in cands])
        width = 1 << np.ceil(np.log2(np.maximum(counts, 1))).astype(np.int64)  # bucket by 2^k
        order = np.argsort(inv, kind="stable")
        starts = np.searchsorted(inv[order], np.arange(len(tiles) + 1))
        for w in np.unique(width):
            tb = np.flatnonzero(width == w)
            idx = np.full((len(tb), w), self.K, dtype=np.int64)
            for r, t in enumerate(tb):
                idx[r, : counts[t]] = cands[t]
            pts_of = [order[starts[t]:starts[t + 1]] for t in tb]
            rows = np.concatenate([np.full(len(x), r) for r, x in enumerate(pts_of)])
            pid = np.concatenate(pts_of)
            step = max(1, 4_000_000 // (3 * int(w)))
            for a in range(0, len(pid), step):
                i, r = pid[a:a + step], rows[a:a + step]
                b = idx[r]                                                          # (m, w)
                q = p[i][:, None, :]
                c = np.minimum(np.maximum(q, self.lo[b]), self.hi[b])               # (m, w, 3)
                d2 = ((q - c) ** 2).sum(-1)
                k = d2.argmin(axis=1)
                sel = np.arange(len(i))
                dist[i] = np.sqrt(d2[sel, k])
                near[i] = c[sel, k]
        return dist, near


def brute_force_nearest(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference: every (point, box) pair, in chunks. Same outputs as :meth:`BoxSet.nearest`."""
    p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
    dist, near = np.empty(len(p)), np.empty((len(p), 3))
    for a in range(0, len(p), 256):
        q = p[a:a + 256, None, :]
        c = np.minimum(np.maximum(q, lo[None]), hi[None])
        d2 = ((q - c) ** 2).sum(-1)
        k = d2.argmin(axis=1)
        dist[a:a + 256] = np.sqrt(d2[np.arange(len(q)), k])
        near[a:a + 256] = c[np.arange(len(q)), k]
    return dist, near
