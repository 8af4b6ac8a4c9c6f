"""The trainable multi-resolution feature grid of the learned distance field (torch).

:class:`FeatureGrid` maps query points p_W (N, 3) in metres to features (N, L * F): for
each of L levels (cell sizes coarse to fine) the trilinear interpolation of F trainable
features stored at the level's grid nodes over the workspace box [lo_W, hi_W]. A level
stores its nodes in one of three ways:

* ``dense``: every node of the level, one row each (no collisions);
* ``band``: only the nodes of *blocks* (cubes of ``block`` nodes per side) that the
  caller allocated, one row per node of an allocated block, no collisions. A node of an
  unallocated block reads as zero features, so the interpolation stays continuous across
  the band's border (the features fade linearly to 0 over one cell). This is how the fine
  levels cover only a narrow band around the scene's surfaces: a 5 mm level over a whole
  1.7 x 1.7 x 0.9 m workspace would need 20 M nodes, the band needs 1-2 M;
* ``hash``: all nodes hashed into a table of ``table_size`` rows (instant-NGP's spatial
  hash; collisions are resolved only by training). Kept for comparison (format 2 used it).

The block allocation is part of the model's state (buffer ``slots_<level>``: the row
block of each block, -1 where unallocated), so a saved model rebuilds the same layout.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

_PRIMES = (1, 2654435761, 805459861)
_CORNERS = np.array([[(c >> k) & 1 for k in range(3)] for c in range(8)], dtype=np.int64)  # (8, 3)


def level_dims(lo_W: np.ndarray, hi_W: np.ndarray, cell: float) -> np.ndarray:
    """(3,) node counts of a level of cell ``cell`` (m) over the box [lo_W, hi_W]."""
    return np.ceil((np.asarray(hi_W) - np.asarray(lo_W)) / cell).astype(np.int64) + 1


def band_blocks(points_W: np.ndarray, lo_W: np.ndarray, hi_W: np.ndarray, cell: float, block: int,
                band: float, extra_mask_fn=None) -> np.ndarray:  # noqa: ANN001
    """Block slots of a ``band`` level: the blocks with a node within ``band`` (m) of a point.

    Args:
        points_W: (K, 3) surface samples (cloud and inferred walls), m.
        lo_W, hi_W: the workspace box, m.
        cell: the level's cell, m; block: nodes per block side.
        band: allocate every block whose node box comes within ``band`` of a point (m).
        extra_mask_fn: optional ``f(centres_W (B, 3)) -> (B,) bool`` allocating more blocks
            (for example those whose centre lies inside the scene solid).

    Returns:
        (bx, by, bz) int32: the slot (0, 1, ...) of every allocated block, -1 elsewhere.
    """
    from scipy import ndimage

    n = level_dims(lo_W, hi_W, cell)
    nb = (n + block - 1) // block
    ib = np.floor((np.asarray(points_W) - lo_W) / (cell * block)).astype(np.int64)
    ib = ib[np.all((ib >= 0) & (ib < nb), axis=1)]
    occ = np.zeros(tuple(nb), dtype=bool)
    occ[ib[:, 0], ib[:, 1], ib[:, 2]] = True
    r = int(np.ceil(band / (cell * block)))
    if r > 0:
        occ = ndimage.binary_dilation(occ, structure=np.ones((2 * r + 1,) * 3, dtype=bool))
    if extra_mask_fn is not None:
        I = np.stack(np.meshgrid(*[np.arange(k) for k in nb], indexing="ij"), axis=-1).reshape(-1, 3)
        occ |= np.asarray(extra_mask_fn(lo_W + (I + 0.5) * cell * block)).reshape(tuple(nb))
    slots = np.full(tuple(nb), -1, dtype=np.int32)
    slots[occ] = np.arange(int(occ.sum()))
    return slots


class FeatureGrid(nn.Module):
    """Trilinear features of ``len(cells)`` levels over the box [lo_W, hi_W].

    Args:
        lo_W, hi_W: (3,) workspace box, m.
        cells: cell size of every level, m.
        kinds: "dense", "band" or "hash" per level.
        features: F, features per node.
        block: nodes per block side of the band levels.
        slots: per band level, the (bx, by, bz) block slots of :func:`band_blocks` (None
            for the other kinds).
        table_size: rows of a hash level.
        generator: seeds the initial features (uniform in +-1e-4).
    """

    def __init__(self, lo_W: np.ndarray, hi_W: np.ndarray, cells: list[float], kinds: list[str], features: int,
                 block: int, slots: list, table_size: int, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.lo_W = np.asarray(lo_W, dtype=np.float64).reshape(3)
        self.hi_W = np.asarray(hi_W, dtype=np.float64).reshape(3)
        self.cells, self.kinds, self.block, self.table_size = [float(c) for c in cells], list(kinds), int(block), int(table_size)
        self.dims = [level_dims(self.lo_W, self.hi_W, c).tolist() for c in self.cells]
        tables = []
        for lvl, (n, kind) in enumerate(zip(self.dims, self.kinds)):
            if kind == "dense":
                rows = int(np.prod(n))
            elif kind == "hash":
                rows = self.table_size
            elif kind == "band":
                s = torch.as_tensor(np.asarray(slots[lvl]), dtype=torch.int32)  # int32: half the checkpoint
                self.register_buffer(f"slots_{lvl}", s)
                rows = max(1, int(np.asarray(slots[lvl]).max()) + 1) * self.block ** 3  # numpy: works on meta
            else:
                raise ValueError(f"level kind must be 'dense', 'band' or 'hash', got {kind!r}")
            tables.append(nn.Parameter(1e-4 * (2 * torch.rand(rows, features, generator=generator) - 1)))
        self.tables = nn.ParameterList(tables)
        self.register_buffer("_corners", torch.as_tensor(_CORNERS))

    @property
    def out_dim(self) -> int:
        return sum(int(t.shape[1]) for t in self.tables)

    def rows(self) -> dict:
        """Rows (nodes) stored per level kind."""
        out: dict = {}
        for kind, t in zip(self.kinds, self.tables):
            out[kind] = out.get(kind, 0) + int(t.shape[0])
        return out

    def _rows_and_mask(self, lvl: int, idx: torch.Tensor, n: list[int]) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Node indices (M, 3) -> table rows (M,) and a validity mask (band levels)."""
        ix, iy, iz = idx[:, 0], idx[:, 1], idx[:, 2]
        kind = self.kinds[lvl]
        if kind == "dense":
            return ix + n[0] * (iy + n[1] * iz), None
        if kind == "hash":
            return ((ix * _PRIMES[0]) ^ (iy * _PRIMES[1]) ^ (iz * _PRIMES[2])) & (self.table_size - 1), None
        B = self.block
        slots = getattr(self, f"slots_{lvl}")
        s = slots[ix // B, iy // B, iz // B]
        ok = s >= 0
        local = (ix % B) + B * ((iy % B) + B * (iz % B))
        return torch.where(ok, s * B ** 3 + local, torch.zeros_like(s)), ok

    def forward(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, 3) -> features (N, L * F) and the offset p - clamp(p) (N, 3) to the box, m."""
        lo = torch.as_tensor(self.lo_W, dtype=p.dtype)
        hi = torch.as_tensor(self.hi_W, dtype=p.dtype)
        pc = torch.minimum(torch.maximum(p, lo), hi)
        parts = []
        N = len(p)
        for lvl, (c, n, tab) in enumerate(zip(self.cells, self.dims, self.tables)):
            u = (pc - lo) / c
            top = torch.tensor(n, dtype=p.dtype) - 2
            i0 = torch.minimum(u.detach().floor(), top).clamp(min=0)
            f = u - i0                                                      # (N, 3) in [0, 1]
            idx = (i0.long()[:, None, :] + self._corners[None]).reshape(-1, 3)  # (N * 8, 3)
            rows, ok = self._rows_and_mask(lvl, idx, n)
            w = torch.where(self._corners[None].bool(), f[:, None, :], 1 - f[:, None, :]).prod(dim=-1)  # (N, 8)
            if ok is not None:
                w = w * ok.reshape(N, 8).to(w.dtype)
            feat = tab[rows].to(p.dtype).reshape(N, 8, -1)
            parts.append((w[:, :, None] * feat).sum(dim=1))
        return torch.cat(parts, dim=-1), p - pc
