"""Small valid files of every format the project reads, written in milliseconds, no training.

Each ``write_*`` writes one valid instance into a directory; each ``load_*`` reads it back
with the project's loader and checks, independently of the loader, that what was read is
usable (finite numbers, rigid poses, consistent shapes, finite model outputs). The error
tests and the fuzz tests corrupt these files and expect the format's own error.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jfto_drake import geometry as G


def rigid(X, n=None) -> bool:
    """Whether ``X`` holds finite rigid transforms ((n, 4, 4) or (4, 4))."""
    X = np.asarray(X, dtype=float)
    if X.shape[-2:] != (4, 4) or (n is not None and X.shape != (n, 4, 4)) or not np.all(np.isfinite(X)):
        return False
    Xb = X.reshape(-1, 4, 4)
    R = Xb[:, :3, :3]
    return bool(np.allclose(Xb[:, 3], [0, 0, 0, 1], atol=1e-9)
                and np.allclose(np.swapaxes(R, 1, 2) @ R, np.eye(3), atol=1e-3)
                and np.allclose(np.linalg.det(R), 1.0, atol=1e-3))


def _poses(rng, n, scale=0.3):
    return G.make_pose(G.random_rotations(n, rng), rng.uniform(-scale, scale, (n, 3)))


# -- demonstration sets ------------------------------------------------------------------
def write_demoset(d: Path, seed: int = 0) -> Path:
    from jfto_drake.data.demoset import DemoSet, Demonstration, TaskMetadata

    rng = np.random.default_rng(seed)
    demos = [Demonstration(np.linspace(0.0, 1.0, 4), _poses(rng, 4), _poses(rng, 1)[0],
                           rng.uniform(-0.05, 0.05, (21, 3)), name="a"),
             Demonstration(np.linspace(0.0, 0.5, 3), _poses(rng, 3), name="b")]
    V = rng.normal(0, 0.03, (8, 3))
    F = np.array([[0, 1, 2], [2, 3, 4], [4, 5, 6], [6, 7, 0]])
    meta = TaskMetadata(name="tiny", object_width_limits=(0.01, 0.06), X_WB=np.eye(4))
    DemoSet(demos, rng.normal(0, 0.03, (12, 3)), rng.uniform(-0.5, 0.5, (20, 3)), (V, F), meta).save(d)
    return d


def load_demoset(d: Path):
    from jfto_drake.data.demoset import DemoSet

    ds = DemoSet.load(d)
    ok = len(ds) >= 1 and all(rigid(x.X_WO, len(x.t)) and np.all(np.diff(x.t) > 0) for x in ds)
    ok &= all(x.X_WH is None or rigid(x.X_WH) for x in ds)
    for P in (ds.object_points_O, ds.scene_points_W):
        ok &= P is None or (P.ndim == 2 and P.shape[1] == 3 and len(P) > 0 and bool(np.all(np.isfinite(P))))
    if ds.object_mesh is not None:
        V, F = ds.object_mesh
        ok &= bool(np.all(np.isfinite(V)) and F.min() >= 0 and F.max() < len(V))
    return ok


# -- recordings --------------------------------------------------------------------------
def write_recording(d: Path, seed: int = 0) -> Path:
    from jfto_drake.data.ply import write_ply
    from jfto_drake.data.scenes import Camera, look_at
    from jfto_drake.perception.recording import DEPTH_SCALE_M, FORMAT, FORMAT_VERSION

    rng = np.random.default_rng(seed)
    d.mkdir(parents=True, exist_ok=True)
    cams = [Camera(n, look_at(np.array(p), np.zeros(3)), 64, 48, 60.0, 60.0, 32.0, 24.0)
            for n, p in (("left", (0.6, 0.05, 0.4)), ("right", (0.6, -0.05, 0.4)))]
    T = 3
    t = [0.0, 0.1, 0.2]
    np.savez_compressed(d / "hand_keypoints.npz", keypoints_C=rng.normal(0, 0.1, (T, 21, 3)), camera="left")
    np.savez_compressed(d / "ground_truth.npz", t=np.array(t), X_WO=_poses(rng, T), X_OH=_poses(rng, 1)[0])
    write_ply(d / "object_model.ply", rng.normal(0, 0.03, (10, 3)))
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "task": "cup", "demo": "a", "demo_index": 0,
            "t": t, "cameras": [c.to_dict() for c in cams], "baseline_m": 0.1, "depth_scale_m": DEPTH_SCALE_M,
            "sam2_ids": {"object": 1, "hand": 2}}
    (d / "recording.json").write_text(json.dumps(meta, indent=1))
    return d


def load_recording(d: Path):
    from jfto_drake.perception.recording import Recording

    rec = Recording.open(d)
    cams, t = rec.cameras, rec.t
    kp, gt, P, b = rec.hand_keypoints_C(), rec.ground_truth(), rec.object_model_O(), rec.baseline_m
    ok = len(cams) >= 1 and all(rigid(c.X_WC) and c.fx > 0 and c.fy > 0 and c.width > 0 for c in cams)
    ok &= t.ndim == 1 and len(t) == rec.n_frames >= 1 and bool(np.all(np.isfinite(t)))
    ok &= kp.shape == (len(t), 21, 3) and bool(np.all(np.isfinite(kp)))
    ok &= rigid(gt["X_WO"], len(t))
    ok &= P.ndim == 2 and P.shape[1] == 3 and len(P) > 0 and bool(np.all(np.isfinite(P)))
    ok &= np.isfinite(b) and b > 0
    return ok


# -- checkpoints -------------------------------------------------------------------------
def write_density(d: Path, seed: int = 0) -> Path:
    import torch

    from jfto_drake.density import FlowDensity
    from jfto_drake.density.chart import PhaseReference
    from jfto_drake.density.model import FlowDensityCfg
    from jfto_drake.density.networks import ScalarNet, VelocityNet

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    cfg = FlowDensityCfg(n_phase=4, hidden=8, n_layers=1, n_freq=2, fast_hidden=8, fast_layers=1)
    ref = PhaseReference(G.random_rotations(4, rng), rng.uniform(-0.3, 0.3, (4, 3)), np.full(4, 0.02), np.full(4, 0.1))
    m = FlowDensity(cfg, ref, VelocityNet(cfg.hidden, cfg.n_layers, cfg.n_freq),
                    ScalarNet(cfg.fast_hidden, cfg.fast_layers, cfg.n_freq))
    m.save(d)
    return d


_PROBE_X = None


def _probe_poses():
    global _PROBE_X
    if _PROBE_X is None:
        _PROBE_X = _poses(np.random.default_rng(7), 3)
    return _PROBE_X


def load_density(d: Path):
    from jfto_drake.density import FlowDensity

    m = FlowDensity.load(d)
    X, s = _probe_poses(), np.array([0.0, 0.5, 1.0])
    lp = m.log_prob(X, s)
    return lp.shape == (3,) and bool(np.all(np.isfinite(lp)))


def write_grasp(d: Path, seed: int = 0) -> Path:
    from jfto_drake.grasp import GraspModel
    from jfto_drake.grasp.encoding import EncodingCfg

    rng = np.random.default_rng(seed)
    enc = EncodingCfg(n_bands_pos=2, n_bands_rot=1)
    sizes = [enc.dim, 8, 1]
    weights = [(rng.normal(0, 0.3, (b, a)), rng.normal(0, 0.1, b)) for a, b in zip(sizes[:-1], sizes[1:])]
    GraspModel(enc, (8,), weights, {"note": "random weights"}).save(d)
    return d


def load_grasp(d: Path):
    from jfto_drake.grasp import GraspModel

    m = GraspModel.load(d)
    X = _probe_poses().copy()
    X[:, :3, 3] *= 0.1
    f = m.feasibility(X)
    return f.shape == (3,) and bool(np.all(np.isfinite(f)) and np.all((f >= 0) & (f <= 1)))


def write_field(d: Path, seed: int = 0) -> Path:
    from jfto_drake.collision.learned import LearnedDistanceField, LearnedFieldCfg, _build_net

    cfg = LearnedFieldCfg(levels=2, coarsest_cell=0.1, finest_cell=0.05, hidden=8, layers=1,
                             dense_max_nodes=10**6, features_per_level=2)
    lo, hi = np.array([-0.2, -0.2, 0.0]), np.array([0.2, 0.2, 0.3])
    LearnedDistanceField(_build_net(cfg, seed, lo, hi, [None, None]).double(), cfg, seed).save(d)
    return d


def load_field(d: Path):
    from jfto_drake.collision.learned import LearnedDistanceField

    f = LearnedDistanceField.load(d)
    q = np.array([[0.0, 0.0, 0.1], [0.1, -0.1, 0.2], [0.5, 0.5, 0.5]])
    v = f.distance(q)
    return v.shape == (3,) and bool(np.all(np.isfinite(v)))


# -- plan directories --------------------------------------------------------------------
def write_plan(d: Path, seed: int = 0) -> Path:
    from jfto_drake.sim.plan_io import PlanData, save_plan

    rng = np.random.default_rng(seed)
    n = 5
    save_plan(d, PlanData(q=rng.uniform(-1, 1, (n, 6)), X_OG=_poses(rng, 1, 0.05)[0], X_WO=_poses(rng, n),
                          t=np.linspace(0, 2, n), phase=np.linspace(0, 1, n), opening=0.03, task="cup"))
    (d / "report.json").write_text(json.dumps({"task": "cup", "task_dir": "data/tasks/cup", "opening": 0.03,
                                               "metrics": {"avg_dist_diff_m": 0.01}}))
    return d


def load_plan_dir(d: Path):
    from jfto_drake.sim.plan_io import load_plan, read_plan_json

    p = load_plan(d)
    rep = read_plan_json(d / "report.json")
    n = len(p.q)
    ok = p.q.shape == (n, 6) and n >= 2 and bool(np.all(np.isfinite(p.q))) and rigid(p.X_OG)
    ok &= p.X_WO is None or rigid(p.X_WO, n)
    ok &= p.t is None or (p.t.shape == (n,) and bool(np.all(np.diff(p.t) > 0)))
    ok &= p.phase is None or (p.phase.shape == (n,) and bool(np.all(np.isfinite(p.phase))))
    ok &= p.opening is None or bool(np.isfinite(p.opening))
    ok &= isinstance(rep, dict)
    return ok
