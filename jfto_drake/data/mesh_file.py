"""A user's object mesh file -> the arrays a demonstration set holds (numpy only for .ply and .obj).

``read_mesh(path, scale)`` reads the triangle mesh (vertices in the file's frame, times
``scale``: 0.001 for a file in millimetres); ``mesh_points(mesh, n)`` samples the object
cloud ``object_points_O`` on its surface. Other formats (.stl, .off, .gltf, .glb) go through
open3d's reader.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from jfto_drake.errors import DemoFormatError


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Wavefront OBJ: ``v x y z`` and ``f a b c ...`` lines (``a/t/n`` forms, negative indices;
    polygons split into triangle fans); every other line is skipped."""
    V, F = [], []
    for k, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        try:
            if parts[0] == "v":
                V.append([float(x) for x in parts[1:4]])
            elif parts[0] == "f":
                idx = [int(p.split("/")[0]) for p in parts[1:]]
                idx = [i - 1 if i > 0 else len(V) + i for i in idx]
                F += [[idx[0], idx[j], idx[j + 1]] for j in range(1, len(idx) - 1)]
        except (ValueError, IndexError) as exc:
            raise DemoFormatError(f"{path}, line {k}: cannot read {line.strip()!r} ({exc}); an OBJ vertex is "
                                  "'v x y z', a face 'f i j k' with 1-based vertex indices") from exc
    return np.asarray(V, float).reshape(-1, 3), np.asarray(F, np.int64).reshape(-1, 3)


def read_mesh(path, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The triangle mesh in ``path`` -> ``(V (N, 3) float, F (M, 3) int)``, V times ``scale``
    (a demonstration set is in metres: ``scale=0.001`` for a file in millimetres).

    .ply (``jfto_drake.data.ply``) and .obj are read with numpy; .stl, .off, .gltf and .glb with
    open3d. Raises :class:`~jfto_drake.errors.DemoFormatError` naming the file when it is missing,
    has no triangles, or a face names a vertex it does not have."""
    p = Path(path)
    if not p.is_file():
        raise DemoFormatError(f"{p}: no such mesh file")
    ext = p.suffix.lower()
    if ext == ".ply":
        from jfto_drake.data.ply import read_ply

        V, F = read_ply(p)
    elif ext == ".obj":
        V, F = _read_obj(p)
    elif ext in (".stl", ".off", ".gltf", ".glb"):
        import open3d as o3d

        m = o3d.io.read_triangle_mesh(str(p))
        V, F = np.asarray(m.vertices, float), np.asarray(m.triangles, np.int64)
    else:
        raise DemoFormatError(f"{p}: unknown mesh format {ext!r}; use .ply, .obj, .stl, .off, .gltf or .glb")
    if F is None or len(F) == 0:
        raise DemoFormatError(f"{p}: the file has no triangles (a mesh needs faces; a point cloud is not one)")
    V, F = np.asarray(V, float) * float(scale), np.asarray(F, np.int64)
    if F.min() < 0 or F.max() >= len(V):
        raise DemoFormatError(f"{p}: a face names vertex {int(F.max()) if F.max() >= len(V) else int(F.min())} "
                              f"but the file has {len(V)} vertices")
    return V, F


def mesh_points(mesh: tuple[np.ndarray, np.ndarray], n: int = 2048, seed: int = 0) -> np.ndarray:
    """(n, 3) points sampled uniformly by area on ``mesh`` = (V, F), in V's frame: the object cloud
    ``object_points_O`` of a demonstration set made from a mesh."""
    from jfto_drake.data.mesh import sample_surface

    V, F = mesh
    return sample_surface(np.asarray(V, float), np.asarray(F, np.int64), int(n), np.random.default_rng(seed))
