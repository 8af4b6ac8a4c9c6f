"""Collision benchmark: field accuracy per scene, S_C timing, verification timing.

    .venv/bin/python benchmarks/bench_collision.py [--tasks hammer cup ...] [--learned-steps N]
                                                   [--no-learned] [--threads 1] [--out PATH]

For every benchmark task (its shipped demonstration set):

* accuracy of the grid field (the planner's) and of the learned field against the exact
  field: |error| max / p99 / mean over the workspace (uniform in the cloud's box grown by
  0.3 m, above the floor) and near surfaces (|d| < 5 cm; surface points + N(0, 2 cm));
* build/train times;
* S_C + gradient for 64 waypoints (every sphere but base_link's + 128 object points), with
  the task's lift-off window and contact phases (``task_windows``): field and hinge only
  (points and offsets given), and the full chain from q (torch FK and offsets included);
* verification of a 64-waypoint plan at 10x interpolation (631 configurations, with the
  carried object), first call (builds the Drake diagram) and cached calls, on a path in
  free space and on one that starts with the object on the table (pairs within range);
* the scene as Drake geometry (number of boxes).

Writes ``benchmarks/results/bench_collision.json``. Timings depend on the machine's load:
os.getloadavg() is recorded next to every timing.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def machine_info() -> dict:
    """Machine, versions and commit (``jfto_drake.provenance``) plus torch's thread count."""
    import torch

    from jfto_drake.provenance import run_info

    info = run_info()
    info["machine"]["torch_threads"] = torch.get_num_threads()
    return info

def _err_stats(err: np.ndarray) -> dict:
    return {"max_m": float(err.max()), "p99_m": float(np.quantile(err, 0.99)), "mean_m": float(err.mean())}


def field_accuracy(field, exact, rng: np.random.Generator, n: int = 20000) -> dict:  # noqa: ANN001
    pts = exact.points_W
    lo, hi = pts.min(axis=0) - 0.3, pts.max(axis=0) + 0.3
    lo[2] = max(lo[2], exact.solid.floor_z)
    ws = rng.uniform(lo, hi, size=(n, 3))
    near = exact.surface_W[rng.integers(0, len(exact.surface_W), n)] + rng.normal(scale=0.02, size=(n, 3))
    near = near[near[:, 2] > lo[2]]  # the grids start at the floor of the scene solid
    de_ws, de_near = exact.distance(ws), exact.distance(near)
    m = np.abs(de_near) < 0.05
    band = (de_near > 0.015) & (de_near < 0.05)
    dn = field.distance(near)
    return {"workspace": _err_stats(np.abs(field.distance(ws) - de_ws)),
            "near_surface": _err_stats(np.abs(dn[m] - de_near[m])),
            "clearance_band_1.5_to_5cm": _err_stats(np.abs(dn[band] - de_near[band]))}


def median_ms(fn, reps: int = 20, warm: int = 3) -> dict:  # noqa: ANN001
    """Median wall and process-CPU time of ``fn`` in ms (on a loaded machine the CPU time is
    the better estimate of the quiet-machine wall time of single-threaded work)."""
    for _ in range(warm):
        fn()
    wall, cpu = [], []
    for _ in range(reps):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return {"wall_ms": 1e3 * float(np.median(wall)), "cpu_ms": 1e3 * float(np.median(cpu))}


def timed_s(fn):  # noqa: ANN001, ANN201
    """(result, wall s, process-CPU s) of one call."""
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t, time.process_time() - c


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="*", default=None, help="benchmark tasks (default: all)")
    ap.add_argument("--learned-steps", type=int, default=None,
                    help="training steps of the learned field (default: LearnedFieldCfg's)")
    ap.add_argument("--learned-tasks", nargs="*", default=None, help="train the learned field only on these")
    ap.add_argument("--no-learned", action="store_true", help="skip the learned field")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_collision.json"))
    args = ap.parse_args()

    import torch

    torch.set_num_threads(args.threads)
    from jfto_drake.collision import (CollisionCfg, ExactDistanceField, GridDistanceField, RobotSceneCollision,
                                      collision_score_torch, scene_verifier, task_windows, verify_trajectory)
    from jfto_drake.collision.learned import LearnedDistanceField, LearnedFieldCfg
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import TASK_NAMES, resolve_task
    from jfto_drake.robot import Piper, PiperTorchFK

    out = {"machine": machine_info(), "tasks": {}}
    piper = Piper()
    fk = PiperTorchFK(piper)
    tasks = args.tasks or list(TASK_NAMES)
    for task in tasks:
        rec: dict = {}
        demos = DemoSet.load(resolve_task(task))
        scene = demos.scene_points_W
        rec["scene_points"] = int(len(scene))
        rng = np.random.default_rng(0)
        t = time.perf_counter()
        exact = ExactDistanceField(scene)
        rec["exact_build_s"] = time.perf_counter() - t
        t = time.perf_counter()
        grid = GridDistanceField.from_field(exact, spacing=0.01)
        rec["grid_build_s"], rec["grid_shape"] = time.perf_counter() - t, list(grid.values.shape)
        rec["grid_build_loadavg"] = os.getloadavg()
        rec["grid_vs_exact"] = field_accuracy(grid, exact, rng)
        if not args.no_learned and (args.learned_tasks is None or task in args.learned_tasks):
            t = time.perf_counter()
            lcfg = LearnedFieldCfg() if args.learned_steps is None else LearnedFieldCfg(steps=args.learned_steps)
            learned = LearnedDistanceField.fit(scene, seed=0, config=lcfg, exact=exact)
            rec["learned_train_s"], rec["learned_steps"] = time.perf_counter() - t, lcfg.steps
            rec["learned_train_loadavg"] = os.getloadavg()
            rec["learned_vs_exact"] = field_accuracy(learned, exact, np.random.default_rng(0))

        # --- S_C + gradient, 64 waypoints, every sphere + 128 object points
        q_start = piper.q_home
        q_end = piper.q_home + np.array([0.4, 0.3, -0.3, 0.2, 0.3, 0.5])
        q64 = np.linspace(q_start, q_end, 64)
        X_OG = np.eye(4)
        X_OG[:3, 3] = [0.0, 0.0, -0.02]
        windows = task_windows(demos)
        rec["windows"] = windows.to_dict()
        rc = RobotSceneCollision(piper, grid, demos.object_points_O, config=CollisionCfg(n_object_points=128), fk=fk,
                                 windows=windows)
        rec["contact_depths_grid_m"] = rc.contact_depths_m
        qt = torch.tensor(q64[None], requires_grad=True)
        X_OGt = torch.tensor(X_OG)

        def full_chain() -> None:
            qt.grad = None
            rc.score_torch(qt, X_OGt).sum().backward()

        pts, radii, active, off = rc.points_and_offsets_W(qt.detach(), X_OGt)
        pts = pts.clone().requires_grad_(True)

        def field_only() -> None:
            pts.grad = None
            collision_score_torch(grid, pts, radii, 0.01, active, offsets=off).sum().backward()

        rec["S_C_points"] = int(pts.shape[2])
        rec["S_C_field_and_grad_ms"] = median_ms(field_only)
        rec["S_C_full_chain_with_fk_ms"] = median_ms(full_chain)
        rec["S_C_loadavg"] = os.getloadavg()

        # --- verification, 64 waypoints x 10
        t = time.perf_counter()
        ver = scene_verifier(piper, scene, demos.object_points_O)
        rec["verify_build_s"] = time.perf_counter() - t
        t = time.perf_counter()
        res = verify_trajectory(piper, q64, scene, X_OG, demos.object_points_O, interp=10, windows=windows)
        rec["verify_first_call_s"] = time.perf_counter() - t  # incl. the demonstrated contact depths
        runs = [timed_s(lambda: verify_trajectory(piper, q64, scene, X_OG, demos.object_points_O, interp=10,
                                                  windows=windows))
                for _ in range(3)]
        res = runs[-1][0]
        rec["verify_cached_s"] = {"wall": float(np.median([r[1] for r in runs])),
                                  "cpu": float(np.median([r[2] for r in runs]))}
        # a path that starts with the object on the table and drags it (pairs in range)
        q_low = piper.q_home + np.array([0.0, 0.6, 0.0, 0.0, 0.0, 0.0])
        q_c = np.linspace(q_low, piper.q_home + np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.0]), 64)
        X_WG = piper.X_WG(q_low)
        X_WO = np.eye(4)
        X_WO[:3, 3] = [X_WG[0, 3], X_WG[1, 3], 0.0]
        X_OG_c = np.linalg.inv(X_WO) @ X_WG
        runs = [timed_s(lambda: verify_trajectory(piper, q_c, scene, X_OG_c, demos.object_points_O, interp=10,
                                                  windows=windows))
                for _ in range(3)]
        res_c = runs[-1][0]
        rec["verify_contact_path_s"] = {"wall": float(np.median([r[1] for r in runs])),
                                        "cpu": float(np.median([r[2] for r in runs]))}
        rec["verify_contact_path_min_clearance_m"] = res_c.min_clearance_m
        rec["verify_loadavg"] = os.getloadavg()
        rec["verify_configurations"] = res.n_configurations
        rec["verify_min_clearance_m"] = res.min_clearance_m
        rec["scene_geometry"] = ver.scene_geometry
        rec["contact_depths_verifier_m"] = [c["demo_depth_m"] for c in res.contacts]
        out["tasks"][task] = rec
        print(json.dumps({task: rec}, default=float), flush=True)
    out["machine"]["loadavg_end"] = os.getloadavg()
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2, default=float))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
