"""The scene as a solid: an occupancy fill below observed surfaces (a height map).

A fused depth-camera cloud of a table shows only the table's top: the cloud is a
thin shell and its nearest-neighbour distance is unsigned, so a sphere that sinks
into the table is pushed *down* (away from the top) by the distance gradient.
We therefore give the scene an inside. Cameras that look at the workspace from
above cannot see what lies below the highest surface they observe in a vertical
column, so everything below it is treated as solid (the conservative reading of
the unobserved region):

* the ground is divided into square cells of side ``cell`` (m) in the world x-y plane;
* ``top_z[i, j]`` is the highest cloud point in cell (i, j) (holes of a sparse cloud
  up to 3 cells wide are closed with a 5x5 grey closing), or ``floor_z`` where a cell
  is empty;
* a point p_W is inside the solid when ``z < top_z[cell(x, y)]`` and that cell is not empty.

The solid's surface is made of its column tops and *side walls* (vertical faces
between a column and a lower neighbour, which no camera saw). Column tops are rounded
up to ``HEIGHT_QUANTUM_M`` (4 mm) above the floor (:meth:`quantized`), so that equal
tops merge into few boxes: the scene geometry of the independent verification
(:meth:`boxes`) and, with their free-space complement (:meth:`column_and_free_boxes`),
the exact signed distance field (:class:`jfto_drake.collision.ExactDistanceField`).
:meth:`wall_points` samples the walls and tops (for drawing samples near the surfaces).

Unobserved cells within the observed area (the robot's footprint, cut out of the
cameras' cloud; table patches in a fixture's camera shadow) are filled (enclosed holes
to the lowest top around them, the rest of the observed area's convex hull at the
support level), so they do not read as wells of free space through the table.

Limitations (stated, not hidden): overhangs (a shelf seen from the side, the space
under a table) are filled; the top of each column is the highest point in its cell,
so a sloped surface is staircased at ``cell`` resolution.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jfto_drake.errors import JftoError

#: Column tops are rounded up to multiples of this (m) above the floor: the scene boxes of the
#: verification and the exact distance field share it, so both see the same solid.
HEIGHT_QUANTUM_M = 0.004


class SceneCloudError(JftoError, ValueError):
    """A scene point cloud (or a query) is malformed: wrong shape, empty, or not finite."""


def check_points(p: np.ndarray, name: str = "points_W") -> np.ndarray:
    """Return ``p`` as a float64 (N, 3) array; raise SceneCloudError naming the problem."""
    arr = np.asarray(p, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise SceneCloudError(f"{name} must have shape (N, 3) in metres, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SceneCloudError(f"{name} contains NaN or inf; remove those points first")
    return arr


def _fill_enclosed_holes(top: np.ndarray, floor_z: float) -> np.ndarray:
    """Empty cells (top == floor_z) in 4-connected regions that do not touch the map's edge
    get the lowest top among the filled cells bordering their region (8-neighbourhood)."""
    from scipy import ndimage

    empty = ~(top > floor_z)
    labels, n = ndimage.label(empty)
    if n == 0:
        return top
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    out = top.copy()
    for k in range(1, n + 1):
        if k in edge:
            continue
        hole = labels == k
        rim = ndimage.binary_dilation(hole, structure=np.ones((3, 3), bool)) & ~hole & ~empty
        if rim.any():
            out[hole] = top[rim].min()
    return out


def _fill_unobserved(top: np.ndarray, floor_z: float) -> np.ndarray:
    """Empty cells inside the 2-D convex hull of the filled cells get the support level (the
    5th percentile of the filled tops)."""
    from scipy.spatial import ConvexHull, QhullError

    filled = top > floor_z
    empty = ~filled
    if filled.sum() < 3 or not empty.any():
        return top
    ij = np.argwhere(filled).astype(float)
    try:
        hull = ConvexHull(ij)
    except QhullError:  # all filled cells on a line: no area to fill
        return top
    cand = np.argwhere(empty)
    # inside the hull: on the inner side of every facet (A x + b <= 0)
    inside = np.all(cand.astype(float) @ hull.equations[:, :2].T + hull.equations[:, 2] <= 1e-9, axis=1)
    out = top.copy()
    out[cand[inside, 0], cand[inside, 1]] = np.quantile(top[filled], 0.05)
    return out


@dataclass(frozen=True)
class HeightmapSolid:
    """Columns of solid below the observed surfaces, in the world frame W (z up).

    Attributes:
        origin_xy: (2,) world x, y of the lower corner of cell (0, 0), m.
        cell: side of a square cell, m.
        top_z: (nx, ny) top of each column, m; ``floor_z`` where the cell is empty.
        floor_z: bottom of every column, m (the solid spans floor_z < z < top_z).
    """

    origin_xy: np.ndarray
    cell: float
    top_z: np.ndarray
    floor_z: float

    @classmethod
    def from_points(
        cls,
        points_W: np.ndarray,
        cell: float = 0.01,
        fill_depth: float = 0.3,
        floor_z: float | None = None,
        close_size: int = 5,
        fill_holes: bool = True,
    ) -> "HeightmapSolid":
        """Build the solid from a scene cloud.

        Args:
            points_W: (M, 3) scene points in W, m.
            cell: cell side, m; should exceed the cloud's point spacing (holes up to one
                cell wide are closed).
            fill_depth: the columns reach ``fill_depth`` below the lowest point, m
                (ignored when ``floor_z`` is given).
            floor_z: explicit bottom of the columns, m.
            close_size: side (cells) of the grey closing that fills the gaps of a sparse
                cloud (holes up to ``close_size - 2`` cells wide); 0 or 1 disables it. The
                default (5) suits the benchmark clouds (1.2 cm voxels in 1 cm cells).
            fill_holes: fill the unobserved cells within the observed area: every region of
                empty cells that the observed surface encloses (the cut-out robot footprint)
                up to the lowest top around it, then every other empty cell inside the
                convex hull of the observed cells (a table patch in a fixture's camera
                shadow, open to the table's edge) at the support level (the 5th percentile
                of the observed tops: the table). Left empty, such cells read as wells of
                free space through the table.
        """
        from scipy import ndimage

        p = check_points(points_W, "scene_points_W")
        if len(p) == 0:
            raise SceneCloudError("scene_points_W is empty; give at least one point")
        if not cell > 0:
            raise SceneCloudError(f"cell must be > 0 m, got {cell}")
        fz = float(p[:, 2].min() - fill_depth) if floor_z is None else float(floor_z)
        if fz >= p[:, 2].max():
            raise SceneCloudError(f"floor_z={fz} must lie below the highest scene point {p[:, 2].max():.3f}")
        origin = p[:, :2].min(axis=0) - cell  # one empty cell of border all round
        ij = np.floor((p[:, :2] - origin) / cell).astype(np.int64)
        nx, ny = ij.max(axis=0) + 2
        top = np.full((nx, ny), fz)
        np.maximum.at(top, (ij[:, 0], ij[:, 1]), np.maximum(p[:, 2], fz))
        if close_size > 1:
            top = np.maximum(top, ndimage.grey_closing(top, size=(close_size, close_size), mode="nearest"))
        if fill_holes:
            top = _fill_unobserved(_fill_enclosed_holes(top, fz), fz)
        return cls(origin_xy=origin, cell=float(cell), top_z=top, floor_z=fz)

    # ------------------------------------------------------------------ queries
    def column_top(self, p_W: np.ndarray) -> np.ndarray:
        """(N,) top of the column under each point (floor_z outside the map), m."""
        ij = np.floor((p_W[..., :2] - self.origin_xy) / self.cell).astype(np.int64)
        nx, ny = self.top_z.shape
        ok = (ij[..., 0] >= 0) & (ij[..., 0] < nx) & (ij[..., 1] >= 0) & (ij[..., 1] < ny)
        out = np.full(p_W.shape[:-1], self.floor_z)
        out[ok] = self.top_z[ij[ok, 0], ij[ok, 1]]
        return out

    def inside(self, p_W: np.ndarray) -> np.ndarray:
        """(N,) bool: the point lies inside the filled solid.

        Columns are treated as reaching down for ever (so the sign does not flip at the
        floor); the side walls are sampled down to ``floor_z`` only, which is why
        distance grids stop at ``floor_z``.
        """
        top = self.column_top(p_W)
        return (top > self.floor_z) & (p_W[..., 2] < top)

    def wall_points(self, spacing: float | None = None) -> np.ndarray:
        """(K, 3) points on the solid's inferred faces (the bottom is left open), m.

        Side walls lie on the shared edge of each column and a lower 4-neighbour, from
        the neighbour's top to the column's top; column tops are sampled too (a top is
        the highest point of its cell, or raised by the hole closing where no point
        was seen). Spacing ``spacing`` (default cell/2). With these, the signed
        distance is continuous to within about a quarter cell across the solid's boundary.
        """
        h = self.cell / 2 if spacing is None else float(spacing)
        top = np.pad(self.top_z, 1, constant_values=self.floor_z)
        core = top[1:-1, 1:-1]
        nx, ny = core.shape
        I, J = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        pts = []
        n_along = max(1, int(np.ceil(self.cell / h)))
        along = (np.arange(n_along) + 0.5) / n_along  # fractions along an edge
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nb = top[1 + di:1 + di + nx, 1 + dj:1 + dj + ny]
            mask = core > nb + 1e-9
            if not mask.any():
                continue
            i, j = I[mask], J[mask]
            z_hi, z_lo = core[mask], nb[mask]
            n_z = np.maximum(1, np.ceil((z_hi - z_lo) / h).astype(np.int64)) + 1
            rep = np.repeat(np.arange(len(i)), n_z)
            k = np.arange(rep.size) - np.repeat(np.cumsum(n_z) - n_z, n_z)
            z = z_lo[rep] + (z_hi[rep] - z_lo[rep]) * k / (n_z[rep] - 1)
            # edge position: x (or y) fixed at the shared face, the other coordinate along it
            if di != 0:
                x = (i[rep] + (1.0 if di > 0 else 0.0))[:, None] * np.ones((1, n_along))
                y = j[rep][:, None] + along[None, :]
            else:
                y = (j[rep] + (1.0 if dj > 0 else 0.0))[:, None] * np.ones((1, n_along))
                x = i[rep][:, None] + along[None, :]
            xy = np.stack([x.ravel(), y.ravel()], axis=1) * self.cell + self.origin_xy
            pts.append(np.column_stack([xy, np.repeat(z, n_along)]))
        # column tops: the sign flips there, so the surface must be sampled there too (a
        # cell's top is its highest point, and the hole closing raises cells with no point)
        filled = core > self.floor_z
        if filled.any():
            i, j = I[filled], J[filled]
            fx, fy = np.meshgrid(along, along, indexing="ij")
            x = (i[:, None] + fx.ravel()[None]) * self.cell + self.origin_xy[0]
            y = (j[:, None] + fy.ravel()[None]) * self.cell + self.origin_xy[1]
            z = np.repeat(core[filled][:, None], fx.size, axis=1)
            pts.append(np.column_stack([x.ravel(), y.ravel(), z.ravel()]))
        return np.concatenate(pts, axis=0) if pts else np.zeros((0, 3))

    def quantized(self, height_quantum: float = HEIGHT_QUANTUM_M, min_height: float = 1e-4) -> "HeightmapSolid":
        """The same solid with every column top rounded *up* to a multiple of ``height_quantum``
        (m) above the floor (columns lower than ``min_height`` become empty). The rounded
        solid contains the original one and is at most ``height_quantum`` taller; equal
        rounded tops merge into few boxes (:meth:`boxes`). ``height_quantum <= 0``: no rounding."""
        h = self.top_z - self.floor_z
        empty = h < min_height
        if height_quantum > 0:
            h = np.ceil(h / float(height_quantum) - 1e-9) * float(height_quantum)
        top = np.where(empty, self.floor_z, self.floor_z + h)
        return HeightmapSolid(origin_xy=self.origin_xy, cell=self.cell, top_z=top, floor_z=self.floor_z)

    def _rectangles(self, key: np.ndarray, skip: np.ndarray) -> list[tuple[int, int, int, int, int]]:
        """Greedy merge of equal-``key`` cells into rectangles (i0, j0, i1, j1, key), cells
        i0..i1 x j0..j1 inclusive, leaving out ``skip`` cells."""
        nx, ny = key.shape
        used = skip.copy()
        out = []
        for i in range(nx):
            for j in range(ny):
                if used[i, j]:
                    continue
                k = key[i, j]
                j2 = j
                while j2 + 1 < ny and not used[i, j2 + 1] and key[i, j2 + 1] == k:
                    j2 += 1
                i2 = i
                while i2 + 1 < nx and np.all(~used[i2 + 1, j:j2 + 1]) and np.all(key[i2 + 1, j:j2 + 1] == k):
                    i2 += 1
                used[i:i2 + 1, j:j2 + 1] = True
                out.append((i, j, i2, j2, int(k)))
        return out

    def _keys(self, height_quantum: float, min_height: float) -> tuple[np.ndarray, np.ndarray, float]:
        q = float(height_quantum) if height_quantum > 0 else 1e-6
        key = np.ceil((self.top_z - self.floor_z) / q - 1e-9).astype(np.int64)
        return key, (self.top_z - self.floor_z) < min_height, q

    def boxes(self, min_height: float = 1e-4, height_quantum: float = HEIGHT_QUANTUM_M) -> tuple[np.ndarray, np.ndarray]:
        """The solid as few axis-aligned boxes: greedy merge of equal-height cells.

        Column tops are first rounded *up* to multiples of ``height_quantum`` (m) above
        the floor, so a noisy table top merges into few boxes; the boxes are therefore
        up to ``height_quantum`` taller than the columns (conservative). The boxes are
        exactly the columns of :meth:`quantized` (``height_quantum``) from floor_z up.

        Returns:
            centers_W: (K, 3) box centres in W, m.
            sizes: (K, 3) full box extents along x, y, z, m.
        """
        key, empty, q = self._keys(height_quantum, min_height)
        centers, sizes = [], []
        for i, j, i2, j2, k in self._rectangles(key, empty):
            z_top = self.floor_z + k * q
            lo = self.origin_xy + np.array([i, j]) * self.cell
            hi = self.origin_xy + np.array([i2 + 1, j2 + 1]) * self.cell
            centers.append([*(0.5 * (lo + hi)), 0.5 * (z_top + self.floor_z)])
            sizes.append([*(hi - lo), z_top - self.floor_z])
        return np.asarray(centers, dtype=float).reshape(-1, 3), np.asarray(sizes, dtype=float).reshape(-1, 3)

    def column_and_free_boxes(self, far: float = 1e6) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """The solid and its complement as unions of boxes (lo (K, 3), hi (K, 3)), m.

        Solid: merged columns of equal top, from ``-far`` (the columns reach down for ever,
        as :meth:`inside`) to their top. Complement (free space): above each merged column
        from its top to ``+far``, and every empty cell's whole column. The map's border
        ring of empty cells separates the solid from everything outside the map, so the
        nearest free point of a point inside the solid is always in one of these boxes.
        Tops are taken as they are (use :meth:`quantized` first to merge noisy tops).
        """
        key = np.round((self.top_z - self.floor_z) / 1e-9).astype(np.int64)
        empty = ~(self.top_z > self.floor_z)
        key[empty] = -1
        s_lo, s_hi, f_lo, f_hi = [], [], [], []
        for i, j, i2, j2, k in self._rectangles(key, np.zeros_like(empty)):
            lo = self.origin_xy + np.array([i, j]) * self.cell
            hi = self.origin_xy + np.array([i2 + 1, j2 + 1]) * self.cell
            if k < 0:
                f_lo.append([*lo, -far])
                f_hi.append([*hi, far])
                continue
            top = float(self.top_z[i, j])
            s_lo.append([*lo, -far])
            s_hi.append([*hi, top])
            f_lo.append([*lo, top])
            f_hi.append([*hi, far])
        # everything outside the map is free: four slabs around it
        x0, y0 = self.origin_xy
        x1, y1 = self.origin_xy + np.array(self.top_z.shape) * self.cell
        f_lo += [[-far, -far, -far], [x1, -far, -far], [x0, -far, -far], [x0, y1, -far]]
        f_hi += [[x0, far, far], [far, far, far], [x1, y0, far], [x1, far, far]]
        arr = lambda a: np.asarray(a, dtype=float).reshape(-1, 3)  # noqa: E731
        return (arr(s_lo), arr(s_hi)), (arr(f_lo), arr(f_hi))
