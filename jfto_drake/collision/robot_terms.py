"""What must clear the scene: the Piper's spheres and the carried object's points.

For joint trajectories q (B, T+1, 6) the points checked against the scene field are

* every sphere of the sphere set (``PiperTorchFK.sphere_centers_W``, fingers at the
  gripper opening), except those on links welded to the world (``base_link`` stands
  on the table; its footprint is cut out of the cameras' cloud);
* the carried object's points, moving with the gripper through the fixed grasp:
  ``p_W = X_WG(q_t) inv(X_OG) p_O`` (radius 0).

Expected contacts, handled explicitly by a per-point offset ``o <= 0`` of the hinge
(``collision_score_torch(..., offsets=o)``: the point costs nothing while
``d - r >= l + o``; the windows are those of :mod:`jfto_drake.collision.windows`, shared
with the verification):

* **object on its support at lift-off** (and at set-down, if configured): during the
  first ``liftoff_waypoints(liftoff_phase, T+1) = ceil(liftoff_phase * (T+1))``
  waypoints every object point gets ``o = min(d_0 - l, 0)`` with ``d_0`` its own distance
  at t = 0 (per trajectory, not differentiated): resting exactly as demonstrated costs
  zero, lifting costs zero, and going deeper than (or, within the margin, closer than)
  at t = 0 costs ``(d_0 - d) / l`` per point and waypoint, so the optimizer can no longer
  push the object into its support;
* **contact phases** (the drill in the foam): at waypoints whose phase t / T lies in a
  contact interval, object points within 3 cm of their demonstrated position get
  ``o = -(D + 2 mm) - l``, D the deepest penetration of the demonstrated object into this
  field over the interval: demonstrated contact costs nothing, deeper costs;
* **fingers on the object**: the scene field is built from the static background
  cloud, which does not contain the object, so finger spheres never see the object
  here; the verification filters finger/palm-object pairs explicitly.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from jfto_drake.collision.score import DEFAULT_MARGIN_M, check_margin, collision_score_torch
from jfto_drake.collision.solid import SceneCloudError
from jfto_drake.collision.windows import LIFTOFF_FRACTION, CollisionWindows, liftoff_waypoints  # noqa: F401
from jfto_drake.geometry import cross3

if TYPE_CHECKING:  # pragma: no cover
    import torch

    from jfto_drake.collision.fields import DistanceField


@dataclass
class CollisionCfg:
    """Settings of the scene-collision terms (one place for the defaults).

    Attributes:
        margin: the paper's l, m.
        exclude_links: links never checked against the scene (welded to the world).
        n_object_points: carried-object points used (farthest-point subsample).
        liftoff_fraction: lift-off window as a fraction of the waypoints from t = 0, used
            when no :class:`CollisionWindows` is given (otherwise its ``liftoff_phase``).
        setdown_fraction: the same at the end of the trajectory (reference: the last
            waypoint), 0 to disable.
        support_band: unused since the lift-off window uses per-point offsets instead of
            a mask (kept so that existing configurations still construct).
    """

    margin: float = DEFAULT_MARGIN_M
    exclude_links: tuple[str, ...] = ("base_link",)
    n_object_points: int = 128
    liftoff_fraction: float = LIFTOFF_FRACTION
    setdown_fraction: float = 0.0
    support_band: float = 0.02


def farthest_point_subsample(points: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """(N, 3) -> (min(n, N), 3) farthest-point subsample (deterministic for a seed)."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) <= n:
        return p.copy()
    rng = np.random.default_rng(seed)
    idx = [int(rng.integers(len(p)))]
    d = np.linalg.norm(p - p[idx[0]], axis=1)
    for _ in range(n - 1):
        i = int(np.argmax(d))
        idx.append(i)
        d = np.minimum(d, np.linalg.norm(p - p[i], axis=1))
    return p[np.array(idx)]


class RobotSceneCollision:
    """S_C and sphere clearances of Piper trajectories against one scene field.

    Args:
        piper: a :class:`jfto_drake.robot.Piper` (sphere set, grasp frame G).
        field: the scene distance field (e.g. ``GridDistanceField``).
        object_points_O: (N, 3) carried object's cloud in O, m, or None (no object).
        opening: gripper opening while carrying, m.
        config: :class:`CollisionCfg`.
        fk: a ``PiperTorchFK`` of ``piper`` (made if None; float64).
        windows: the task's lift-off window and contact phases
            (:func:`jfto_drake.collision.windows.task_windows`); None: the fixed
            ``config.liftoff_fraction`` and no contact phases. Give the verifier the same.

    One torch FK pass (``fk.link_poses``) per evaluation gives both the spheres and G.

    Attributes:
        contact_depths_m: per contact phase of ``windows``, the deepest penetration D (m,
            >= 0) of the demonstrated object into ``field`` over the interval.
    """

    def __init__(self, piper, field: "DistanceField", object_points_O: np.ndarray | None = None,
                 opening: float = 0.0, config: CollisionCfg | None = None, fk=None,  # noqa: ANN001
                 windows: CollisionWindows | None = None) -> None:
        import torch

        if fk is None:
            from jfto_drake.robot import PiperTorchFK

            fk = PiperTorchFK(piper)
        self.fk, self.field, self.opening = fk, field, float(opening)
        self.cfg = config or CollisionCfg()
        check_margin(self.cfg.margin)
        spheres = piper.sphere_set
        names = list(fk.link_names)
        unknown = sorted(set(spheres.link_names) - set(names))
        if unknown:
            raise SceneCloudError(f"sphere links {unknown} are not links of the FK ({names})")
        keep = np.array([n not in self.cfg.exclude_links for n in spheres.link_names])
        self.sphere_links = tuple(n for n, k in zip(spheres.link_names, keep) if k)
        t = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float64), dtype=fk.dtype, device=fk.device)  # noqa: E731
        # centres padded per link (L, k_max, 3), so one batched matmul places them all
        c_L = spheres.centers_L[keep]
        link_of = np.array([names.index(n) for n in self.sphere_links], dtype=np.int64)
        k_max = max(1, int(np.bincount(link_of, minlength=len(names)).max()))
        pad = np.zeros((len(names), k_max, 3))
        flat_index = np.empty(len(link_of), dtype=np.int64)
        fill = np.zeros(len(names), dtype=np.int64)
        for s_i, L in enumerate(link_of):
            pad[L, fill[L]] = c_L[s_i]
            flat_index[s_i] = L * k_max + fill[L]
            fill[L] += 1
        self._c_pad = t(pad).transpose(1, 2).contiguous()  # (L, 3, k_max)
        self._sphere_flat_index = torch.as_tensor(flat_index, device=fk.device)
        self.sphere_radii = t(spheres.radii[keep])
        #: the kept spheres' links (indices into ``fk.link_names``) and centres in their link (m), numpy
        self.sphere_link_index = link_of
        self.sphere_centers_L = np.asarray(c_L, dtype=np.float64)
        frame_G = piper.plant.GetFrameByName("G", piper.model_instance)
        self._G_link_index = names.index(frame_G.body().name())
        X_LG = frame_G.GetFixedPoseInBodyFrame().GetAsMatrix4()
        self._R_LG, self._p_LG = t(X_LG[:3, :3]), t(X_LG[:3, 3])
        if object_points_O is None:
            self.object_points_O = None
            n_obj = 0
        else:
            po = np.asarray(object_points_O, dtype=np.float64)
            if po.ndim != 2 or po.shape[1] != 3 or len(po) == 0:
                raise SceneCloudError(f"object_points_O must be (N, 3) with N >= 1, got {po.shape}")
            po = farthest_point_subsample(po, self.cfg.n_object_points)
            self.object_points_O = t(po)
            n_obj = len(po)
        self.n_spheres = len(self.sphere_links)
        self.radii = torch.cat([self.sphere_radii, torch.zeros(n_obj, dtype=fk.dtype, device=fk.device)])
        self.windows = windows
        self.liftoff_fraction = float(windows.liftoff_phase if windows is not None else self.cfg.liftoff_fraction)
        liftoff_waypoints(self.liftoff_fraction, 1)  # validates the fraction
        self.contact_depths_m: list[float] = []
        self._contact_points = []  # per contact phase: (n_demos, K, N, 3) demonstrated object points in W
        if windows is not None and windows.contacts and self.object_points_O is not None:
            po = self.object_points_O.cpu().numpy()
            for c in windows.contacts:
                P = c.demo_points(po)
                self._contact_points.append(P)
                self.contact_depths_m.append(max(0.0, -float(field.distance(P.reshape(-1, 3)).min())))

    # ------------------------------------------------------------------ points
    def points_W(self, q: "torch.Tensor", X_OG: "torch.Tensor | None" = None):  # noqa: ANN201
        """Points to clear the scene.

        Args:
            q: (B, T+1, 6) joint angles, rad.
            X_OG: (4, 4) or (B, 4, 4) grasp (pose of G in O); required with an object.

        Returns:
            points (B, T+1, P, 3) in W (m), radii (P,) (m), active (B, T+1, P) bool (all
            True: expected contacts are handled by :meth:`points_and_offsets_W`'s offsets).
        """
        pts, radii, active, _ = self._points(q, X_OG, offsets=False)
        return pts, radii, active

    def points_and_offsets_W(self, q: "torch.Tensor", X_OG: "torch.Tensor | None" = None):  # noqa: ANN201
        """:meth:`points_W` plus the hinge offsets (B, T+1, P) (m, <= 0, no gradient) of the
        expected contacts (module docstring); 0 wherever the paper's S_C applies unchanged."""
        return self._points(q, X_OG, offsets=True)

    def _points(self, q: "torch.Tensor", X_OG: "torch.Tensor | None", offsets: bool):  # noqa: ANN202
        import torch

        if q.ndim != 3 or q.shape[-1] != 6:
            raise SceneCloudError(f"q must be (B, T+1, 6) joint angles, got {tuple(q.shape)}")
        B, T1 = q.shape[:2]
        qf = q.reshape(B * T1, 6)
        X_WL = self.fk.link_poses(qf, self.opening)  # (B T1, L, 4, 4)
        BT, L = X_WL.shape[:2]
        c_W = (X_WL[..., :3, :3] @ self._c_pad + X_WL[..., :3, 3:4]).transpose(-1, -2)  # (BT, L, k_max, 3)
        spheres = c_W.reshape(BT, -1, 3)[:, self._sphere_flat_index].reshape(B, T1, -1, 3)
        active = torch.ones(B, T1, self.radii.numel(), dtype=torch.bool, device=q.device)
        off = None
        if self.object_points_O is None:
            if offsets:
                off = torch.zeros(B, T1, self.radii.numel(), dtype=spheres.dtype, device=q.device)
            return spheres, self.radii, active, off
        if X_OG is None:
            raise SceneCloudError("X_OG (the grasp, pose of G in O) is needed to place the carried object")
        X_OG = torch.as_tensor(X_OG, dtype=q.dtype, device=q.device)
        X_OG = X_OG.expand(B, 4, 4) if X_OG.ndim == 2 else X_OG
        if X_OG.shape != (B, 4, 4):
            raise SceneCloudError(f"X_OG must be (4, 4) or (B, 4, 4) with B={B}, got {tuple(X_OG.shape)}")
        X_WGL = X_WL[:, self._G_link_index].reshape(B, T1, 4, 4)  # the link G is fixed to
        R_WG = X_WGL[..., :3, :3] @ self._R_LG
        p_WG = X_WGL[..., :3, 3] + (X_WGL[..., :3, :3] @ self._p_LG[:, None])[..., 0]
        R_OG, p_OG = X_OG[:, :3, :3], X_OG[:, :3, 3]
        # p_G = R_OG^T (p_O - p_OG);  p_W = R_WG p_G + p_WG
        p_G = torch.einsum("bji,bnj->bni", R_OG, self.object_points_O[None] - p_OG[:, None])
        obj = torch.einsum("btij,bnj->btni", R_WG, p_G) + p_WG[..., None, :]
        pts = torch.cat([spheres, obj], dim=2)
        if offsets:
            off = self._offsets(obj.detach(), pts.dtype)
        return pts, self.radii, active, off

    def _offsets(self, obj: "torch.Tensor", dtype, d_obj: "np.ndarray | None" = None) -> "torch.Tensor":  # noqa: ANN001
        """(B, T+1, P) hinge offsets from the object points obj (B, T+1, N, 3) in W: :meth:`_offsets_np`
        of each trajectory (constants: no gradient), computed in float64 and returned as ``dtype`` on
        obj's device. ``d_obj`` (B, T+1, N): the field's distances at those points when the caller has
        them, so that only the first and last waypoints' are read instead of computed again."""
        import torch

        B, T1, N = obj.shape[:3]
        with torch.no_grad():
            p = obj.detach().cpu().numpy()
            if d_obj is None:
                d_obj = np.zeros((B, T1, N))
                for t in {0, T1 - 1}:
                    d_obj[:, t] = self.field.distance_torch(obj[:, t].detach()).cpu().numpy()
            off = np.stack([self._offsets_np(p[b], d_obj[b]) for b in range(B)])
        return torch.as_tensor(off, dtype=dtype, device=obj.device)

    def _offsets_np(self, obj: np.ndarray, d_obj: np.ndarray) -> np.ndarray:
        """(T+1, P) hinge offsets of one trajectory, from its object points ``obj`` (T+1, N, 3) in W and
        the field's distances there ``d_obj`` (T+1, N; only the first and last waypoints' are read):
        the lift-off and set-down windows' ``min(d_ref - l, 0)``, and in a contact phase the floor
        ``-(D + tolerance) - l`` at the points near a demonstration. In numpy: the numpy cost calls it
        once per evaluation (``tests/test_collision_contacts.py`` checks it against the torch route)."""
        T1, N = obj.shape[:2]
        ns, l = self.n_spheres, self.cfg.margin
        off = np.zeros((T1, ns + N))
        for frac, t_ref, first in ((self.liftoff_fraction, 0, True), (self.cfg.setdown_fraction, T1 - 1, False)):
            n = liftoff_waypoints(frac, T1)
            if n == 0:
                continue
            o = np.minimum(d_obj[t_ref] - l, 0.0)  # (N,)
            ts = slice(0, n) if first else slice(T1 - n, T1)
            off[ts, ns:] = np.minimum(off[ts, ns:], o[None])
        for c, tt, p_demo, floor in self._contact_refs(T1):
            near = c.within(p_demo[None], obj[None, tt])[0]                 # (nt, N)
            cur = off[tt, ns:]
            off[tt, ns:] = np.where(near, np.minimum(cur, floor), cur)
        return off

    def _contact_refs(self, T1: int) -> list:
        """Per contact phase with waypoints in it, for a plan of ``T1`` waypoints on the phase grid
        ``linspace(0, 1, T1)``: (the contact phase, its waypoints tt, the demonstrations' object points there
        (nt, n_demos, N, 3), the offset floor ``-(D + tolerance) - l``); fixed by T1, so kept."""
        cache = self.__dict__.setdefault("_contact_refs_cache", {})
        refs = cache.get(T1)
        if refs is None:
            refs = []
            if self.windows is not None and self.contact_depths_m:
                phase = np.linspace(0.0, 1.0, T1) if T1 > 1 else np.zeros(1)
                for c, D, P in zip(self.windows.contacts, self.contact_depths_m, self._contact_points):
                    tt = np.flatnonzero(c.contains(phase))
                    if len(tt):
                        refs.append((c, tt, np.moveaxis(P[:, c.sample_index(phase[tt])], 0, 1),
                                     -(D + c.tolerance_m) - self.cfg.margin))
            cache[T1] = refs
        return refs

    # ------------------------------------------------------------------ scores
    def score_torch(self, q: "torch.Tensor", X_OG: "torch.Tensor | None" = None) -> "torch.Tensor":
        """(B,) S_C of trajectories q (B, T+1, 6), differentiable w.r.t. q (and X_OG), with the
        expected contacts' offsets (the paper's S_C wherever the offsets are 0)."""
        pts, radii, active, off = self.points_and_offsets_W(q, X_OG)
        return collision_score_torch(self.field, pts, radii, self.cfg.margin, active, offsets=off)

    def score_and_gradients(self, q: np.ndarray, X_OG: np.ndarray | None = None, kinematics=None):  # noqa: ANN001, ANN201
        """:meth:`score_torch` of one trajectory in numpy, with its gradients (no autograd).

        Args:
            q: (T+1, 6) joint angles, rad.
            X_OG: (4, 4) grasp, required with an object.
            kinematics: ``fk.link_poses_and_joint_axes(q, self.opening)`` as numpy arrays
                (link poses (T+1, L, 4, 4), joint axes and origins (T+1, 6, 3)) when the caller
                has them already; None computes them.

        Returns:
            S_C (float), dS_C/dq (T+1, 6) with the grasp held, and dS_C/dxi (6,) for the
            grasp's body twist ``X_OG exp(xi)``, xi = (rho, phi) in G (zeros without an object).

        A sphere centre or object point ``c`` at waypoint t moves with ``dc/dq_tj = w_tj x (c -
        p_tj)`` for the arm joints j that move its link; an object point ``p_W = R_WG p_G + p_WG``
        with ``p_G = R_OG^T (p_O - p_OG)`` moves with ``dp_G = -rho + p_G x phi``. The hinges'
        offsets are constants, as in the torch route (:meth:`_offsets`, from the same points).
        """
        import torch

        q = np.asarray(q, np.float64)
        if q.ndim != 2 or q.shape[1] != 6:
            raise SceneCloudError(f"q must be (T+1, 6) joint angles, got {q.shape}")
        T1 = q.shape[0]
        if kinematics is None:
            with torch.no_grad():
                kinematics = [a.numpy() for a in self.fk.link_poses_and_joint_axes(torch.as_tensor(q), self.opening)]
        X, w, p_J = kinematics                                                    # (T1,L,4,4), (T1,6,3) x2
        k = self._numpy_constants()
        link = self.sphere_link_index
        X_s = X[:, link]                                                          # (T1, S, 4, 4)
        spheres = (X_s[..., :3, :3] @ self.sphere_centers_L[:, :, None])[..., 0] + X_s[..., :3, 3]  # (T1, S, 3)
        pts, r = spheres, k["radii"]
        n_s = len(link)
        if self.object_points_O is not None:
            if X_OG is None:
                raise SceneCloudError("X_OG (the grasp, pose of G in O) is needed to place the carried object")
            X_OG = np.asarray(X_OG, np.float64).reshape(4, 4)
            X_L = X[:, self._G_link_index]
            R_WG = X_L[:, :3, :3] @ k["R_LG"]                                     # (T1, 3, 3)
            p_WG = X_L[:, :3, 3] + X_L[:, :3, :3] @ k["p_LG"]
            p_G = (k["object_points_O"] - X_OG[:3, 3]) @ X_OG[:3, :3]             # (N, 3)
            obj = p_G[None] @ np.swapaxes(R_WG, 1, 2) + p_WG[:, None]              # (T1, N, 3)
            pts = np.concatenate([spheres, obj], axis=1)
        P = pts.shape[1]
        d, g = self.field.distance_and_gradient(pts.reshape(-1, 3))
        clear = d.reshape(T1, P) - r
        if self.object_points_O is not None:
            d_obj = d.reshape(T1, P)[None, :, n_s:]
            clear = clear - self._offsets_np(obj, d_obj[0])
        l = self.cfg.margin
        norm = max(T1 - 1, 1)
        score = float(np.maximum(l - clear, 0.0).sum() / (l * norm))
        G = -(g.reshape(T1, P, 3) * ((l - clear) > 0)[..., None]) / (l * norm)   # dS/dpoint (T1, P, 3)
        # dS/dq_tj = sum_p m_pj G_tp . (w_tj x (c_tp - p_tj)) = w_tj . (sum_p m_pj c_tp x G_tp - p_tj x sum_p m_pj G_tp)
        m = k["moves"]                                                            # (P, 6): joint j moves point p
        CxG = np.swapaxes(cross3(pts, G), 1, 2) @ m                             # (T1, 3, 6)
        Gm = np.swapaxes(G, 1, 2) @ m                                             # (T1, 3, 6)
        dq = (w * (np.swapaxes(CxG, 1, 2) - cross3(p_J, np.swapaxes(Gm, 1, 2)))).sum(-1)
        dxi = np.zeros(6)
        if self.object_points_O is not None:
            Gb = G[:, n_s:] @ R_WG                                                 # R_WG^T G (T1, N, 3)
            dxi[:3] = -Gb.sum(axis=(0, 1))
            dxi[3:] = cross3(Gb, p_G[None]).sum(axis=(0, 1))
        return score, dq, dxi

    def _numpy_constants(self) -> dict:
        """The fixed arrays :meth:`score_and_gradients` needs, as numpy, built on its first call: radii of
        every point (spheres, then object points at 0), G in its link, the object points, and which arm
        joints move each point ((P, 6) float)."""
        k = getattr(self, "_np_consts", None)
        if k is None:
            link = np.asarray(self.sphere_link_index)
            n_obj = 0 if self.object_points_O is None else len(self.object_points_O)
            point_link = np.concatenate([link, np.full(n_obj, self._G_link_index, dtype=link.dtype)])
            k = self._np_consts = {
                "radii": self.radii.cpu().numpy(), "R_LG": self._R_LG.cpu().numpy(),
                "p_LG": self._p_LG.cpu().numpy(),
                "object_points_O": None if n_obj == 0 else self.object_points_O.cpu().numpy(),
                "moves": self.fk.joint_moves_link()[:, point_link].T.astype(np.float64)}
        return k

    def clearance_torch(self, q: "torch.Tensor", X_OG: "torch.Tensor | None" = None):  # noqa: ANN201
        """(B, T+1, P) clearance d - r of every point (m) and the active mask."""
        pts, radii, active = self.points_W(q, X_OG)
        return self.field.distance_torch(pts) - radii, active
