"""Learned distance field: accuracy against the exact field and training time per scene.

    .venv/bin/python benchmarks/bench_learned_field.py [--tasks hammer cup ...] [--steps N]
                                                       [--threads 1] [--seeds 0 1 2] [--out PATH]
                                                       [--config '{"fine_storage": "hash"}']

For every benchmark task (its shipped ``scene_points.ply``): train
:class:`LearnedDistanceField` (default config unless ``--steps``) and compare it with
:class:`ExactDistanceField` (the ground truth) on fresh random points, drawn with a
generator independent of the training seed (the bench's ``field_accuracy``, the same
sampling as ``bench_collision.py``):

* workspace: 20000 points uniform in the cloud's box grown by 0.3 m, above the floor;
* near surfaces: surface points + N(0, 2 cm), kept where |d_exact| < 5 cm;
* clearance band: the same points where 1.5 cm < d_exact < 5 cm;
* the time of ``distance_torch`` + backward on 10000 points (float64, the planner's path).

Targets: workspace max error < 1 cm, near-surface max error < 3 mm, on every
scene. The max of 20000 samples is a noisy tail, so judge a configuration by the max over
several ``--seeds``; the script ends with a markdown table (one row per scene and seed)
and a summary (whether every row meets both targets).

Also measured, per scene: the jumps of the exact field itself (``label_jumps``): pairs of
near-surface points 0.5 mm apart whose exact distances differ by more than the 0.5 mm a
1-Lipschitz field allows. (The field used to be a nearest-sample distance signed by the
height map, which jumped by up to 6.9 mm; it is now the exact signed distance to the
height-map solid, so ``max_jump`` is 0.5 mm, the step itself.) And where the largest
errors lie (``worst_points``: inside the solid or not, near a kink of the exact field,
near the workspace box's faces).
Writes ``benchmarks/results/bench_learned_field.json`` with machine info; training
times depend on the machine's load (os.getloadavg() is recorded beside each).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_collision import field_accuracy, machine_info, median_ms  # noqa: E402


def label_jumps(exact, rng: np.random.Generator, n: int = 200000, h: float = 5e-4) -> dict:  # noqa: ANN001
    """Discontinuities of the exact field near surfaces (|d| < 5 cm), m."""
    p = exact.surface_W[rng.integers(0, len(exact.surface_W), n)] + rng.normal(scale=0.02, size=(n, 3))
    p = p[p[:, 2] > exact.solid.floor_z + h]
    u = rng.normal(size=p.shape)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    d1, d2 = exact.distance(p), exact.distance(p + h * u)
    m = np.abs(d1) < 0.05
    excess = np.abs(d1 - d2)[m] - h
    return {"pairs": int(m.sum()), "step_m": h, "max_jump_m": float(excess.max() + h),
            "frac_pairs_jump_gt_2mm": float(np.mean(excess > 0.002)),
            "frac_pairs_jump_gt_4mm": float(np.mean(excess > 0.004)),
            "lower_bound_near_max_error_m": float(max(0.0, excess.max() / 2))}


def large_errors_at_jumps(field, exact, rng: np.random.Generator, n: int = 20000, thresh: float = 0.003,  # noqa: ANN001
                          h: float = 0.002) -> dict:
    """Near-surface points where the learned field is off by more than ``thresh`` (m): how
    many have a jump of the exact field (> 1 mm beyond Lipschitz) within ``h`` (m) along
    one of 26 probe directions, i.e. sit at a discontinuity of the labels."""
    p = exact.surface_W[rng.integers(0, len(exact.surface_W), n)] + rng.normal(scale=0.02, size=(n, 3))
    p = p[p[:, 2] > exact.solid.floor_z + h]
    d = exact.distance(p)
    p, d = p[np.abs(d) < 0.05], d[np.abs(d) < 0.05]
    bad = np.abs(field.distance(p) - d) > thresh
    dirs = np.array([[a, b, c] for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)], float)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pb, db = p[bad], d[bad]
    jump = np.zeros(len(pb))
    for u in dirs:
        for s in (0.5, 1.0):
            jump = np.maximum(jump, np.abs(exact.distance(pb + s * h * u) - db) - s * h)
    return {"points": int(len(p)), "error_gt_thresh": int(bad.sum()), "thresh_m": thresh,
            "of_which_at_label_jump_gt_1mm": int(np.sum(jump > 0.001))}


def worst_points(field, exact, rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, n: int = 20000,  # noqa: ANN001
                 k: int = 10) -> dict:
    """Where the largest errors are: the ``k`` worst of the workspace and near-surface samples
    (the same draws as ``field_accuracy``) with their exact distance, whether they lie inside
    the solid, their distance to the workspace box's faces, and whether the exact field has a
    kink (its gradient turns by more than 30 deg) within 5 mm (a medial axis or a concave edge,
    which a smooth model rounds off)."""
    ws = rng.uniform(lo, hi, size=(n, 3))
    near = exact.surface_W[rng.integers(0, len(exact.surface_W), n)] + rng.normal(scale=0.02, size=(n, 3))
    near = near[near[:, 2] > lo[2]]
    near = near[np.abs(exact.distance(near)) < 0.05]
    dirs = np.array([[a, b, c] for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)], float)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    out = {}
    for name, P in (("workspace", ws), ("near_surface", near)):
        de = exact.distance(P)
        err = np.abs(field.distance(P) - de)
        idx = np.argsort(-err)[:k]
        g0 = exact.gradient(P[idx])
        kink = np.zeros(len(idx), bool)
        for u in dirs:
            kink |= np.einsum("ij,ij->i", exact.gradient(P[idx] + 0.005 * u), g0) < np.cos(np.deg2rad(30))
        out[name] = [{"p_W": P[i].round(4).tolist(), "d_exact_m": float(de[i]), "error_m": float(err[i]),
                      "inside_solid": bool(exact.solid.inside(P[i:i + 1])[0]),
                      "to_box_face_m": float(min((P[i] - lo).min(), (hi - P[i]).min())),
                      "kink_within_5mm": bool(kb)} for i, kb in zip(idx, kink)]
        out[name + "_summary"] = {"of_worst": len(idx), "inside_solid": int(sum(r["inside_solid"] for r in out[name])),
                                  "kink_within_5mm": int(kink.sum()),
                                  "within_2cm_of_box_face": int(sum(r["to_box_face_m"] < 0.02 for r in out[name]))}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="*", default=None, help="benchmark tasks (default: all)")
    ap.add_argument("--steps", type=int, default=None, help="training steps (default: the config's)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0],
                    help="training seeds (each scene is trained once per seed; the table gives the max over seeds)")
    ap.add_argument("--config", default=None, help="JSON of LearnedFieldCfg overrides, e.g. '{\"steps\": 2000}'")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_learned_field.json"))
    args = ap.parse_args()

    import torch

    torch.set_num_threads(args.threads)
    from jfto_drake.collision import ExactDistanceField
    from jfto_drake.collision.learned import LearnedDistanceField, LearnedFieldCfg
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import TASK_NAMES, resolve_task

    over = json.loads(args.config) if args.config else {}
    if args.steps is not None:
        over["steps"] = args.steps
    cfg = LearnedFieldCfg(**over)
    out = {"machine": machine_info(), "config": asdict(cfg), "seeds": args.seeds, "tasks": {}, "table": []}
    for task in args.tasks or list(TASK_NAMES):
        scene = DemoSet.load(resolve_task(task)).scene_points_W
        exact = ExactDistanceField(scene)
        out["tasks"][task] = {}
        for seed in args.seeds:
            t, c = time.perf_counter(), time.process_time()
            field = LearnedDistanceField.fit(scene, seed=seed, config=cfg, exact=exact)
            rec = {"scene_points": int(len(scene)), "train_wall_s": time.perf_counter() - t,
                   "train_cpu_s": time.process_time() - c, "train_loadavg": os.getloadavg(),
                   "stored_nodes": field.net.grid.rows(), "level_kinds": field.net.grid.kinds}
            rec["accuracy"] = field_accuracy(field, exact, np.random.default_rng(12345))
            q = torch.tensor(np.random.default_rng(1).uniform(field.net.lo_W, field.net.hi_W, (10000, 3)),
                             requires_grad=True)

            def query() -> None:
                q.grad = None
                field.distance_torch(q).sum().backward()

            rec["distance_torch_and_grad_10000_points_ms"] = median_ms(query, reps=10)
            rec["query_loadavg"] = os.getloadavg()
            # the workspace points of field_accuracy (same generator, drawn first), split by the
            # exact sign: free space (what the planner's clearance needs) and inside the solid
            lo, hi = scene.min(axis=0) - 0.3, scene.max(axis=0) + 0.3
            lo[2] = max(lo[2], exact.solid.floor_z)
            ws = np.random.default_rng(12345).uniform(lo, hi, size=(20000, 3))
            de = exact.distance(ws)
            err = np.abs(field.distance(ws) - de)
            rec["workspace_split"] = {
                "free_space": {"n": int(np.sum(de > 0)), "max_m": float(err[de > 0].max()),
                               "p99_m": float(np.quantile(err[de > 0], 0.99))},
                "inside_solid": {"n": int(np.sum(de <= 0)), "max_m": float(err[de <= 0].max()),
                                 "p99_m": float(np.quantile(err[de <= 0], 0.99))}}
            # near surfaces, split at the table top z = 0 (W): above it is where the robot works;
            # below it are only the solid's unseen side walls (table edges, camera-shadow borders)
            rng_n = np.random.default_rng(12345)
            rng_n.uniform(lo, hi, size=(20000, 3))  # field_accuracy's workspace draw comes first
            near = exact.surface_W[rng_n.integers(0, len(exact.surface_W), 20000)] + rng_n.normal(scale=0.02, size=(20000, 3))
            near = near[near[:, 2] > lo[2]]
            dn = exact.distance(near)
            near, dn = near[np.abs(dn) < 0.05], dn[np.abs(dn) < 0.05]
            en = np.abs(field.distance(near) - dn)
            up = near[:, 2] >= 0.0
            rec["near_surface_split"] = {
                name: {"n": int(m.sum()), "max_m": float(en[m].max()), "p99_m": float(np.quantile(en[m], 0.99)),
                       "mean_m": float(en[m].mean())} for name, m in (("above_table_top", up), ("below_table_top", ~up))}
            rec["label_jumps"] = label_jumps(exact, np.random.default_rng(777))
            rec["near_errors_gt_3mm"] = large_errors_at_jumps(field, exact, np.random.default_rng(12345))
            rec["worst_points"] = worst_points(field, exact, np.random.default_rng(12345), lo, hi)
            acc = rec["accuracy"]
            rec["meets_targets"] = {"workspace_max_lt_1cm": acc["workspace"]["max_m"] < 0.01,
                                    "near_surface_max_lt_3mm": acc["near_surface"]["max_m"] < 0.003}
            out["tasks"][task][str(seed)] = rec
            row = {k: {kk: round(1e3 * vv, 2) for kk, vv in v.items()} for k, v in acc.items()}
            out["table"].append({"task": task, "seed": seed, "ws_max_mm": row["workspace"]["max_m"],
                                 "ws_p99_mm": row["workspace"]["p99_m"], "near_max_mm": row["near_surface"]["max_m"],
                                 "near_p99_mm": row["near_surface"]["p99_m"], "near_mean_mm": row["near_surface"]["mean_m"],
                                 "train_cpu_s": round(rec["train_cpu_s"], 1), "train_load": round(rec["train_loadavg"][0], 1),
                                 "query_cpu_ms": round(rec["distance_torch_and_grad_10000_points_ms"]["cpu_ms"], 1)})
            print(f"{task} seed {seed}: train {rec['train_wall_s']:.1f} s wall ({rec['train_cpu_s']:.1f} s cpu, "
                  f"load {rec['train_loadavg'][0]:.2f}); errors in mm: {json.dumps(row)}; exact-field max jump "
                  f"{1e3 * rec['label_jumps']['max_jump_m']:.2f} mm; near errors > 3 mm: "
                  f"{json.dumps(rec['near_errors_gt_3mm'])}; workspace split {json.dumps(rec['workspace_split'])}; "
                  f"query {json.dumps(rec['distance_torch_and_grad_10000_points_ms'])}; worst 10: "
                  f"{json.dumps(rec['worst_points']['workspace_summary'])} / {json.dumps(rec['worst_points']['near_surface_summary'])}; "
                  f"near split {json.dumps(rec['near_surface_split'])}",
                  flush=True)
    out["machine"]["loadavg_end"] = os.getloadavg()
    print("\n| task | seed | ws max | ws p99 | near max | near p99 | near mean (mm) | train CPU s (load) | query CPU ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in out["table"]:
        print(f"| {r['task']} | {r['seed']} | {r['ws_max_mm']:.2f} | {r['ws_p99_mm']:.2f} | {r['near_max_mm']:.2f} | "
              f"{r['near_p99_mm']:.2f} | {r['near_mean_mm']:.2f} | {r['train_cpu_s']:.1f} ({r['train_load']:.1f}) | "
              f"{r['query_cpu_ms']:.1f} |")
    tb = out["table"]
    recs = [r for per_seed in out["tasks"].values() for r in per_seed.values()]  # unrounded, not the table's
    out["summary"] = {"all_ws_max_lt_1cm": all(r["meets_targets"]["workspace_max_lt_1cm"] for r in recs),
                      "all_near_max_lt_3mm": all(r["meets_targets"]["near_surface_max_lt_3mm"] for r in recs),
                      "ws_max_mm_range": [min(r["ws_max_mm"] for r in tb), max(r["ws_max_mm"] for r in tb)],
                      "near_max_mm_range": [min(r["near_max_mm"] for r in tb), max(r["near_max_mm"] for r in tb)]}
    print(json.dumps(out["summary"]))
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2, default=float))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
