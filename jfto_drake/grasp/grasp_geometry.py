"""A smooth form of the geometric grasp tests, for the optimizer (torch, differentiable in X_OG).

The verification's grasp check (``jfto_drake.grasp.check_grasp``) is a set of hard
tests on the object cloud moved into the grasp frame G, ``p_G = inv(X_OG) p_O``. The
classifier and the grasp-on-object distance keep G *near* the object but not *valid*
(drill, metertape: fingers in the handle, pads off centre). This module gives the
optimizer smooth stand-ins of the tests that failed, as constraint values for one grasp:

- ``penetration`` (m): ``sqrt(sum_p relu(depth_p + margin)^2)``, ``depth_p`` the Chebyshev
  depth of point p inside the open fingers' and the palm's boxes (``GripperDims``,
  positive inside, ``min_axis min(p - lo, hi - p)``); 0 when every object point is at
  least ``margin`` outside every box (the check's ``finger_or_palm_hits_cloud`` /
  ``inside_solid``). Bound: ``<= 0`` (C1: a squared hinge under the root, + 1e-12).
- ``centre`` (m): ``(y_max + y_min) / 2`` of the points in the closing region, with
  soft membership ``w_p = exp(-sum_faces softplus(-s_f / tau)^2)`` (``s_f`` the depth inside
  each face of the region; quadratic decay outside, so a point outside the region cannot
  win the extremes through its larger |y|) and soft extremes ``y_max = tau log sum_p w_p exp(y_p / tau)``
  (``y_min`` likewise); the check's ``off_centre`` (|centre| <= 4 mm). Bound: ``|centre| <=
  centre_tol_m``.
- ``count``: ``sum_p w_p`` scaled to the full cloud (the check's ``too_few_points``:
  at least 10 points of the ~5000-point mesh cloud). Bound: ``>= min_points``.

- ``antipodal_pos``, ``antipodal_neg`` (points, only with normals), default ``inner`` form
  (:meth:`GraspGeometry._antipodal_inner`): per side, ``n_good_in - smax(min_contact_points,
  n_patch / 2)`` where the good count's memberships (region faces, contact tolerance, friction
  cone) are shifted ``antipodal_shift`` temperatures *inside* the check's hard boundaries, so a
  point the check does not count as good weighs <= exp(-shift^2) and the optimizer cannot reach
  the bound through half-counted boundary points (the legacy form below could: solder's plan sat at
  ``antipodal_pos`` = 2.0 with no check-good point on +y). Bound ``>= antipodal_margin``.
- legacy form (``antipodal_form="legacy"``): per side (+y: the
  patch at y_max, -y: at y_min), ``n_good - smax(min_contact_points, n_patch / 2)`` with soft
  counts (scaled to the full cloud) of the contact patch (region membership times
  ``exp(-softplus((|y - y_ext| - contact_tol) / tau)^2)``) and of its points whose outward
  normal lies in the friction cone (patch weight times ``sigmoid((+-n.y - cos atan(mu)) /
  tau_cos)``); the check's ``not_antipodal`` (at least ``min_contact_points`` and half of
  the patch in the cone). ``smax`` is a log-sum-exp maximum (temperature 0.5 points).
  Bound: ``>= antipodal_margin``. mu, contact_tol and min_contact_points are the grasp
  module's ``GraspCriteria`` (``mu`` overridable here).

- ``flush_pos``, ``flush_neg`` (only with normals and ``flush``): ``sin^2`` of the tilt of the
  mean outward normal of each side's first-contact band (the points within ``flush_band_m`` of
  that side's soft extreme, inside the closing region and the friction cone; softmax weights at
  temperature ``flush_tau_m``) from the closing axis, in G. Bound ``<= sin^2(flush_tol_deg)``:
  the surface under each pad is parallel to it, so closing does not first touch a corner and then
  turn the object flat against the pad (metertape: faces tilted 4.5 deg, the simulated closing
  turned the case 3.9 deg).
- ``opposite`` (m): the distance in the pad plane (x_G, z_G) between the two bands' weighted
  centroids. The gradient of the object's width along y under a rotation w about an axis normal
  to y is ``w . (y x (c_+ - c_-))``: the contacts are opposite exactly when closing applies no
  torque (the width is stationary). Bound ``<= opposite_tol_m``.
  The verification reports a hard, independent measure of the same property
  (:func:`jfto_drake.grasp.flushness.flushness`: the rotation that closing parallel pads
  needs to seat the object, by descent of the hard width).

The smooth extremes over-estimate |y| by up to ``tau log n`` for n points on a flat pad
face; the two errors cancel in the centre for a face-symmetric grasp, which is why width
(whose errors add) is not constrained here (the classifier and the start grasp hold it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from jfto_drake.grasp.flushness import rot_xz


@dataclass
class GraspGeometryCfg:
    """Bounds and smoothing of the grasp-geometry constraint.

    margin_m: object points are kept this far outside the finger and palm boxes (0: the
        check's own box test; 1 mm rejected 21 of 94 valid GPG drill grasps, points within 1 mm
        of a finger are common on valid grasps).
    centre_tol_m: |centre| bound (the check's is 4 mm: 1 mm margin).
    min_points: soft count of the closing region (the check's is 10 points).
    tau_m: temperature of the soft membership and soft extremes.
    n_points: object points used (random subset of the mesh cloud, seeded); 5000 is the whole
        mesh cloud: with 1500 the antipodal values rejected 14% of the check-valid GPG grasps
        of solder (4% with 5000; ``tests/test_planning_antipodal.py`` measures the agreement).
    antipodal: add the two antipodal values (needs normals).
    mu: friction coefficient of the antipodal test (None: ``GraspCriteria().mu``).
    tau_cos: temperature of the soft friction-cone membership (in n.y units).
    antipodal_margin: lower bound of the antipodal values (soft points). Inner form 0.5: on
        solder's GPG pool + 3 mm / 3 deg perturbations (1096 grasps) 0.5% false accepts, 9.4% false
        rejects, and 0 of 16 grasps projected onto the bound rejected by the check (legacy form at
        2.0: 9.9% / 5.7%, 2 of 17 projected grasps ``not_antipodal``); ``out/anti`` measurement.
    antipodal_form: ``"inner"`` (default, see the module docstring) or ``"legacy"``.
    antipodal_tau_m: temperature (m) of the inner form's region and contact-patch memberships and
        of its soft extremes (overestimate <= tau log n: 0.5 mm for 100 points on a pad face).
    antipodal_tau_cos: temperature (n.y units) of the inner form's friction-cone membership.
    antipodal_shift: inward shift of the good count's memberships, in temperatures (1.5:
        weight exp(-2.25) = 0.1 on a hard boundary, 1 - 1e-2 at 3.5 temperatures inside;
        3 rejected 54% of solder's valid pool, the check's patches hold ~100 points near a 50% ratio).
    antipodal_shift_out: outward shift of the patch count's memberships (0: weight 0.62 on the
        boundary; 1.5 makes the patch an upper bound of the check's but rejects 15% of the pool).
    flush: add the flushness values ``flush_pos``, ``flush_neg``, ``opposite`` (needs normals).
    flush_band_m: depth (m) of each side's first-contact band below its soft extreme.
    flush_tau_m: temperature (m) of the band's memberships and of its soft extreme.
    flush_tol_deg: largest tilt (deg) of a band's mean normal from the closing axis.
    opposite_tol_m: largest distance (m) in the pad plane between the two bands' centroids.
        3 deg / 8 mm, measured on the first 200 grasp candidates that pass ``check_grasp`` and the
        other bounds: metertape 58 of 162 pass, 97% of them with a hard seat rotation
        (``flushness.py``) <= 2 deg (at 3 deg / 4 mm: 16 pass, 88%); figure8 16 of 133 pass at either,
        100% (the rejected ones: 11% <= 2 deg). 4 mm did not change figure8's simulated slip
        (0.71 cm / 5.2 deg either way). Starts outside the bounds are turned into them
        (:meth:`GraspGeometry.seat_search`, ``starts.reseat_starts``).
    cull: compute each value on the points that can change it at the grasp being evaluated
        (:meth:`GraspGeometry.active_points`; the same values to rounding, measured in
        ``tests/test_planning_grasp_geometry_cull.py``). False: every point, every time.
    cull_m: distance (m) from the closing region beyond which points are left out of the region's
        soft memberships (>= 14 of the largest temperature, ``tau_m``: weight <= exp(-50) relative).
    """

    margin_m: float = 0.0
    centre_tol_m: float = 0.003
    min_points: float = 15.0
    tau_m: float = 0.0005
    n_points: int = 5000
    antipodal: bool = True
    mu: float | None = None
    tau_cos: float = 0.02
    antipodal_margin: float = 0.5
    antipodal_form: str = "inner"
    antipodal_tau_m: float = 0.0001
    antipodal_tau_cos: float = 0.003
    antipodal_shift: float = 1.5
    antipodal_shift_out: float = 0.0
    flush: bool = True
    flush_band_m: float = 0.001
    flush_tau_m: float = 0.00025
    flush_tol_deg: float = 3.0
    opposite_tol_m: float = 0.008
    cull: bool = True
    cull_m: float = 0.008

    def __post_init__(self) -> None:
        for k in ("margin_m", "centre_tol_m", "tau_m"):
            v = getattr(self, k)
            if not (np.isfinite(v) and (v > 0 or (k == "margin_m" and v == 0))):
                raise ValueError(f"GraspGeometryCfg.{k} must be a positive length in metres, got {v}")
        if self.mu is not None and not (np.isfinite(self.mu) and self.mu > 0):
            raise ValueError(f"GraspGeometryCfg.mu must be a friction coefficient > 0 (or None), got {self.mu}")
        if not (np.isfinite(self.tau_cos) and self.tau_cos > 0):
            raise ValueError(f"GraspGeometryCfg.tau_cos must be > 0, got {self.tau_cos}")
        if self.antipodal_form not in ("inner", "legacy"):
            raise ValueError(f"GraspGeometryCfg.antipodal_form must be 'inner' or 'legacy', got {self.antipodal_form!r}")
        for k in ("antipodal_tau_m", "antipodal_tau_cos", "antipodal_shift", "antipodal_shift_out"):
            v = getattr(self, k)
            if not (np.isfinite(v) and (v > 0 or (k == "antipodal_shift_out" and v >= 0))):
                raise ValueError(f"GraspGeometryCfg.{k} must be > 0, got {v}")
        for k in ("flush_band_m", "flush_tau_m", "flush_tol_deg", "opposite_tol_m", "cull_m"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"GraspGeometryCfg.{k} must be > 0, got {v}")
        if not self.flush_tol_deg < 90.0:
            raise ValueError(f"GraspGeometryCfg.flush_tol_deg must be below 90 deg, got {self.flush_tol_deg}")
        if self.n_points < 1 or not self.min_points >= 0:
            raise ValueError("GraspGeometryCfg.n_points must be >= 1 and min_points >= 0")


class GraspGeometry:
    """Smooth grasp tests of one object for a parallel gripper; see the module docstring.

    Args:
        points_O: (M, 3) object points in O, m (the mesh cloud the verification checks).
        gripper: ``GripperDims`` (``jfto_drake.grasp.gripper_dims``): boxes in G at full opening.
        cfg: :class:`GraspGeometryCfg`.
        normals_O: (M, 3) outward unit normals of ``points_O`` (the check's), or None (then no
            antipodal values).
    """

    def __init__(self, points_O: np.ndarray, gripper, cfg: GraspGeometryCfg | None = None, seed: int = 0,
                 normals_O: np.ndarray | None = None) -> None:
        from jfto_drake.grasp.criteria import GraspCriteria

        self.cfg = cfg or GraspGeometryCfg()
        P = np.asarray(points_O, float).reshape(-1, 3)
        if len(P) == 0:
            raise ValueError("GraspGeometry needs at least one object point")
        N = None
        if normals_O is not None and self.cfg.antipodal:
            N = np.asarray(normals_O, float)
            if N.shape != P.shape:
                raise ValueError(f"GraspGeometry normals_O must match points_O {P.shape}, got {N.shape}")
        self.count_scale = 1.0
        if len(P) > self.cfg.n_points:
            idx = np.random.default_rng(seed).choice(len(P), self.cfg.n_points, replace=False)
            self.count_scale = len(P) / self.cfg.n_points
            P = P[idx]
            N = None if N is None else N[idx]
        self.points_O = torch.as_tensor(P, dtype=torch.float64)
        self.normals_O = None if N is None else torch.as_tensor(N, dtype=torch.float64)
        # the clouds with one padding entry (index M): a point 1 km away, a zero normal
        self._points_pad = torch.cat([self.points_O, torch.full((1, 3), 1e3, dtype=torch.float64)])
        self._normals_pad = None if N is None else torch.cat([self.normals_O, torch.zeros((1, 3), dtype=torch.float64)])
        crit = GraspCriteria() if self.cfg.mu is None else GraspCriteria(mu=self.cfg.mu)
        self.cos_cone, self.contact_tol = float(crit.cos_cone), float(crit.contact_tol)
        self.min_contact_points = float(crit.min_contact_points)
        self.names = ("penetration", "centre", "count") + (("antipodal_pos", "antipodal_neg") if N is not None else ())
        self.has_flush = N is not None and self.cfg.flush
        if self.has_flush:
            self.names = self.names + ("flush_pos", "flush_neg", "opposite")
        self.boxes = torch.as_tensor(np.asarray(gripper.obstacle_boxes(), float))        # (F+1, 2, 3)
        self.region = torch.as_tensor(np.asarray(gripper.closing_box(), float))           # (2, 3)

    def points_G(self, X_OG: torch.Tensor, index: torch.Tensor | None = None) -> torch.Tensor:
        """(B, P, 3) object points in G for grasps ``X_OG`` (B, 4, 4); with ``index`` (B, P') the
        points ``index[b]`` for grasp b (index ``M``, one past the cloud, is a point 1 km away)."""
        R, p = X_OG[:, :3, :3], X_OG[:, :3, 3]
        P = self.points_O[None] if index is None else self._points_pad[index]
        return torch.einsum("bji,bnj->bni", R, P - p[:, None])

    def _normals(self, B: int, index: torch.Tensor | None) -> torch.Tensor | None:
        """(B, P, 3) normals in O of the points ``points_G`` gives for the same ``index``."""
        if self.normals_O is None:
            return None
        return self.normals_O[None].expand(B, -1, -1) if index is None else self._normals_pad[index]

    def active_points(self, X_OG: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Indices (B, P') of the points each part of :meth:`values` needs at each grasp ``X_OG``
        (B, 4, 4): (inside a finger or palm box grown by ``margin_m``, within ``cull_m`` of the
        closing region). Rows are padded with index ``M`` (a point 1 km away: weight 0, outside every
        box). The region's indices are None (every point) where some grasp's region holds no point
        (the nearest points outside it then decide the soft extremes, wherever they are).

        Exact for the penetration (a point outside every box adds 0 to it and to its gradient).
        For the region's soft memberships a point ``c`` outside a face weighs at most
        ``exp(-(c / tau)^2)`` against the points inside, while its ``y`` can raise a soft extreme's
        exponent by at most the region's height over ``tau``: at ``c >= cull_m`` (default 8 mm,
        ``tau`` <= 0.5 mm) the left-out points change each value by ``exp(-50)`` relative or less.
        The exception is a band whose region points all lie outside the friction cone (the flush
        rows' softmax then weighs every point by ~``exp(-(2 / tau_cos)^2)``): such a grasp fails the
        antipodal rows by whole points either way."""
        in_box, near, held_all = self._active_masks(X_OG.detach().numpy())
        i_box = self._padded(in_box)
        return i_box, (self._padded(near) if held_all else None)

    def _active_masks(self, X_OG: np.ndarray, Q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
        """(B, M) masks of :meth:`active_points` for grasps ``X_OG`` (B, 4, 4) or (4, 4): inside a
        grown finger or palm box, within ``cull_m`` of the closing region; and whether every grasp's
        region holds a point. ``Q`` (B, 3, M): the points in G when the caller has them."""
        X = np.asarray(X_OG, float).reshape(-1, 4, 4)
        if Q is None:
            D = self.points_O.numpy()[None] - X[:, None, :3, 3]                        # (B, M, 3)
            Q = np.matmul(np.swapaxes(X[:, :3, :3], 1, 2), np.swapaxes(D, 1, 2))       # (B, 3, M) in G
        x, y, z = Q[:, 0], Q[:, 1], Q[:, 2]

        def inside(lo, hi):
            return (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])

        m = self.cfg.margin_m
        in_box = np.zeros(x.shape, bool)
        for lo, hi in self.boxes.numpy():
            in_box |= inside(lo - m, hi + m)
        rlo, rhi = self.region.numpy()
        near = inside(rlo - self.cfg.cull_m, rhi + self.cfg.cull_m)
        held = near & inside(rlo, rhi)
        return in_box, near, bool(held.any(axis=1).all())

    def _padded(self, mask: np.ndarray) -> torch.Tensor:
        """(B, max count) indices of the True entries of each row of ``mask`` (B, M), padded with M."""
        B, M = mask.shape
        k = max(1, int(mask.sum(axis=1).max()))
        out = np.full((B, k), M, np.int64)
        for b in range(B):
            i = np.flatnonzero(mask[b])
            out[b, :len(i)] = i
        return torch.from_numpy(out)

    def values(self, X_OG: torch.Tensor, cull: bool | None = None) -> torch.Tensor:
        """(B, V) ``[penetration m, centre m, count(, antipodal_pos, antipodal_neg)]`` (``names``)
        for ``X_OG`` (B, 4, 4) float64.

        With ``cull`` (default ``cfg.cull``) each value is computed on the points that can change
        it at this ``X_OG`` (:meth:`active_points`): the same values and gradients as the whole
        cloud's to rounding (``tests/test_planning_grasp_geometry_cull.py``), 3-10x cheaper."""
        cfg, tau = self.cfg, self.cfg.tau_m
        i_box, i_reg = self.active_points(X_OG) if (cfg.cull if cull is None else cull) else (None, None)
        lo, hi = self.boxes[:, 0], self.boxes[:, 1]                                   # (K, 3)
        Qb = self.points_G(X_OG, i_box)
        d = torch.minimum(Qb[:, None] - lo[None, :, None], hi[None, :, None] - Qb[:, None]).amin(-1)  # (B, K, P)
        h = torch.relu(d + cfg.margin_m)
        pen = torch.sqrt((h * h).sum(dim=(1, 2)) + 1e-12) - 1e-6
        Q = self.points_G(X_OG, i_reg)                                                # (B, P', 3)
        N = self._normals(len(X_OG), i_reg)                                           # (B, P', 3) or None
        rlo, rhi = self.region[0], self.region[1]
        # log-membership: ~0 inside, -(s / tau)^2 at depth -s outside (quadratic, so points
        # outside the region cannot win the soft extremes through their larger |y|)
        lm = lambda x: -torch.nn.functional.softplus(-x / tau) ** 2  # noqa: E731
        logw = (lm(Q[..., 0] - rlo[0]) + lm(rhi[0] - Q[..., 0]) + lm(Q[..., 2] - rlo[2]) + lm(rhi[2] - Q[..., 2])
                + lm(Q[..., 1] - rlo[1]) + lm(rhi[1] - Q[..., 1]))                   # (B, P)
        w = torch.exp(logw)
        y = Q[..., 1]
        y_max = tau * torch.logsumexp(y / tau + logw, dim=-1)
        y_min = -tau * torch.logsumexp(-y / tau + logw, dim=-1)
        centre = 0.5 * (y_max + y_min)
        count = w.sum(-1) * self.count_scale
        out = [pen, centre, count]
        if N is not None and cfg.antipodal_form == "inner":
            out.extend(self._antipodal_inner(Q, X_OG, N))
        elif N is not None:
            Ny = torch.einsum("bj,bnj->bn", X_OG[:, :3, 1], N)                         # n . y_G, (B, P)
            for sign, ext in ((1.0, y_max), (-1.0, y_min)):
                gap = sign * (ext[:, None] - y)                                         # >= ~0 inside the region
                patch = torch.exp(logw + lm(self.contact_tol - gap))
                good = patch * torch.sigmoid((sign * Ny - self.cos_cone) / cfg.tau_cos)
                n_patch, n_good = patch.sum(-1) * self.count_scale, good.sum(-1) * self.count_scale
                need = 0.5 * torch.logsumexp(torch.stack([torch.full_like(n_patch, self.min_contact_points),
                                                          0.5 * n_patch], -1) / 0.5, dim=-1)
                out.append(n_good - need)
        if self.has_flush:
            out.extend(self._flush(Q, X_OG, N))
        return torch.stack(out, dim=-1)

    def values_and_jacobian(self, X_OG: np.ndarray, cull: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`values` of one grasp ``X_OG`` (4, 4) and their Jacobian (V, 6) in the grasp's body
        twist ``xi = (rho, phi)`` (``X_OG exp(xi)``: ``dp = R drho``, ``dR = R hat(dphi)``, the
        convention of ``terms.Q0Grasp``), in numpy, without autograd.

        Forward mode over the six twist directions: a point moves in G by ``dQ = -drho + hat(Q) dphi``
        and a normal by ``dN_G = hat(N_G) dphi``, and every step of :meth:`values` carries its six
        derivatives (memberships ``-softplus(c - s / t)^2``, soft extremes and softmax means through
        their weights). The same values as :meth:`values` to rounding and the same Jacobian as its
        autograd (``tests/test_planning_grasp_geometry_numpy.py``); in the planner's solves it replaces
        the torch form's batched backward pass (``terms.grasp_tests.GraspTests``)."""
        cfg = self.cfg
        X = np.asarray(X_OG, float).reshape(4, 4)
        R, p = X[:3, :3], X[:3, 3]
        P = self.points_O.numpy()
        Q_all = (P - p) @ R                                                            # (M, 3) in G
        if cfg.cull if cull is None else cull:
            in_box, near, held_all = self._active_masks(X, Q_all.T[None])
            i_box = np.flatnonzero(in_box[0])
            i_reg = np.flatnonzero(near[0]) if held_all else None
        else:
            i_box, i_reg = slice(None), None
        out = [_penetration_fwd(Q_all[i_box], self.boxes.numpy(), cfg.margin_m)]
        Q = Q_all if i_reg is None else Q_all[i_reg]
        box = self.region.numpy()
        tau = cfg.tau_m
        logw, dlogw = _log_membership(Q, box[0], box[1], tau)
        y, dy = Q[:, 1], _from_points(_unit_rows(len(Q), 1), Q)
        y_max = _lse_fwd(y / tau + logw, dy / tau + dlogw)
        y_min = _lse_fwd(-y / tau + logw, -dy / tau + dlogw)
        out.append((0.5 * tau * (y_max[0] - y_min[0]), 0.5 * tau * (y_max[1] - y_min[1])))   # centre
        w = np.exp(logw)
        out.append((self.count_scale * w.sum(), self.count_scale * (w @ dlogw)))          # count
        if self.normals_O is not None:
            N = self.normals_O.numpy() if i_reg is None else self.normals_O.numpy()[i_reg]
            NG = N @ R                                                                 # normals in G
            Ny, dNy = NG[:, 1], _from_normals(_unit_rows(len(NG), 1), NG)
            if cfg.antipodal_form == "inner":
                out.extend(self._antipodal_inner_fwd(Q, box, y, dy, Ny, dNy))
            else:
                out.extend(self._antipodal_legacy_fwd(y, dy, logw, dlogw, tau, (tau * y_max[0], tau * y_max[1]),
                                                      (-tau * y_min[0], -tau * y_min[1]), Ny, dNy))
            if self.has_flush:
                out.extend(self._flush_fwd(Q, box, y, dy, NG, Ny, dNy))
        return np.array([v for v, _ in out], float), np.stack([d for _, d in out]).astype(float)

    def _need_fwd(self, n_patch: float, dn_patch: np.ndarray) -> tuple[float, np.ndarray]:
        """``0.5 logsumexp([min_contact_points, n_patch / 2] / 0.5)`` and its derivative."""
        a = 2.0 * self.min_contact_points
        return 0.5 * float(np.logaddexp(a, n_patch)), 0.5 * _sigmoid(n_patch - a) * dn_patch

    def _antipodal_inner_fwd(self, Q, box, y, dy, Ny, dNy) -> list:
        """``[antipodal_pos, antipodal_neg]`` of the inner form (:meth:`antipodal_counts`), forward mode."""
        cfg = self.cfg
        ta, k, tc, ko = cfg.antipodal_tau_m, cfg.antipodal_shift, cfg.antipodal_tau_cos, cfg.antipodal_shift_out
        lw_in, dlw_in = _log_membership(Q, box[0], box[1], ta, k)
        lw, dlw = _log_membership(Q, box[0], box[1], ta)
        lw_out, dlw_out = (lw, dlw) if ko == 0 else _log_membership(Q, box[0], box[1], ta, -ko)
        res = []
        for sign in (1.0, -1.0):
            L, dL = _lse_fwd(sign * y / ta + lw, sign * dy / ta + dlw)
            ext, dext = sign * ta * L, sign * ta * dL
            slack, dslack = self.contact_tol - sign * (ext - y), -sign * (dext[None] - dy)
            a1, da1 = _membership(slack, dslack, ta, k)
            a2, da2 = _membership(sign * Ny - self.cos_cone, sign * dNy, tc, k)
            good = np.exp(lw_in + a1 + a2)
            dgood = good @ (dlw_in + da1 + da2)
            b1, db1 = _membership(slack, dslack, ta, -ko)
            patch = np.exp(lw_out + b1)
            dpatch = patch @ (dlw_out + db1)
            n_good, n_patch = self.count_scale * good.sum(), self.count_scale * patch.sum()
            need, dneed = self._need_fwd(n_patch, self.count_scale * dpatch)
            res.append((n_good - need, self.count_scale * dgood - dneed))
        return res

    def _antipodal_legacy_fwd(self, y, dy, logw, dlogw, tau, y_max, y_min, Ny, dNy) -> list:
        """``[antipodal_pos, antipodal_neg]`` of the legacy form, forward mode (``y_max``, ``y_min``:
        (value, derivative) in m)."""
        res = []
        for sign, (ext, dext) in ((1.0, y_max), (-1.0, y_min)):
            gap, dgap = sign * (ext - y), sign * (dext[None] - dy)
            b, db = _membership(self.contact_tol - gap, -dgap, tau)
            patch = np.exp(logw + b)
            dpatch = patch[:, None] * (dlogw + db)
            u = (sign * Ny - self.cos_cone) / self.cfg.tau_cos
            sg = _sigmoid(u)
            good = patch * sg
            dgood = sg[:, None] * dpatch + (patch * sg * (1.0 - sg) * sign / self.cfg.tau_cos)[:, None] * dNy
            n_patch = self.count_scale * patch.sum()
            need, dneed = self._need_fwd(n_patch, self.count_scale * dpatch.sum(0))
            res.append((self.count_scale * good.sum() - need, self.count_scale * dgood.sum(0) - dneed))
        return res

    def _flush_fwd(self, Q, box, y, dy, NG, Ny, dNy) -> list:
        """``[flush_pos, flush_neg, opposite]`` (:meth:`_flush`, :meth:`flush_bands`), forward mode."""
        cfg = self.cfg
        t = cfg.flush_tau_m
        lw, dlw = _log_membership(Q, box[0], box[1], t)
        bands = []
        for sign in (1.0, -1.0):
            L, dL = _lse_fwd(sign * y / t + lw, sign * dy / t + dlw)
            gap, dgap = sign * (sign * t * L - y), sign * (sign * t * dL[None] - dy)
            b1, db1 = _membership(cfg.flush_band_m - gap, -dgap, t)
            b2, db2 = _membership(sign * Ny - self.cos_cone, sign * dNy, cfg.tau_cos)
            logb, dlogb = lw + b1 + b2, dlw + db1 + db2
            e = np.exp(logb - logb.max())
            wts = e / e.sum()
            m, dm = _softmax_mean(wts, dlogb, NG, _rotation_derivative(wts, NG, normals=True))
            c, dc = _softmax_mean(wts, dlogb, Q[:, [0, 2]], _rotation_derivative(wts, Q, normals=False)[[0, 2]])
            bands.append((sign * m, sign * dm, c, dc))
        res = []
        for m, dm, _, _ in bands:
            num, den = m[0] ** 2 + m[2] ** 2, float(m @ m) + 1e-12
            dnum, dden = 2.0 * (m[0] * dm[0] + m[2] * dm[2]), 2.0 * (m @ dm)
            res.append((num / den, (dnum * den - num * dden) / den ** 2))
        d, dd = bands[0][2] - bands[1][2], bands[0][3] - bands[1][3]
        r = np.sqrt(float(d @ d) + 1e-8)
        res.append((r - 1e-4, (d @ dd) / r))
        return res

    def flush_bands(self, Q: torch.Tensor, X_OG: torch.Tensor,
                    N: torch.Tensor | None = None) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``[(m, c), ...]`` for +y then -y: the band's weighted mean outward normal times the side's
        sign, ``m`` (B, 3) in G (unnormalised), and its weighted centroid ``c`` (B, 2) (x_G, z_G) m.
        Weights: a softmax over the points of region membership x band membership (within
        ``flush_band_m`` of the soft extreme) x friction-cone membership, all at temperature
        ``flush_tau_m`` (``tau_cos`` for the cone). Q (B, P, 3) points in G, m; N (B, P, 3) their
        normals in O (default: every point's, ``normals_O``)."""
        cfg = self.cfg
        t = cfg.flush_tau_m
        lm = lambda x, tt: -torch.nn.functional.softplus(-x / tt) ** 2  # noqa: E731
        rlo, rhi = self.region[0], self.region[1]
        logw = lm(torch.stack([Q - rlo, rhi - Q], -1).flatten(-2), t).sum(-1)          # (B, P) region
        N = self._normals(len(X_OG), None) if N is None else N
        NG = torch.einsum("bji,bnj->bni", X_OG[:, :3, :3], N)                           # normals in G
        y = Q[..., 1]
        res = []
        for sign in (1.0, -1.0):
            ext = sign * t * torch.logsumexp(sign * y / t + logw, dim=-1)              # soft extreme, m
            gap = sign * (ext[:, None] - y)                                              # >= ~0: below it
            logb = logw + lm(cfg.flush_band_m - gap, t) + lm(sign * NG[..., 1] - self.cos_cone, cfg.tau_cos)
            w = torch.softmax(logb, dim=-1)                                              # (B, P)
            m = sign * torch.einsum("bp,bpj->bj", w, NG)
            c = torch.einsum("bp,bpj->bj", w, Q[..., [0, 2]])
            res.append((m, c))
        return res

    def _flush(self, Q: torch.Tensor, X_OG: torch.Tensor, N: torch.Tensor) -> list[torch.Tensor]:
        """``[flush_pos, flush_neg, opposite]`` (B,) each: sin^2 of each band's normal tilt and the
        distance (m) between the bands' centroids in the pad plane (see the module docstring)."""
        (m_p, c_p), (m_n, c_n) = self.flush_bands(Q, X_OG, N)
        tilt = [(m[:, 0] ** 2 + m[:, 2] ** 2) / ((m * m).sum(-1) + 1e-12) for m in (m_p, m_n)]
        d = c_p - c_n
        opposite = torch.sqrt((d * d).sum(-1) + 1e-8) - 1e-4
        return tilt + [opposite]

    def _antipodal_inner(self, Q: torch.Tensor, X_OG: torch.Tensor, N: torch.Tensor) -> list[torch.Tensor]:
        """``[antipodal_pos, antipodal_neg]`` (B,) of the inner form from :meth:`antipodal_counts`."""
        res = []
        for n_good, n_patch in self.antipodal_counts(Q, X_OG, N):
            need = 0.5 * torch.logsumexp(torch.stack([torch.full_like(n_patch, self.min_contact_points),
                                                      0.5 * n_patch], -1) / 0.5, dim=-1)
            res.append(n_good - need)
        return res

    def antipodal_counts(self, Q: torch.Tensor, X_OG: torch.Tensor,
                         N: torch.Tensor | None = None) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``[(n_good_in, n_patch), ...]`` for +y then -y, (B,) each, soft points, of the inner form:
        ``n_good_in - smax(min_contact_points, n_patch_out / 2)`` where ``n_good_in`` counts with
        memberships shifted ``antipodal_shift`` temperatures *inside* every hard boundary (region
        faces, contact tolerance, friction cone: weight ``exp(-shift^2)`` = 1e-4 on the boundary, so
        ``n_good_in`` <= the check's good count up to tails) and ``n_patch_out`` with memberships
        shifted as far *outside* (weight 0.998 on the boundary: >= the check's patch count). Then
        ``>= 0`` implies the check's test up to the extremes' error, and an optimizer sitting on the
        bound sits inside the check's set, not on its edge. Q (B, P, 3) points in G, m."""
        cfg = self.cfg
        ta, k, tc = cfg.antipodal_tau_m, cfg.antipodal_shift, cfg.antipodal_tau_cos
        sp = torch.nn.functional.softplus
        l_in = lambda x, t: -sp(k - x / t) ** 2    # noqa: E731  inner: 1e-4 at x = 0, ~1 at x >= (k + 3) t
        ko = cfg.antipodal_shift_out
        l_out = lambda x, t: -sp(-ko - x / t) ** 2  # noqa: E731  outer: 0.998 at x = 0 (shift 3)
        lm = lambda x, t: -sp(-x / t) ** 2         # noqa: E731  unshifted (for the extremes)
        rlo, rhi = self.region[0], self.region[1]
        s = torch.stack([Q - rlo, rhi - Q], -1).flatten(-2)                            # (B, P, 6) face depths
        logw_in, logw_out, logw = l_in(s, ta).sum(-1), l_out(s, ta).sum(-1), lm(s, ta).sum(-1)
        y = Q[..., 1]
        N = self._normals(len(X_OG), None) if N is None else N
        Ny = torch.einsum("bj,bnj->bn", X_OG[:, :3, 1], N)                             # n . y_G, (B, P)
        res = []
        for sign in (1.0, -1.0):
            ext = sign * ta * torch.logsumexp(sign * y / ta + logw, dim=-1)            # soft extreme, m
            slack = self.contact_tol - sign * (ext[:, None] - y)                        # >= 0: in the patch
            good = torch.exp(logw_in + l_in(slack, ta) + l_in(sign * Ny - self.cos_cone, tc))
            patch = torch.exp(logw_out + l_out(slack, ta))
            res.append((good.sum(-1) * self.count_scale, patch.sum(-1) * self.count_scale))
        return res

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds (V,) of :meth:`values` for a valid grasp."""
        c = self.cfg
        lo, hi = [-np.inf, -c.centre_tol_m, c.min_points], [0.0, c.centre_tol_m, np.inf]
        if self.normals_O is not None:
            lo, hi = lo + [c.antipodal_margin] * 2, hi + [np.inf] * 2
        if self.has_flush:
            s2 = float(np.sin(np.deg2rad(c.flush_tol_deg)) ** 2)
            lo, hi = lo + [-np.inf] * 3, hi + [s2, s2, c.opposite_tol_m]
        return np.array(lo), np.array(hi)

    def within(self, X_OG: np.ndarray) -> np.ndarray:
        """(K, V) bool: each value of grasps ``X_OG`` (K, 4, 4) within its bounds (no gradient)."""
        X = torch.as_tensor(np.asarray(X_OG, float).reshape(-1, 4, 4))
        out = []
        with torch.no_grad():
            for i in range(0, len(X), 64):
                out.append(self.values(X[i:i + 64]).numpy())
        v = np.concatenate(out) if out else np.zeros((0, len(self.names)))
        lo, hi = self.bounds()
        return (v >= lo - 1e-12) & (v <= hi + 1e-12)

    def satisfied(self, X_OG: np.ndarray) -> np.ndarray:
        """(K,) bool: grasps ``X_OG`` (K, 4, 4) within the bounds (no gradient)."""
        return np.all(self.within(X_OG), axis=1)

    def rank(self, X_OG: np.ndarray) -> np.ndarray:
        """(K,) float: 0 for grasps within every bound, 1 within all but the flushness rows, 2 else."""
        w = self.within(X_OG)
        base = np.all(w[:, :-3] if self.has_flush else w, axis=1)
        return np.where(np.all(w, axis=1), 0.0, np.where(base, 1.0, 2.0))

    def penalty(self, X_OG: torch.Tensor) -> torch.Tensor:
        """(B,) squared violation of the bounds (m^2; count in units of 1 mm per point, flush tilt
        1 mm per degree of its sine), for Adam."""
        v = self.values(X_OG)
        lo, hi = self.bounds()
        out = torch.relu(v[:, 0] - hi[0]) ** 2 + torch.relu(v[:, 1].abs() - hi[1]) ** 2
        out = out + (1e-3 * torch.relu(lo[2] - v[:, 2])) ** 2
        n_anti = 2 if self.normals_O is not None else 0
        for j in range(3, 3 + n_anti):  # antipodal, in units of 1 mm per point like the count
            out = out + (1e-3 * torch.relu(lo[j] - v[:, j])) ** 2
        if self.has_flush:  # tilt in units of 1 mm per degree (of its sine), opposite in m
            j = 3 + n_anti
            for k in (j, j + 1):
                s_tol = float(np.sqrt(hi[k]))
                out = out + (np.rad2deg(1.0) * 1e-3 * torch.relu(torch.sqrt(v[:, k] + 1e-12) - s_tol)) ** 2
            out = out + torch.relu(v[:, j + 2] - hi[j + 2]) ** 2
        return out

    def seat_search(self, X_OG: np.ndarray, max_deg: float = 15.0, step_deg: float = 2.5,
                    chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
        """For each grasp ``X_OG`` (K, 4, 4) the nearest grasp within the bounds among turns of the
        closing axis (about x_G and z_G, a grid of ``step_deg`` up to ``max_deg``), each re-centred
        along its y_G by its ``centre`` value. Returns the grasps (K, 4, 4) (the input where it is
        within the bounds already or none of the turns is) and whether each is within them (K,) bool."""
        X_OG = np.asarray(X_OG, float).reshape(-1, 4, 4)
        a = np.deg2rad(np.arange(-max_deg, max_deg + 1e-9, step_deg))
        ax, az = [g.ravel() for g in np.meshgrid(a, a, indexing="ij")]
        order = np.argsort(np.hypot(ax, az), kind="stable")                      # nearest turns first
        ax, az = ax[order], az[order]
        D = np.zeros((len(ax), 4, 4))
        D[:, 3, 3] = 1.0
        D[:, :3, :3] = rot_xz(ax, az)                                          # Rz(az) Rx(ax)
        lo, hi = self.bounds()
        out, ok = X_OG.copy(), self.satisfied(X_OG)                              # within: unchanged
        for k, X in enumerate(X_OG):
            if ok[k]:
                continue
            for i in range(0, len(D), chunk):                                       # nearest turns first
                Xs = X[None] @ D[i:i + chunk]
                with torch.no_grad():
                    c = self.values(torch.as_tensor(Xs))[:, 1].numpy()
                    Xs[:, :3, 3] += c[:, None] * Xs[:, :3, 1]                      # centre the pads
                    v = self.values(torch.as_tensor(Xs)).numpy()
                good = np.flatnonzero(np.all((v >= lo - 1e-12) & (v <= hi + 1e-12), axis=1))
                if len(good):
                    out[k], ok[k] = Xs[good[0]], True
                    break
        return out, ok


# -- forward mode in the grasp's body twist (numpy; GraspGeometry.values_and_jacobian) ----------
def _sigmoid(x):
    return np.exp(-np.logaddexp(0.0, -x))


def _unit_rows(n: int, axis: int) -> np.ndarray:
    """(n, 3) rows of the unit vector ``e_axis``."""
    out = np.zeros((n, 3))
    out[:, axis] = 1.0
    return out


def _from_points(coef: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """(n, 6) derivative in xi of per-point scalars with gradient ``coef`` (n, 3) in the points ``Q``
    (n, 3) in G (``dQ = -drho + Q x dphi``): ``[-coef, coef x Q]``."""
    return np.concatenate([-coef, np.cross(coef, Q)], axis=1)


def _from_normals(coef: np.ndarray, NG: np.ndarray) -> np.ndarray:
    """(n, 6) derivative in xi of per-point scalars with gradient ``coef`` (n, 3) in the normals ``NG``
    in G (``dN = N x dphi``): ``[0, coef x N]``."""
    return np.concatenate([np.zeros_like(coef), np.cross(coef, NG)], axis=1)


def _membership_coef(x, t: float, c: float = 0.0):
    """``-softplus(c - x / t)^2`` (the log-memberships of :meth:`GraspGeometry.values`) and its
    derivative in x: with ``e = exp(u)``, ``softplus(u) = log1p(e)`` and ``sigmoid(u) = e / (1 + e)``;
    beyond u = 20 softplus is u and its slope 1, as torch's (whose threshold is 20), so a grasp far
    from every point, where all memberships are tiny, keeps torch's ratios between them."""
    u = c - x / t
    far = u > 20.0
    e = np.exp(np.minimum(u, 20.0))
    sp = np.where(far, u, np.log1p(e))
    return -sp * sp, (2.0 / t) * sp * np.where(far, 1.0, e / (1.0 + e))


def _membership(x, dx, t: float, c: float = 0.0):
    """:func:`_membership_coef` with the derivative carried from ``dx`` (x.shape + (6,))."""
    v, k = _membership_coef(x, t, c)
    return v, k[..., None] * dx


def _log_membership(Q, lo, hi, t: float, c: float = 0.0):
    """Sum over the six faces of the box [lo, hi] of :func:`_membership` of the points' depths inside
    them: (n,) and the derivative (n, 6)."""
    v_lo, k_lo = _membership_coef(Q - lo, t, c)
    v_hi, k_hi = _membership_coef(hi - Q, t, c)
    return v_lo.sum(1) + v_hi.sum(1), _from_points(k_lo - k_hi, Q)


def _lse_fwd(z, dz):
    """``logsumexp(z)`` of z (n,) and its derivative ``softmax(z) @ dz`` (6,)."""
    zmax = z.max()
    e = np.exp(z - zmax)
    tot = e.sum()
    return float(zmax + np.log(tot)), (e / tot) @ dz


def _softmax_mean(wts, dlogits, V, wdV):
    """``S = sum_p wts_p V_p`` (wts a softmax of logits) and ``dS = sum wts dV + sum wts (V - S) dlogits``
    (``wdV`` = ``sum_p wts_p dV_p``, (k, 6))."""
    S = wts @ V
    return S, wdV + ((V - S) * wts[:, None]).T @ dlogits


def _rotation_derivative(wts, V, normals: bool) -> np.ndarray:
    """(3, 6) ``sum_p wts_p dV_p`` for points (``dV = -drho + V x dphi``) or normals (``dV = V x dphi``)
    ``V`` (n, 3) in G: ``[-sum wts I, hat(sum wts V)]`` (or without the first block)."""
    m = wts @ V
    out = np.zeros((3, 6))
    if not normals:
        out[:, :3] = -float(wts.sum()) * np.eye(3)
    out[:, 3:] = np.array([[0.0, -m[2], m[1]], [m[2], 0.0, -m[0]], [-m[1], m[0], 0.0]])
    return out


def _penetration_fwd(Qb: np.ndarray, boxes: np.ndarray, margin: float):
    """The penetration (m) of points ``Qb`` (n, 3) in G into ``boxes`` (K, 2, 3) and its derivative (6,)."""
    if len(Qb) == 0:
        return 0.0, np.zeros(6)
    lo, hi = boxes[:, 0], boxes[:, 1]
    cand = np.concatenate([Qb[:, None] - lo[None], hi[None] - Qb[:, None]], axis=-1)   # (n, K, 6)
    j = cand.argmin(-1)
    d = np.take_along_axis(cand, j[..., None], -1)[..., 0]
    h = np.maximum(d + margin, 0.0)
    root = np.sqrt(float((h * h).sum()) + 1e-12)
    coef = np.zeros(Qb.shape)                                                             # d pen^2 / 2 / dQ
    sgn = np.where(j < 3, 1.0, -1.0) * h                                                   # (n, K)
    np.add.at(coef, (np.repeat(np.arange(len(Qb)), j.shape[1]), (j % 3).ravel()), sgn.ravel())
    return root - 1e-6, _from_points(coef, Qb).sum(0) / root
