"""Distance fields from a world-frame scene point cloud.

Every field answers, for query points p_W (N, 3) in metres:

* ``distance(p) -> (N,)`` signed distance to the scene, m (negative inside the solid),
* ``gradient(p) -> (N, 3)`` its gradient (unit length almost everywhere),
* ``distance_and_gradient(p)``,
* ``distance_torch(p: Tensor (N, 3)) -> Tensor (N,)``, differentiable.

Fields:

* :class:`ExactDistanceField`: the exact signed distance to the scene solid (the
  height-map columns below the observed surfaces, :mod:`jfto_drake.collision.solid`,
  merged into boxes; :mod:`jfto_drake.collision.boxsdf`): continuous, 1-Lipschitz,
  |grad| = 1 almost everywhere; a sphere deep inside the table gets a negative distance
  whose gradient points out. The reference.
* :class:`GridDistanceField`: the exact field sampled on a regular grid and
  interpolated trilinearly (value continuous, gradient the exact derivative of the
  interpolant). Vectorised torch, no Python per point: the field the planner uses.
  Outside the grid the distance is ``d(clamp(p)) + |p - clamp(p)|`` (the grid extends
  ``pad`` beyond the cloud, so this only happens far from every obstacle).

The learned field (paper, Sec. IV-E) is in :mod:`jfto_drake.collision.learned`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from jfto_drake.collision.boxsdf import BoxSet
from jfto_drake.collision.solid import HEIGHT_QUANTUM_M, HeightmapSolid, SceneCloudError, check_points

if TYPE_CHECKING:  # pragma: no cover
    import torch


class DistanceField:
    """Interface; subclasses implement ``distance_and_gradient`` and ``distance_torch``."""

    def distance_and_gradient(self, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def distance(self, p_W: np.ndarray) -> np.ndarray:
        """(N,) signed distance, m."""
        return self.distance_and_gradient(p_W)[0]

    def gradient(self, p_W: np.ndarray) -> np.ndarray:
        """(N, 3) gradient of the signed distance w.r.t. p_W."""
        return self.distance_and_gradient(p_W)[1]

    def distance_torch(self, p_W: "torch.Tensor") -> "torch.Tensor":
        raise NotImplementedError


def _field_function():
    """One torch autograd Function for every field: forward asks the field for value and
    gradient together (``field._value_and_grad_for_torch``), backward reuses the gradient."""
    global _FIELD_FN
    if _FIELD_FN is None:
        import torch

        class _FieldFn(torch.autograd.Function):
            @staticmethod
            def forward(ctx, p, field):  # noqa: ANN001
                d, g = field._value_and_grad_for_torch(p.detach())
                ctx.save_for_backward(g)
                return d

            @staticmethod
            def backward(ctx, grad_out):  # noqa: ANN001
                (g,) = ctx.saved_tensors
                return grad_out.unsqueeze(-1) * g, None

        _FIELD_FN = _FieldFn
    return _FIELD_FN


_FIELD_FN = None


class ExactDistanceField(DistanceField):
    """Exact signed distance to the scene solid (and to any cloud point outside it).

    The scene is the :class:`HeightmapSolid` of the cloud with its column tops rounded up
    to ``height_quantum`` (:meth:`HeightmapSolid.quantized`, the same solid the
    verification turns into Drake boxes). Its columns are merged into boxes and the
    field is the exact signed distance to their union (:mod:`jfto_drake.collision.boxsdf`):

    * outside: ``d = min(dist(p, solid), dist(p, cloud points outside the solid))``
      (with the default floor every cloud point lies in the closed solid, so the second
      term is empty: the top of a column is the highest point of its cell, rounded up);
    * inside: ``d = -dist(p, free space)`` (free space = above each column and every
      empty cell; the nearest free point), so a sphere deep in the table gets an outward
      gradient.

    The field is continuous and 1-Lipschitz with ``|grad d| = 1`` almost everywhere (it
    is a true signed distance function; the gradient jumps only on the medial axis),
    unlike a nearest-neighbour distance to sampled surface points signed by the solid,
    whose sign flips where the nearest sample is still millimetres away.

    Args:
        points_W: (M, 3) scene cloud in W, m.
        signed: give the scene an inside (default). With ``False`` the field is the plain
            unsigned nearest-neighbour distance to the cloud points (cKDTree).
        cell, fill_depth, floor_z: passed to :meth:`HeightmapSolid.from_points`.
        height_quantum: column tops rounded up to this, m (0: the raw highest points).

    Attributes:
        solid: the (rounded) :class:`HeightmapSolid`, or None when unsigned.
        surface_W: (K, 3) the cloud plus samples of the solid's unseen walls and tops (for
            sampling near the surfaces), m.
    """

    def __init__(
        self,
        points_W: np.ndarray,
        signed: bool = True,
        cell: float = 0.01,
        fill_depth: float = 0.3,
        floor_z: float | None = None,
        height_quantum: float = HEIGHT_QUANTUM_M,
    ) -> None:
        from scipy.spatial import cKDTree

        p = check_points(points_W, "scene_points_W")
        if len(p) == 0:
            raise SceneCloudError("scene_points_W is empty; give at least one point")
        self.points_W = p
        self.solid = None
        self._tree = None
        if not signed:
            self.surface_W = p
            self._tree = cKDTree(p)
            return
        raw = HeightmapSolid.from_points(p, cell=cell, fill_depth=fill_depth, floor_z=floor_z)
        self.solid = raw.quantized(height_quantum)
        (s_lo, s_hi), (f_lo, f_hi) = self.solid.column_and_free_boxes()
        self._solid_boxes, self._free_boxes = BoxSet(s_lo, s_hi), BoxSet(f_lo, f_hi)
        self.n_boxes = (len(s_lo), len(f_lo))
        top = self.solid.column_top(p)
        outside = ~((top > self.solid.floor_z) & (p[:, 2] <= top + 1e-12))
        self.outside_points_W = p[outside]  # cloud points not in the closed solid (usually none)
        if len(self.outside_points_W):
            self._tree = cKDTree(self.outside_points_W)
        self.surface_W = np.concatenate([p, self.solid.wall_points()], axis=0)

    def distance_and_gradient(self, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = check_points(p_W, "p_W")
        if self.solid is None:
            d, idx = self._tree.query(p, k=1, workers=-1)
            return d, (p - self.points_W[idx]) / np.maximum(d, 1e-12)[:, None]
        inside = self.solid.inside(p)
        d = np.empty(len(p))
        near = np.empty((len(p), 3))
        out = ~inside
        d[out], near[out] = self._solid_boxes.nearest(p[out])
        if self._tree is not None and out.any():
            dc, idx = self._tree.query(p[out], k=1, workers=-1)
            closer = dc < d[out]
            io = np.flatnonzero(out)[closer]
            d[io], near[io] = dc[closer], self.outside_points_W[idx[closer]]
        din, near[inside] = self._free_boxes.nearest(p[inside])
        d[inside] = -din
        g = (p - near) / np.maximum(np.abs(d), 1e-12)[:, None]
        g[inside] = -g[inside]  # d = -dist(p, free): its gradient points to the free space
        return d, g

    def distance_torch(self, p_W: "torch.Tensor") -> "torch.Tensor":
        """Differentiable (N, 3) -> (N,); the gradient is the exact one of the field."""
        return _field_function().apply(p_W, self)

    def _value_and_grad_for_torch(self, p: "torch.Tensor"):  # noqa: ANN202
        import torch

        d, g = self.distance_and_gradient(p.cpu().numpy().reshape(-1, 3))
        return (torch.as_tensor(d, dtype=p.dtype).reshape(p.shape[:-1]),
                torch.as_tensor(g, dtype=p.dtype).reshape(p.shape))


class GridDistanceField(DistanceField):
    """A field sampled on a regular grid, trilinear interpolation; fast in torch.

    Args:
        values: (nx, ny, nz) signed distance at the grid nodes, m.
        origin_W: (3,) world position of node (0, 0, 0), m.
        spacing: node spacing, m.
    """

    def __init__(self, values: np.ndarray, origin_W: np.ndarray, spacing: float) -> None:
        v = np.asarray(values, dtype=np.float64)
        if v.ndim != 3 or min(v.shape) < 2:
            raise SceneCloudError(f"grid values must be (nx, ny, nz) with every n >= 2, got {v.shape}")
        self.values = v
        self.origin_W = np.asarray(origin_W, dtype=np.float64).reshape(3)
        self.spacing = float(spacing)
        self.shape = np.array(v.shape)
        self._torch_cache: dict = {}

    @classmethod
    def from_points(
        cls,
        points_W: np.ndarray,
        spacing: float = 0.01,
        pad: float = 0.3,
        bounds_W: np.ndarray | None = None,
        **exact_kwargs,
    ) -> "GridDistanceField":
        """Sample :class:`ExactDistanceField` of the cloud on a grid.

        Args:
            points_W: (M, 3) scene cloud, m.
            spacing: node spacing, m.
            pad: the grid covers the cloud's bounding box grown by ``pad`` (m) unless
                ``bounds_W`` ((2, 3): lower and upper corner, m) is given.
            exact_kwargs: passed to :class:`ExactDistanceField`.
        """
        exact = points_W if isinstance(points_W, ExactDistanceField) else ExactDistanceField(points_W, **exact_kwargs)
        return cls.from_field(exact, spacing=spacing, pad=pad, bounds_W=bounds_W)

    @classmethod
    def from_field(
        cls,
        field: "ExactDistanceField",
        spacing: float = 0.01,
        pad: float = 0.3,
        bounds_W: np.ndarray | None = None,
        exact_band: float = 0.1,
        coarse_factor: int = 4,
    ) -> "GridDistanceField":
        """Sample a numpy field on a grid covering ``bounds_W`` (default: its cloud grown by pad).

        Nodes within ``exact_band`` (m) of the scene get the field's exact value. Farther
        nodes, where a nearest-neighbour query is slow (many near-equidistant points) and
        precision does not matter for a 1 cm margin, get the trilinear interpolation of the
        exact field on a grid ``coarse_factor`` times coarser (a 1-Lipschitz field, so the
        coarse interpolation is off by at most ``coarse_factor * spacing * sqrt(3) / 2``
        and the band test below is safe).
        """
        from scipy import ndimage

        if not spacing > 0:
            raise SceneCloudError(f"spacing must be > 0 m, got {spacing}")
        if int(coarse_factor) < 1:
            raise SceneCloudError(f"coarse_factor must be a positive integer, got {coarse_factor}")
        k = int(coarse_factor)
        if bounds_W is None:
            pts = field.points_W
            bounds_W = np.stack([pts.min(axis=0) - pad, pts.max(axis=0) + pad])
            if getattr(field, "solid", None) is not None:  # the walls end at the floor
                bounds_W[0, 2] = max(bounds_W[0, 2], field.solid.floor_z)
        b = np.asarray(bounds_W, dtype=np.float64)
        if b.shape != (2, 3) or np.any(b[1] <= b[0]):
            raise SceneCloudError(f"bounds_W must be (2, 3) [lower; upper] with upper > lower, got {b}")
        n = np.ceil((b[1] - b[0]) / spacing).astype(int) + 1

        def nodes(step: float, counts: np.ndarray) -> np.ndarray:
            axes = [b[0, j] + step * np.arange(counts[j]) for j in range(3)]
            return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)

        P = nodes(spacing, n)
        if k == 1:
            d = field.distance(P)
        else:
            nc = (n - 1 + k - 1) // k + 1
            dc = field.distance(nodes(spacing * k, nc)).reshape(*nc)
            idx = np.stack(np.meshgrid(*[np.arange(m) / k for m in n], indexing="ij"), axis=0)
            d = ndimage.map_coordinates(dc, idx.reshape(3, -1), order=1, mode="nearest")
            near = np.abs(d) < exact_band + k * spacing * np.sqrt(3.0) / 2
            d[near] = field.distance(P[near])
        out = cls(d.reshape(*n), b[0], spacing)
        out.points_W = field.points_W
        out.exact = field
        out.exact_band = float(exact_band)
        return out

    # ---------------------------------------------------------------- numpy path
    def _locate(self, p: np.ndarray):
        u = (p - self.origin_W) / self.spacing
        uc = np.clip(u, 0.0, self.shape - 1.0)
        i0 = np.minimum(np.floor(uc).astype(np.int64), self.shape - 2)
        f = uc - i0
        outside = (u - uc) * self.spacing  # exactly 0 inside the grid
        return i0, f, outside

    def distance_and_gradient(self, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = check_points(p_W, "p_W")
        i0, f, out = self._locate(p)
        v = self.values
        sy, sz = v.shape[1] * v.shape[2], v.shape[2]
        # the 8 cell corners, (a, b, e) in C order, as one gather from the flat grid
        corner = self.__dict__.get("_corner")
        if corner is None or corner[0] != v.shape:
            corner = self._corner = (v.shape, np.array([a * sy + b * sz + e for a in (0, 1) for b in (0, 1)
                                                        for e in (0, 1)], np.int64))
        corner = corner[1]
        flat0 = i0[:, 0] * sy + i0[:, 1] * sz + i0[:, 2]
        c = v.reshape(-1).take(corner[:, None] + flat0[None]).reshape(2, 2, 2, len(p))
        fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
        cx = c[0] * (1 - fx) + c[1] * fx            # (2, 2, N) over (y, z)
        cxy = cx[0] * (1 - fy) + cx[1] * fy          # (2, N) over z
        d = cxy[0] * (1 - fz) + cxy[1] * fz
        dx = c[1] - c[0]
        gx = ((dx[0, 0] * (1 - fy) + dx[1, 0] * fy) * (1 - fz) + (dx[0, 1] * (1 - fy) + dx[1, 1] * fy) * fz)
        gy = (cx[1] - cx[0])
        gy = gy[0] * (1 - fz) + gy[1] * fz
        gz = cxy[1] - cxy[0]
        g = np.empty((len(p), 3))
        g[:, 0], g[:, 1], g[:, 2] = gx, gy, gz
        g /= self.spacing
        r = np.sqrt(np.add.reduce(out * out, axis=1))  # np.linalg.norm(out, axis=1)'s own arithmetic, less overhead
        far = r > 0
        if far.any():  # beyond the grid: d(clamp) + |p - clamp|, gradient along the outward offset
            d = d + r
            g[far] = out[far] / r[far, None]
        return d, g

    # ---------------------------------------------------------------- torch path
    def _torch_values(self, dtype, device):  # noqa: ANN001
        import torch

        key = (dtype, device)
        if key not in self._torch_cache:
            self._torch_cache[key] = (
                torch.as_tensor(self.values, dtype=dtype, device=device).reshape(-1),
                torch.as_tensor(self.origin_W, dtype=dtype, device=device),
                torch.as_tensor(self.shape - 1, dtype=dtype, device=device),
                torch.as_tensor(self.shape, device=device),
            )
        return self._torch_cache[key]

    def _torch_offsets(self, sy: int, sz: int, device):  # noqa: ANN001, ANN202
        import torch

        key = ("offs", device)
        if key not in self._torch_cache:
            self._torch_cache[key] = torch.tensor(
                [a * sy + b * sz + e for a in (0, 1) for b in (0, 1) for e in (0, 1)], device=device)
        return self._torch_cache[key]

    def distance_and_gradient_torch(self, p_W: "torch.Tensor") -> tuple["torch.Tensor", "torch.Tensor"]:
        """(..., 3) -> value (...,) and gradient (..., 3), no autograd graph."""
        import torch

        with torch.no_grad():
            flat, origin, upper, shape = self._torch_values(p_W.dtype, p_W.device)
            p = p_W.reshape(-1, 3)
            u = (p - origin) / self.spacing
            uc = torch.clamp(u, min=torch.zeros_like(upper), max=upper)
            i0f = torch.clamp(uc.floor(), max=upper - 1)
            f = uc - i0f
            i0 = i0f.long()
            sy, sz = int(shape[1] * shape[2]), int(shape[2])
            base = i0 @ torch.tensor([sy, sz, 1], device=p.device)
            offs = self._torch_offsets(sy, sz, p.device)
            c = flat[base[:, None] + offs].reshape(-1, 2, 2, 2)
            fx, fy, fz = f[:, 0, None, None], f[:, 1, None], f[:, 2]
            cx = torch.lerp(c[:, 0], c[:, 1], fx)               # (N, 2, 2) over (y, z)
            cxy = torch.lerp(cx[:, 0], cx[:, 1], fy)            # (N, 2) over z
            d = torch.lerp(cxy[:, 0], cxy[:, 1], fz)
            gx = torch.lerp(c[:, 1, 0] - c[:, 0, 0], c[:, 1, 1] - c[:, 0, 1], fy)
            gx = torch.lerp(gx[:, 0], gx[:, 1], fz)
            gy = torch.lerp(cx[:, 1, 0] - cx[:, 0, 0], cx[:, 1, 1] - cx[:, 0, 1], fz)
            gz = cxy[:, 1] - cxy[:, 0]
            g = torch.stack([gx, gy, gz], dim=1) / self.spacing
            off = (u - uc) * self.spacing  # exactly 0 inside the grid
            far = off.abs().amax(dim=1) > 0
            if bool(far.any()):  # beyond the grid: d(clamp) + |p - clamp|, gradient along the offset
                r = off[far].norm(dim=1)
                d = d.clone()
                d[far] = d[far] + r
                g[far] = off[far] / r[:, None]
        return d.reshape(p_W.shape[:-1]), g.reshape(p_W.shape)

    def distance_torch(self, p_W: "torch.Tensor") -> "torch.Tensor":
        """Differentiable (..., 3) -> (...,): value and gradient in one vectorised pass."""
        return _field_function().apply(p_W, self)

    _value_and_grad_for_torch = distance_and_gradient_torch
