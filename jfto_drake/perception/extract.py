"""``jfto data extract``: recording directories -> a demonstration set (paper Section IV-B).

Per frame and camera: masks (label PNGs or SAM2 PNGs) -> back-projected points (depth,
or DUSt3R point maps rescaled from the known baseline) -> object points in W -> ICP
tracking. Frames whose object mask is empty or tiny are skipped and filled by SE(3)
interpolation, with a warning naming them; too few usable frames raise
:class:`ExtractionError`. The static background (neither object nor hand) of every
``background_stride``-th frame is fused into one voxel-downsampled cloud, and the
human grasp comes from the hand keypoints of the first frame.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from jfto_drake import geometry as G
from jfto_drake.data.scenes import voxel_downsample
from jfto_drake.errors import JftoError
from jfto_drake.perception.backproject import backproject_C, to_world
from jfto_drake.perception.hand import keypoints_to_grasp
from jfto_drake.perception.masks import frame_masks
from jfto_drake.perception.recording import Recording
from jfto_drake.perception.scale import estimate_scale
from jfto_drake.perception.tracking import ObjectTracker, TrackerCfg


class ExtractionError(JftoError):
    """Extraction cannot produce a trustworthy trajectory (e.g. too few usable frames)."""


class ExtractionWarning(UserWarning):
    """Frames were skipped (occlusion, divergence) and filled by interpolation."""


@dataclass
class ExtractCfg:
    min_object_points: int = 150       # fewer object points in a frame (both cameras): occluded, skipped
    min_usable_fraction: float = 0.5   # fewer usable frames: ExtractionError
    background_stride: int = 10
    background_voxel_m: float = 0.012
    mask_source: str = "auto"          # "auto" | "labels" | "sam2"
    use_pointmaps: bool | None = None  # None: when the recording has them
    erode_px: int = 0                  # object-mask erosion (px) against mixed edge pixels; 1 px erases thin parts
                                       # (a tape's hook, an iron's cable) and with them the rotation about the axis
    free_space_margin_px: int = 1      # mask dilation (px) for the free-space test, see ObjectTracker.free_space_violation
    tracker: TrackerCfg = field(default_factory=TrackerCfg)


@dataclass
class ExtractResult:
    t: np.ndarray
    X_WO: np.ndarray           # (T, 4, 4)
    usable: np.ndarray         # (T,) bool
    fitness: np.ndarray
    inlier_rmse: np.ndarray
    notes: dict
    background_W: np.ndarray
    X_WH: np.ndarray | None
    hand_keypoints_W: np.ndarray | None
    scales: np.ndarray         # per frame point-map scale (NaN: depth used)
    timing_s: dict


def _erode(m: np.ndarray, r: int) -> np.ndarray:
    if r <= 0:
        return m
    out = m.copy()
    for _ in range(r):
        e = out.copy()
        e[1:] &= out[:-1]
        e[:-1] &= out[1:]
        e[:, 1:] &= out[:, :-1]
        e[:, :-1] &= out[:, 1:]
        out = e
    return out


def interpolate_poses(t: np.ndarray, X: np.ndarray, good: np.ndarray) -> np.ndarray:
    """Fill poses of frames where ``good`` is False: geodesic interpolation between the nearest
    good neighbours (constant beyond the ends). X (T, 4, 4) -> new array."""
    out = X.copy()
    gi = np.flatnonzero(good)
    for k in np.flatnonzero(~good):
        j = np.searchsorted(gi, k)
        if j == 0:
            out[k] = X[gi[0]]
        elif j == len(gi):
            out[k] = X[gi[-1]]
        else:
            a, b = gi[j - 1], gi[j]
            s = (t[k] - t[a]) / (t[b] - t[a])
            out[k] = X[a] @ G.se3_exp(s * G.se3_log(G.se3_inverse(X[a]) @ X[b]))
    return out


def _frame_points(rec: Recording, k: int, cfg: ExtractCfg, cams, use_pm: bool):
    """Object and background points in W of frame k (both cameras), and the point-map scale."""
    obj, bg, views = [], [], []
    scale = np.nan
    if use_pm:
        pm = {c.name: rec.pointmap(c.name, k) for c in cams}
        if any(v is None for v in pm.values()):
            raise ExtractionError(f"frame {k}: point maps missing for some camera in {rec.root / 'pointmaps'}")
        left, right = cams[0], cams[1]
        R_LR = (G.se3_inverse(left.X_WC) @ right.X_WC)[:3, :3]
        scale = estimate_scale(pm[right.name].astype(float), right, R_LR, rec.baseline_m)
    for cam in cams:
        if use_pm:
            P_W = to_world(pm[cam.name].astype(float) / scale, cams[0].X_WC)
        else:
            P_W = to_world(backproject_C(rec.depth(cam.name, k), cam), cam.X_WC)
        valid = np.all(np.isfinite(P_W), axis=-1)
        m_obj, m_hand = frame_masks(rec, cam.name, k, cfg.mask_source)
        obj.append(P_W[valid & _erode(m_obj, cfg.erode_px)])
        bg.append(P_W[valid & ~m_obj & ~m_hand])
        X_CW = G.se3_inverse(cam.X_WC)
        z_C = np.where(valid, (P_W @ X_CW[:3, :3].T + X_CW[:3, 3])[..., 2], np.nan)
        # the free-space test treats pixels within ``free_space_margin_px`` of the mask as the object's:
        # a correct pose's silhouette points round onto the neighbouring background pixel
        views.append((cam, z_C, ~_erode(~m_obj, cfg.free_space_margin_px)))
    return np.concatenate(obj), np.concatenate(bg), scale, views


def extract_recording(rec_dir, object_points_O: np.ndarray | None = None, config: ExtractCfg | None = None,
                      progress=None) -> ExtractResult:
    """Track the object through one recording (see the module docstring)."""
    cfg = config or ExtractCfg()
    t0 = time.perf_counter()
    rec = Recording.open(rec_dir)
    cams = rec.cameras
    T = rec.n_frames
    model = rec.object_model_O() if object_points_O is None else np.asarray(object_points_O, float)
    use_pm = rec.has_pointmaps() if cfg.use_pointmaps is None else cfg.use_pointmaps
    tracker = ObjectTracker(model, cfg.tracker)
    X = np.tile(np.eye(4), (T, 1, 1))
    usable = np.zeros(T, bool)
    fitness, rmse, scales = np.full(T, np.nan), np.full(T, np.nan), np.full(T, np.nan)
    notes: dict[int, str] = {}
    bgs, clouds, views_all = [], [], []
    a = time.perf_counter()
    for k in range(T):
        P_obj, P_bg, scales[k], views = _frame_points(rec, k, cfg, cams, use_pm)
        if k % cfg.background_stride == 0:
            bgs.append(voxel_downsample(P_bg, cfg.background_voxel_m) if len(P_bg) else P_bg)
        clouds.append(P_obj)
        views_all.append(views)
        if len(P_obj) < cfg.min_object_points:
            notes[k] = f"occluded: {len(P_obj)} object points (min {cfg.min_object_points})"
        if progress is not None:
            progress(k + 1, 2 * T, {"frame": k, "stage": "load"})
    t_io = time.perf_counter() - a
    a = time.perf_counter()
    visible = np.array([len(c) >= cfg.min_object_points for c in clouds])
    if visible.any():
        # anchor: the frame that shows the most of the object; track forward and backward from it
        anchor = int(np.argmax([len(c) for c in clouds]))
        fit = tracker.initialise(clouds[anchor], views=views_all[anchor])
        X[anchor], fitness[anchor], rmse[anchor], usable[anchor] = fit.X_WO, fit.fitness, fit.inlier_rmse, fit.ok
        X_anchor = fit.X_WO
        for direction in (1, -1):
            if direction == -1:
                tracker.reset(clouds[anchor], X_anchor)
            k, last = anchor + direction, anchor
            while 0 <= k < T:
                if visible[k]:
                    fit = tracker.track(clouds[k], views_all[k], gap=abs(k - last))
                    last = k if fit.ok else last
                    X[k], fitness[k], rmse[k], usable[k] = fit.X_WO, fit.fitness, fit.inlier_rmse, fit.ok
                    if fit.note:
                        notes[k] = fit.note
                if progress is not None:
                    progress(T + int(usable.sum()), 2 * T, {"frame": k, "stage": "track"})
                k += direction
    t_icp = time.perf_counter() - a
    n_ok = int(usable.sum())
    if n_ok < max(2, int(np.ceil(cfg.min_usable_fraction * T))):
        bad = ", ".join(f"{k}: {v}" for k, v in list(notes.items())[:8])
        raise ExtractionError(
            f"{rec.root}: only {n_ok} of {T} frames are usable (need {cfg.min_usable_fraction:.0%}); "
            f"first problems: {bad}. Check the masks (label or SAM2 PNGs) and the object model.")
    skipped = np.flatnonzero(~usable)
    if len(skipped):
        why = "; ".join(f"{k}: {notes.get(int(k), '')}" for k in skipped[:5])
        warnings.warn(ExtractionWarning(
            f"{rec.root}: {len(skipped)} frame(s) skipped and interpolated: {skipped.tolist()} ({why})"), stacklevel=2)
    t = rec.t
    X = interpolate_poses(t, X, usable)
    kpC = rec.hand_keypoints_C()
    X_WH = kp_W = None
    if kpC is not None:
        X_WL = cams[0].X_WC
        kp_W = kpC[0] @ X_WL[:3, :3].T + X_WL[:3, 3]
        X_WH, _ = keypoints_to_grasp(kp_W)
    bg = voxel_downsample(np.concatenate(bgs), cfg.background_voxel_m) if bgs else np.zeros((0, 3))
    timing = {"total_s": time.perf_counter() - t0, "io_backproject_s": t_io, "icp_s": t_icp, "frames": T}
    return ExtractResult(t, X, usable, fitness, rmse, {int(k): v for k, v in notes.items()}, bg, X_WH, kp_W,
                         scales, timing)


def extract_demoset(rec_dirs, out_dir=None, config: ExtractCfg | None = None, progress=None):
    """One demonstration per recording directory -> DemoSet (saved to ``out_dir`` when given).

    The background clouds of all recordings are fused into ``scene_points_W``; the
    object cloud is the first recording's model. Returns ``(demoset, [ExtractResult])``.
    """
    from jfto_drake.data.demoset import DemoSet, Demonstration

    rec_dirs = list(rec_dirs)
    if not rec_dirs:
        raise ExtractionError("no recording directories given")
    results, demos = [], []
    model = Recording.open(rec_dirs[0]).object_model_O()
    task = Recording.open(rec_dirs[0]).meta.get("task", "extracted")
    for i, rd in enumerate(rec_dirs):
        r = extract_recording(rd, model, config, progress)
        rec = Recording.open(rd)
        results.append(r)
        demos.append(Demonstration(r.t - r.t[0], r.X_WO, r.X_WH, r.hand_keypoints_W,
                                   name=str(rec.meta.get("demo", f"demo_{i:03d}"))))
    cfg = config or ExtractCfg()
    bg = voxel_downsample(np.concatenate([r.background_W for r in results]), cfg.background_voxel_m)
    extra = {"extracted_from": [str(d) for d in rec_dirs],
             "extraction": [{"usable_frames": int(r.usable.sum()), "frames": int(len(r.t)),
                             "skipped": np.flatnonzero(~r.usable).tolist(),
                             "mean_fitness": float(np.nanmean(r.fitness)),
                             "mean_inlier_rmse_m": float(np.nanmean(r.inlier_rmse)),
                             "pointmap_scale_median": (None if np.all(np.isnan(r.scales)) else float(np.nanmedian(r.scales))),
                             "timing_s": {k: round(float(v), 3) for k, v in r.timing_s.items()}} for r in results]}
    ds = DemoSet(demos, model, bg, metadata={"name": task, "description": f"extracted from {len(rec_dirs)} recording(s)",
                                             "extra": extra})
    if out_dir is not None:
        ds.save(out_dir)
    return ds, results


def pose_errors(X_est: np.ndarray, X_gt: np.ndarray) -> dict:
    """Accuracy of a tracked trajectory against ground truth.

    Returns mean/max position error (m) of the object origin, mean/max rotation error
    (deg, geodesic), and the growth ratios: mean error over the last tenth of the frames
    divided by the mean over the first tenth, with floors of 1 mm and 0.2 deg on the
    denominator (the sensor-noise level, so a near-perfect first tenth does not turn
    noise into "growth"). ``growth_ratio`` is the larger of the two.
    """
    e_p = np.linalg.norm(X_est[:, :3, 3] - X_gt[:, :3, 3], axis=1)
    e_r = np.rad2deg(G.rotation_angle(X_est[:, :3, :3], X_gt[:, :3, :3]))
    n = max(1, len(e_p) // 10)
    g_p = e_p[-n:].mean() / max(e_p[:n].mean(), 1e-3)
    g_r = e_r[-n:].mean() / max(e_r[:n].mean(), 0.2)
    return {"mean_pos_m": float(e_p.mean()), "max_pos_m": float(e_p.max()), "mean_rot_deg": float(e_r.mean()),
            "max_rot_deg": float(e_r.max()), "growth_pos": float(g_p), "growth_rot": float(g_r),
            "growth_ratio": float(max(g_p, g_r)), "frames": int(len(e_p))}
