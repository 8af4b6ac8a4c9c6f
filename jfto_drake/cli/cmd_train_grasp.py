"""``jfto train grasp --task NAME_OR_DIR --out DIR``: GPG grasps + the feasibility classifier (S_G).

Writes ``DIR/grasp_model.safetensors`` + ``DIR/grasp_model.json`` (load with
``GraspModel.load(DIR)``), ``DIR/train_grasp.json`` (GPG count and time, held-out
accuracy table, the human grasps' feasibility and D_H of the best GPG grasps) and the
figure ``DIR/grasps.png`` (cloud, GPG grasps green, hard negatives orange, human blue).
"""
from __future__ import annotations

import argparse
import json
import os
import time

from jfto_drake.errors import JftoError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", required=True, help="benchmark task name or demonstration-set directory")
    p.add_argument("--out", required=True, help="output directory for the checkpoint and the figure")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--epochs", type=int, default=None, help="training epochs (default: GraspModelCfg's)")
    p.add_argument("--mu", type=float, default=None, help="friction coefficient of the antipodal test (default 0.5)")
    p.add_argument("--holdout", type=float, default=0.2,
                   help="share of GPG grasps (with their perturbations) and soft negatives kept out of training "
                        "and used for the accuracy table (0: train on everything)")
    p.add_argument("--quick", action="store_true",
                   help="small model, 100 reference points, 10 epochs, no mining (checks the pipeline only)")
    p.add_argument("--no-figure", action="store_true", help="skip grasps.png")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")


def run(args) -> int:
    from dataclasses import replace
    from pathlib import Path

    from tqdm import tqdm

    from jfto_drake.cli._common import limit_threads, load_task
    from jfto_drake.grasp import GPGCfg, GraspCriteria, GraspModel, GraspModelCfg, human_distance, human_grasps_O
    from jfto_drake.grasp.cloud import mesh_points_normals
    from jfto_drake.grasp.negatives import KIND_HARD

    limit_threads(args.threads)
    task_dir, demos = load_task(args.task)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not 0.0 <= args.holdout < 1.0:
        raise JftoError(f"--holdout must be in [0, 1), got {args.holdout}")
    cfg = GraspModelCfg()
    if args.quick:
        cfg = replace(cfg, hidden=(32, 32), epochs=10, mining_rounds=0, gpg=GPGCfg(n_samples=100, max_samples=100))
    if args.epochs is not None:
        cfg = replace(cfg, epochs=args.epochs)
    if args.mu is not None:
        if not args.mu > 0:
            raise JftoError(f"--mu must be > 0, got {args.mu}")
        cfg = replace(cfg, gpg=replace(cfg.gpg, criteria=GraspCriteria(mu=args.mu)))
    # exact outward normals from the mesh when the set ships one (thin walls defeat estimation)
    P, N = demos.object_points_O, None
    if demos.object_mesh is not None:
        V, F = demos.object_mesh
        P, N = mesh_points_normals(V, F, max(5000, len(demos.object_points_O)), seed=args.seed)
    bar = tqdm(total=1, desc="grasp classifier", unit="epoch")

    def progress(done: int, total: int, info: dict) -> None:
        bar.total = total
        bar.n = done
        bar.set_postfix(loss=f"{info.get('loss', float('nan')):.4f}")
        bar.refresh()

    t0 = time.perf_counter()
    try:
        model = GraspModel.fit(P, seed=args.seed, progress=progress, config=cfg, holdout=args.holdout, normals_O=N)
    except ValueError as err:
        raise JftoError(f"grasp model of {task_dir.name}: {err}") from err
    fit_s = time.perf_counter() - t0
    bar.close()
    model.save(out)
    gres, ds, _, _ = model.training_data
    X_h = human_grasps_O(demos)
    summary = {"task": str(task_dir), "seed": args.seed, "fit_s": fit_s, "loadavg": list(os.getloadavg()),
               "mesh_normals": N is not None, **model.report}
    if len(X_h):
        summary["human_grasps"] = {
            "n": int(len(X_h)),
            "feasibility": model.feasibility(X_h).round(4).tolist(),
            "D_H_of_nearest_gpg_grasp": float(human_distance(gres.X_OG, X_h).min()) if len(gres.X_OG) else None,
        }
    (out / "train_grasp.json").write_text(json.dumps(summary, indent=2))
    if not args.no_figure:
        from jfto_drake.viz.grasp_figures import plot_grasps

        hard = ds.X_OG[(ds.kind == KIND_HARD) & (ds.labels < 0.5)]
        plot_grasps(out / "grasps.png", gres.points_O, gres.X_OG, hard, X_h if len(X_h) else None,
                    title=f"{task_dir.name}: {len(gres.X_OG)} GPG grasps")
    t = model.report.get("test")
    acc = (f", held-out recall {t['pos_recall']:.3f}, balanced acc. soft {t['soft_balanced_accuracy']:.3f} / "
           f"hard {t['hard_balanced_accuracy']:.3f}") if t else ""
    print(f"grasp model of {task_dir.name}: {len(gres.X_OG)} GPG grasps, fit {fit_s:.1f} s{acc}; written to {out}")
    return 0
