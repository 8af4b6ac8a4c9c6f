"""Task scenes: the table, the Piper's base, the task fixtures, and their depth-camera clouds.

World frame W = the Piper's base frame (``base_link``): +x forward from the robot,
+y to the robot's left, +z up; the table top is the plane z = 0 and the robot stands on
it at the origin. The human demonstrator stands across the table at x ~ 0.9 m, facing
the robot, and two calibrated cameras (a stereo pair with a 0.20 m baseline) look at
the workspace from behind the human's right shoulder.

``scene_cloud(scene, rng)`` samples what those two depth cameras see of the static
scene (visible surfaces only, depth noise, voxel downsampled), not the perfect meshes.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from jfto_drake.data.mesh import Mesh, box, cylinder, merge, pose, revolve, rot, transform
from jfto_drake.data.objects import make_object


@dataclass(frozen=True)
class Camera:
    """Pinhole camera (Drake/OpenCV convention: C's z forward, x right, y down).

    ``X_WC`` (4, 4) camera pose in W; ``width``, ``height`` px; ``fx, fy, cx, cy`` px.
    """

    name: str
    X_WC: np.ndarray
    width: int = 320
    height: int = 240
    fx: float = 300.0
    fy: float = 300.0
    cx: float = 159.5
    cy: float = 119.5

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov_y(self) -> float:
        """Vertical field of view (rad)."""
        return 2.0 * float(np.arctan2(0.5 * self.height, self.fy))

    def rays_W(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel rays: origin (3,) and unit directions (H, W, 3) in W."""
        u, v = np.meshgrid(np.arange(self.width, dtype=float), np.arange(self.height, dtype=float))
        d_C = np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1)
        d_W = d_C @ self.X_WC[:3, :3].T
        return self.X_WC[:3, 3].copy(), d_W / np.linalg.norm(d_W, axis=-1, keepdims=True)

    def to_dict(self) -> dict:
        return {"name": self.name, "X_WC": self.X_WC.tolist(), "width": self.width, "height": self.height,
                "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy}

    @staticmethod
    def from_dict(d: dict) -> "Camera":
        return Camera(d["name"], np.asarray(d["X_WC"], dtype=float), int(d["width"]), int(d["height"]),
                      float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]))


def look_at(p_WC: np.ndarray, p_WT: np.ndarray, up_W=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) X_WC of a camera at ``p_WC`` looking at ``p_WT`` (z forward, y down, x right)."""
    p_WC, p_WT = np.asarray(p_WC, float), np.asarray(p_WT, float)
    z = p_WT - p_WC
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up_W, float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("camera view direction is parallel to the up vector")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return pose(np.stack([x, y, z], axis=1), p_WC)


STEREO_BASELINE_M = 0.20


def stereo_cameras(target_W=(0.33, 0.0, 0.10), baseline: float = STEREO_BASELINE_M,
                   width: int = 480, height: int = 360) -> tuple[Camera, Camera]:
    """The two calibrated cameras: left/right of a rig at (0.95, -0.25, 0.55) m looking at ``target_W``.

    Both share the left camera's orientation; the right camera sits ``baseline`` m
    along the left camera's +x axis (a rectified pair).
    """
    X_WL = look_at(np.array([0.95, -0.25, 0.55]), np.asarray(target_W, float))
    X_WR = X_WL.copy()
    X_WR[:3, 3] = X_WL[:3, 3] + baseline * X_WL[:3, 0]
    f = 0.5 * width / np.tan(np.deg2rad(0.5 * 62.0))
    kw = dict(width=width, height=height, fx=f, fy=f, cx=0.5 * width - 0.5, cy=0.5 * height - 0.5)
    return Camera("left", X_WL, **kw), Camera("right", X_WR, **kw)


@dataclass
class Fixture:
    """A static scene part: ``mesh`` (V, F) in W, and a name."""

    name: str
    mesh: Mesh


@dataclass
class Scene:
    """Static scene of one task in W: fixtures (table first), the robot base footprint."""

    task: str
    fixtures: list[Fixture]
    robot_base_W: np.ndarray = field(default_factory=lambda: np.eye(4))
    robot_footprint_radius: float = 0.10

    def merged_mesh(self) -> Mesh:
        return merge([f.mesh for f in self.fixtures])


TABLE_SIZE = (1.10, 1.10, 0.04)
TABLE_CENTER = (0.30, 0.0, -0.02)


def _table() -> Fixture:
    return Fixture("table", box(TABLE_SIZE, TABLE_CENTER))


def _support(a: dict) -> list[Fixture]:
    """The rest block the object lies on at t = 0 (``a["support"]``: centre (x, y, top z), size
    (along, across) and direction in W, from ``tasks.specs.stand_rest``), standing on the table."""
    if "support" not in a:
        return []
    s = a["support"]
    c = np.asarray(s["center_W"], float)
    return [Fixture("rest_block", _yaw_box((s["size"][0], s["size"][1], c[2]), (c[0], c[1], 0.5 * c[2]), s["dir_W"]))]


def _yaw_box(size, center, direction) -> Mesh:
    """Box whose local x axis points along the horizontal part of ``direction``."""
    d = np.asarray(direction, float)
    return transform(box(size), pose(rot("z", float(np.arctan2(d[1], d[0]))), center))


def _hammer_fixtures(a: dict) -> list[Fixture]:
    top = np.asarray(a.get("nail_top_W", [0.30, 0.10, 0.09]), float)
    h = max(top[2] - 0.045, 0.02)  # the nail stands 4 cm out of the block, its head 5 mm below the face
    blk = box((0.10, 0.10, h), (top[0], top[1], 0.5 * h))
    nail = transform(cylinder(0.0025, 0.04, n_seg=10), pose(None, (top[0], top[1], h + 0.02)))
    head = transform(cylinder(0.006, 0.003, n_seg=12), pose(None, (top[0], top[1], h + 0.0415)))
    out = [Fixture("nail_block", blk), Fixture("nail", merge([nail, head]))]
    return out + _support(a)


def _cup_fixtures(a: dict) -> list[Fixture]:
    c = np.asarray(a.get("pour_W", [0.30, 0.20, 0.1]), float)
    V, F = make_object("bowl")
    return [Fixture("target_bowl", transform((V * np.array([1.2, 1.2, 1.0]), F), pose(None, (c[0], c[1], 0.0))))]


def _saw_fixtures(a: dict) -> list[Fixture]:
    cut = np.asarray(a.get("cut_W", [0.35, 0.10, 0.08]), float)
    d = a.get("blade_dir_W", [1.0, 0.0, 0.0])
    h = max(cut[2] + 0.002, 0.03)
    blk = transform(box((0.09, 0.26, h)), pose(rot("z", float(np.arctan2(d[1], d[0]))), (cut[0], cut[1], 0.5 * h)))
    return [Fixture("wood_block", blk)] + _support(a)


def _drill_fixtures(a: dict) -> list[Fixture]:
    tip = np.asarray(a.get("bit_deepest_W", [0.50, 0.10, 0.19]), float)
    d = np.asarray(a.get("bit_dir_W", [1.0, 0.0, 0.0]), float)
    d_h = np.array([d[0], d[1], 0.0]) / np.linalg.norm(d[:2])
    face = tip - 0.04 * d_h  # the bit enters 4 cm at its deepest
    h = tip[2] + 0.08
    c = face + 0.05 * d_h
    return [Fixture("foam_block", _yaw_box((0.10, 0.20, h), (c[0], c[1], 0.5 * h), d_h))]


def _solder_fixtures(a: dict) -> list[Fixture]:
    c = np.asarray(a.get("holder_center_W", [0.25, 0.22, 0.085]), float)
    ax = np.asarray(a.get("holder_axis_W", [0.64, 0.0, -0.77]), float)
    ax /= np.linalg.norm(ax)
    from jfto_drake.data.tasks.trajectory import axes

    tube = revolve(np.array([[0.016, -0.05], [0.016, 0.05], [0.013, 0.05], [0.013, -0.05]]), n_seg=20,
                   cap_bottom=False, cap_top=False)
    tube = transform(tube, pose(axes(z=-ax, x=[0.0, 0.0, 1.0] if abs(ax[2]) < 0.9 else [1.0, 0, 0]), c))
    low = c + 0.05 * ax  # lower end of the tube (the tip goes down the axis)
    post_h = max(low[2] - 0.03, 0.01)
    post = box((0.012, 0.012, post_h), (low[0], low[1], 0.03 + 0.5 * post_h))
    base = box((0.16, 0.14, 0.03), (low[0] + 0.02, low[1], 0.015))
    unit = box((0.06, 0.10, 0.06), (low[0] + 0.08, low[1] + 0.03, 0.06))
    out = [Fixture("solder_station", merge([base, unit])), Fixture("iron_holder", merge([tube, post]))]
    return out + _support(a)


def _tape_obstacle(a: dict) -> list[Fixture]:
    return [Fixture("obstacle", box((0.05, 0.05, 0.22), (0.33, 0.0, 0.11)))]  # 5 cm: demos pass >= 1.5 cm clear


_FIXTURES = {
    "hammer": _hammer_fixtures, "cup": _cup_fixtures, "saw": _saw_fixtures, "figure8": lambda a: [],
    "drill": lambda a: _drill_fixtures(a) + _support(a), "solder": _solder_fixtures, "metertape": lambda a: [],
    "metertape_multimodal": _tape_obstacle,
}

# Obstacles a planner adds at inference only (not seen in the demonstrations): the
# paper's "we introduce additional obstacles in inference" for the tape task.
INFERENCE_OBSTACLES: dict[str, list[dict]] = {
    "metertape": [{"name": "box_obstacle", "size": [0.08, 0.08, 0.18], "center_W": [0.42, 0.02, 0.09]}],
}


def make_scene(task: str, anchors: dict | None = None) -> Scene:
    """The static scene of benchmark task ``task`` (table + fixtures, in W).

    ``anchors``: where the task's motion uses its fixtures (the generator's
    ``scene_anchors``, stored in the task metadata); defaults place them nominally.
    """
    if task not in _FIXTURES:
        raise KeyError(f"unknown task {task!r}; known: {', '.join(_FIXTURES)}")
    return Scene(task, [_table(), *_FIXTURES[task](anchors or {})])


def raycast(mesh: Mesh, origin_W: np.ndarray, dirs_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cast rays (origin (3,), directions (..., 3)) at a mesh: hit distance (...,) (inf on miss), triangle id."""
    from jfto_drake._open3d import o3d

    V, F = mesh
    rs = o3d.t.geometry.RaycastingScene()
    rs.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
    shp = dirs_W.shape[:-1]
    rays = np.concatenate([np.broadcast_to(origin_W, dirs_W.shape), dirs_W], axis=-1).reshape(-1, 6)
    out = rs.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    return out["t_hit"].numpy().astype(float).reshape(shp), out["primitive_ids"].numpy().reshape(shp)


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """Mean point per occupied voxel (deterministic: voxels in lexicographic order)."""
    keys = np.floor(points / voxel).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = inv.max() + 1
    sums = np.zeros((n, 3))
    np.add.at(sums, inv, points)
    return sums / np.bincount(inv, minlength=n)[:, None]


def scene_cloud(scene: Scene, rng: np.random.Generator, cameras: tuple[Camera, ...] | None = None,
                depth_noise_m: float = 0.0015, voxel_m: float = 0.012, max_range_m: float = 2.0) -> np.ndarray:
    """(M, 3) points in W of the static scene as the depth cameras see it.

    Each camera's pixels are ray-cast against the fixtures; hits get Gaussian depth
    noise (``depth_noise_m`` std along the ray) and the union is voxel downsampled.
    Points over the robot's base footprint are removed (the robot is not part of the
    background the human's cameras record).
    """
    mesh = scene.merged_mesh()
    pts = []
    for cam in cameras or stereo_cameras():
        o, d = cam.rays_W()
        t, _ = raycast(mesh, o, d)
        ok = np.isfinite(t) & (t < max_range_m)
        tn = t[ok] + rng.normal(0.0, depth_noise_m, size=int(ok.sum()))
        pts.append(o + d[ok] * tn[:, None])
    P = voxel_downsample(np.concatenate(pts, axis=0), voxel_m)
    p_B = P - scene.robot_base_W[:3, 3]
    keep = np.hypot(p_B[:, 0], p_B[:, 1]) > scene.robot_footprint_radius
    return P[keep]
