"""The collision score S_C (paper, Sec. IV-E) on batches of point sets.

    S_C = (1/T) sum_{t=0}^{T} sum_p max(0, l - dist(p)) / l,     dist(p) = d_field(p) - r_p

for T + 1 waypoints (t = 0..T, the paper's normalisation; 1 when there is one
waypoint), P points (robot spheres with radius r_p, carried-object points with
r_p = 0) and margin l (m). Points may be switched off per waypoint by ``active``, and
a per-point, per-waypoint offset ``o <= 0`` (m) lowers the clearance a point needs:

    hinge = max(0, l - (dist(p) - o)) / l      (zero while dist(p) >= l + o)

which is how the expected contacts are priced (the object on its support at lift-off
may stay as deep as at t = 0, a tool in a fixture as deep as demonstrated; see
:mod:`jfto_drake.collision.robot_terms`). Without ``offsets`` it is the paper's S_C.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from jfto_drake.collision.solid import SceneCloudError

if TYPE_CHECKING:  # pragma: no cover
    import torch

    from jfto_drake.collision.fields import DistanceField

DEFAULT_MARGIN_M = 0.01


def check_margin(margin: float) -> float:
    m = float(margin)
    if not m > 0:
        raise SceneCloudError(f"margin must be > 0 m (the paper's l, default {DEFAULT_MARGIN_M}), got {margin}")
    return m


def clearance_torch(field: "DistanceField", points_W: "torch.Tensor", radii: "torch.Tensor") -> "torch.Tensor":
    """(..., P, 3), (P,) -> (..., P) clearance d(p) - r, m, differentiable."""
    return field.distance_torch(points_W) - radii


def collision_score_torch(
    field: "DistanceField",
    points_W: "torch.Tensor",
    radii: "torch.Tensor",
    margin: float = DEFAULT_MARGIN_M,
    active: "torch.Tensor | None" = None,
    offsets: "torch.Tensor | None" = None,
) -> "torch.Tensor":
    """S_C of a batch of trajectories, differentiable w.r.t. ``points_W``.

    Args:
        field: any distance field (its ``distance_torch``).
        points_W: (B, T+1, P, 3) point positions in W at each waypoint, m.
        radii: (P,) radius of each point (0 for object points), m.
        margin: l, m.
        active: optional (B, T+1, P) or (T+1, P) bool/0-1 mask; inactive points add nothing.
        offsets: optional (B, T+1, P) or (T+1, P) clearance offsets o (m, normally <= 0):
            the hinge of a point is ``max(0, l - (d - r - o)) / l``. None: all 0.

    Returns:
        (B,) score, dimensionless (0 when every point clears the scene by l).
    """
    import torch

    l = check_margin(margin)
    if points_W.ndim != 4 or points_W.shape[-1] != 3:
        raise SceneCloudError(f"points_W must be (B, T+1, P, 3), got {tuple(points_W.shape)}")
    radii = torch.as_tensor(radii, dtype=points_W.dtype, device=points_W.device)
    if radii.shape != points_W.shape[2:3]:
        raise SceneCloudError(f"radii must be (P,) = ({points_W.shape[2]},), got {tuple(radii.shape)}")
    clear = clearance_torch(field, points_W, radii)  # (B, T+1, P)
    if offsets is not None:
        o = torch.as_tensor(offsets, dtype=clear.dtype, device=points_W.device)
        if o.shape[-2:] != clear.shape[-2:] or o.ndim not in (2, 3):
            raise SceneCloudError(f"offsets must be (B, T+1, P) or (T+1, P) like the points, got {tuple(o.shape)}")
        clear = clear - o
    hinge = torch.relu(l - clear) / l  # (B, T+1, P)
    if active is not None:
        a = torch.as_tensor(active, device=points_W.device)
        if a.shape[-2:] != hinge.shape[-2:]:
            raise SceneCloudError(f"active must be (B, T+1, P) or (T+1, P) like the points, got {tuple(a.shape)}")
        hinge = hinge * a.to(hinge.dtype)
    n_wp = points_W.shape[1]
    return hinge.sum(dim=(1, 2)) / max(n_wp - 1, 1)
