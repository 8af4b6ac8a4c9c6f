"""Object tracking by ICP (open3d): frame to frame for the initial guess, frame to model to refine.

The model is the object's cloud in its own frame O (with normals); each frame's observed
object points are in W. Registering observed -> model (point to plane) gives X_OW, so
the pose is X_WO = inv(X_OW). Frame-to-frame registration of consecutive observations
predicts the motion; frame-to-model refinement then removes drift, because every frame
is aligned to the same model. Divergence is detected from the refined fit's fitness
(fraction of observed points with a model point within the correspondence distance)
and inlier RMSE, and from implausible jumps; a diverged frame is re-initialised from
several hypotheses around the last good pose and dropped when none fits.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from jfto_drake import geometry as G


@dataclass
class TrackerCfg:
    """ICP settings (metres)."""

    voxel_m: float = 0.003            # observed-cloud downsampling
    f2f_max_corr_m: float = 0.02      # frame-to-frame correspondence distance
    model_max_corr_m: float = 0.006   # frame-to-model correspondence distance (final pass)
    coarse_max_corr_m: float = 0.02   # first model pass / initialisation
    max_iterations: int = 30
    min_fitness: float = 0.75         # below: diverged
    max_inlier_rmse_m: float = 0.0035  # above: diverged
    max_jump_m: float = 0.15          # per-frame translation jump considered implausible
    max_rot_jump_deg: float = 35.0    # per-frame rotation jump considered implausible
    n_init_hypotheses: int = 300
    n_reinit_hypotheses: int = 60     # for a global re-initialisation during tracking
    global_reinit_every: int = 8      # at most one global re-initialisation per this many frames
    n_init_refine: int = 8
    final_point_to_point: bool = True  # last model pass point-to-point: constrains sliding along flat/round faces


@dataclass
class FrameFit:
    X_WO: np.ndarray
    fitness: float
    inlier_rmse: float
    ok: bool
    note: str = ""


@dataclass
class ObjectTracker:
    """Track one rigid object given its model cloud ``model_O`` (N, 3) in O."""

    model_O: np.ndarray
    config: TrackerCfg = field(default_factory=TrackerCfg)

    def __post_init__(self) -> None:
        from jfto_drake._open3d import o3d

        self._o3d = o3d
        self._reg = o3d.pipelines.registration
        self.model = self._cloud(self.model_O, voxel=0.002, normals=True)
        self._prev_obs = None
        self._prev_X = None
        self._prev2_X = None
        self._since_global = 10**6

    def _cloud(self, P: np.ndarray, voxel: float | None = None, normals: bool = False):
        o3d = self._o3d
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(P, dtype=float)))
        if voxel:
            pc = pc.voxel_down_sample(voxel)
        if normals:
            pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.008, max_nn=30))
        return pc

    def _icp_model(self, obs, X_OW_init: np.ndarray, max_corr: float):
        crit = self._reg.ICPConvergenceCriteria(max_iteration=self.config.max_iterations)
        return self._reg.registration_icp(obs, self.model, max_corr, X_OW_init,
                                          self._reg.TransformationEstimationPointToPlane(), crit)

    def _refine(self, obs, X_OW_init: np.ndarray):
        r1 = self._icp_model(obs, X_OW_init, self.config.coarse_max_corr_m)
        r2 = self._icp_model(obs, np.asarray(r1.transformation), self.config.model_max_corr_m)
        if self.config.final_point_to_point:
            crit = self._reg.ICPConvergenceCriteria(max_iteration=self.config.max_iterations)
            r2 = self._reg.registration_icp(obs, self.model, self.config.model_max_corr_m, np.asarray(r2.transformation),
                                            self._reg.TransformationEstimationPointToPoint(), crit)
        return np.asarray(r2.transformation).copy(), float(r2.fitness), float(r2.inlier_rmse)

    def _jump(self, X_WO: np.ndarray) -> tuple[float, float]:
        """Translation (m) and rotation (deg) from the last good pose."""
        return (float(np.linalg.norm(X_WO[:3, 3] - self._prev_X[:3, 3])),
                float(np.rad2deg(G.rotation_angle(X_WO[:3, :3], self._prev_X[:3, :3]))))

    def _plausible(self, X_WO: np.ndarray) -> bool:
        dp, dr = self._jump(X_WO)
        return dp <= self.config.max_jump_m and dr <= self.config.max_rot_jump_deg

    def _good(self, fitness: float, rmse: float) -> bool:
        return fitness >= self.config.min_fitness and rmse <= self.config.max_inlier_rmse_m

    def free_space_violation(self, X_WO: np.ndarray, views) -> float:
        """Fraction of model points that would sit in front of an observed non-object surface.

        ``views``: list of (Camera, depth (H, W) m with NaN for no return, object mask (H, W)); the
        extractor passes the mask dilated by 1 px, so that the silhouette points of a correct pose,
        which round onto the neighbouring background pixel, do not count as violations.
        A model point in front of the observed depth (by > 1 cm) at a pixel that is not
        the object's is free space the cameras saw through: the pose is wrong. This breaks
        the near-symmetries (a cup's handle hidden by the hand) that fitness cannot.
        """
        if not views:
            return 0.0
        P_W = self.model_O @ X_WO[:3, :3].T + X_WO[:3, 3]
        bad = tot = 0
        for cam, depth, obj_mask in views:
            X_CW = G.se3_inverse(cam.X_WC)
            p = P_W @ X_CW[:3, :3].T + X_CW[:3, 3]
            z = p[:, 2]
            u = np.round(cam.fx * p[:, 0] / z + cam.cx).astype(int)
            v = np.round(cam.fy * p[:, 1] / z + cam.cy).astype(int)
            ins = (z > 0.05) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
            d = depth[v[ins], u[ins]]
            seen = ~obj_mask[v[ins], u[ins]]
            far = np.where(np.isfinite(d), d, 10.0)
            bad += int(np.sum(seen & (z[ins] < far - 0.01)))
            tot += int(ins.sum())
        return bad / max(tot, 1)

    def _score(self, fit: float, rmse: float, X_OW: np.ndarray, views) -> float:
        return fit - 50.0 * rmse - 10.0 * self.free_space_violation(G.se3_inverse(X_OW), views)

    def initialise(self, P_W: np.ndarray, X_WO_guess: np.ndarray | None = None, views=None,
                   n_hypotheses: int | None = None) -> FrameFit:
        """Global start at the first usable frame: hypotheses (rotations about the observed centroid),
        each refined by ICP and scored by fitness, RMSE and free-space violation (``views``)."""
        obs = self._cloud(P_W, self.config.voxel_m)
        cands = []
        if X_WO_guess is not None:
            cands.append(G.se3_inverse(X_WO_guess))
        c_obs = np.asarray(obs.get_center())
        if views:  # the observed surface faces the camera: the object's centre lies deeper along the view ray
            ray = c_obs - views[0][0].X_WC[:3, 3]
            radius = 0.5 * float(np.linalg.norm(self.model_O.max(0) - self.model_O.min(0)))
            c_obs = c_obs + 0.4 * radius * ray / np.linalg.norm(ray)
        c_mod = np.asarray(self.model.get_center())
        Rs = G.random_rotations(n_hypotheses or self.config.n_init_hypotheses, np.random.default_rng(0))
        for R in Rs:  # X_OW maps observed W points into O: R (p - c_obs) + c_mod
            X = np.eye(4)
            X[:3, :3] = R
            X[:3, 3] = c_mod - R @ c_obs
            cands.append(X)
        # every hypothesis on a coarser observed cloud (point-to-point, then point-to-plane), scored by
        # fitness, RMSE and free-space violation; the best few are refined at full resolution
        obs_s = obs.voxel_down_sample(0.006)
        crit = self._reg.ICPConvergenceCriteria(max_iteration=20)
        p2p = self._reg.TransformationEstimationPointToPoint()
        p2l = self._reg.TransformationEstimationPointToPlane()
        screened = []
        for X in cands:
            X = np.asarray(self._reg.registration_icp(obs_s, self.model, 0.04, X, p2p, crit).transformation)
            r = self._reg.registration_icp(obs_s, self.model, 0.006, X, p2l, crit)
            Xs = np.asarray(r.transformation).copy()
            screened.append((self._score(float(r.fitness), float(r.inlier_rmse), Xs, views), Xs))
        order = sorted(range(len(screened)), key=lambda j: -screened[j][0])[: self.config.n_init_refine]
        best = None
        for j in order:
            X_OW, fit, rmse = self._refine(obs, screened[j][1])
            key = self._score(fit, rmse, X_OW, views)
            if best is None or key > best[0]:
                best = (key, X_OW, fit, rmse)
        _, X_OW, fit, rmse = best
        ok = self._good(fit, rmse)
        self._prev_obs, self._prev_X, self._prev2_X = obs, G.se3_inverse(X_OW), None
        self.last_init_score = float(best[0])
        return FrameFit(self._prev_X.copy(), fit, rmse, ok, "" if ok else "initialisation did not fit")

    def reset(self, P_W: np.ndarray, X_WO: np.ndarray) -> None:
        """Restart tracking from a known pose X_WO of the observation P_W (no velocity history)."""
        self._prev_obs = self._cloud(P_W, self.config.voxel_m)
        self._prev_X, self._prev2_X = np.asarray(X_WO, float).copy(), None

    def track(self, P_W: np.ndarray, views=None, gap: int = 1) -> FrameFit:
        """Next frame: frame-to-frame prediction, frame-to-model refinement, divergence check.

        Candidates: the last pose moved by the frame-to-frame ICP (started from the
        centroid shift) and a constant-velocity prediction; each is refined against the
        model and the best (fitness, RMSE, free space) is kept. A fit that fails the
        divergence test is retried from perturbations of the last good pose, then from
        a global re-initialisation; if that fails too, the frame is reported as diverged.
        """
        if self._prev_X is None:
            return self.initialise(P_W, views=views)
        cfg = self.config
        obs = self._cloud(P_W, cfg.voxel_m)
        crit = self._reg.ICPConvergenceCriteria(max_iteration=cfg.max_iterations)
        A0 = np.eye(4)
        A0[:3, 3] = np.asarray(self._prev_obs.get_center()) - np.asarray(obs.get_center())
        f2f = self._reg.registration_icp(obs, self._prev_obs, cfg.f2f_max_corr_m, A0,
                                         self._reg.TransformationEstimationPointToPoint(), crit)
        A = np.asarray(f2f.transformation)           # p_prev = A p_now (in W)
        X_OW_prev = G.se3_inverse(self._prev_X)
        inits = [X_OW_prev @ A]
        if self._prev2_X is not None:                # constant velocity over ``gap`` frames (world-frame increment)
            V = self._prev_X @ G.se3_inverse(self._prev2_X)
            inits.append(G.se3_inverse(G.se3_exp(gap * G.se3_log(V)) @ self._prev_X))
        if gap > 1:  # after a gap the prediction is poor: also try small rotations of it
            for w in np.deg2rad(10.0) * np.vstack([np.eye(3), -np.eye(3)]):
                inits.append(G.se3_exp(np.concatenate([np.zeros(3), w])) @ inits[-1])
        best = None
        for X0 in inits:
            X_OW, fit, rmse = self._refine(obs, X0)
            sc = self._score(fit, rmse, X_OW, views)
            if best is None or sc > best[0]:
                best = (sc, X_OW, fit, rmse)
        _, X_OW, fit, rmse = best
        X_WO = G.se3_inverse(X_OW)
        note = ""
        if not self._good(fit, rmse) or not self._plausible(X_WO):
            best = (-np.inf, X_OW, fit, rmse)
            rng = np.random.default_rng(1)
            for k in range(8):
                dX = G.se3_exp(np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 0.15, 3)]))
                Xc, f, r = self._refine(obs, X_OW_prev @ A @ dX)
                sc = self._score(f, r, Xc, views)
                if sc > best[0] and self._plausible(G.se3_inverse(Xc)):
                    best = (sc, Xc, f, r)
            _, X_OW, fit, rmse = best
            X_WO = G.se3_inverse(X_OW)
            note = "re-initialised after divergence (local)"
            self._since_global += 1
            if (not self._good(fit, rmse) or not self._plausible(X_WO)) and \
                    self._since_global >= cfg.global_reinit_every:
                self._since_global = 0
                keep = (self._prev_obs, self._prev_X, self._prev2_X)
                g = self.initialise(P_W, X_WO_guess=self._prev_X, views=views, n_hypotheses=cfg.n_reinit_hypotheses)
                self._prev_obs, self._prev_X, self._prev2_X = keep
                X_WO, fit, rmse = g.X_WO, g.fitness, g.inlier_rmse
                note = "re-initialised after divergence (global)"
        ok = self._good(fit, rmse) and self._plausible(X_WO)
        if ok:
            self._prev2_X = self._prev_X
            self._prev_obs, self._prev_X = obs, X_WO
        else:
            dp, dr = self._jump(X_WO)
            note = (f"diverged: fitness {fit:.2f} (min {cfg.min_fitness}), inlier RMSE "
                    f"{1e3 * rmse:.2f} mm (max {1e3 * cfg.max_inlier_rmse_m:.1f}), jump {1e3 * dp:.0f} mm / {dr:.0f} deg")
        return FrameFit(X_WO, fit, rmse, ok, note)
