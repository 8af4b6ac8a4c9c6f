"""Grasp benchmark: GPG count and time per object, feasibility (+ gradient) timing, accuracy.

    .venv/bin/python benchmarks/bench_grasp.py [--objects hammer cup ...] [--no-ycb]
                                               [--accuracy cup hammer ...] [--repeats 50] [--out PATH]
                                               [--gpg-threads N] [--gpg-target N] [--set FIELD=JSON ...]

* GPG (default config, mu = 0.5, seed 0) on every benchmark object of
  ``jfto_drake.data.objects`` (5000 surface points with the mesh's normals) and on the YCB
  meshes in ../shared/reference/ycb when present: distinct valid grasps, candidates the
  independent check rejected, seconds (wall and CPU; GPG's reference batches run on
  ``GPGCfg.threads`` threads, by default min(2, cores), recorded per row; sampling
  stops once ``target_grasps`` distinct grasps exist, 300 by default, ``--gpg-target 200``
  times the target count). Then the same objects from the
  cloud alone (normals estimated by ``grasp.cloud.outward_normals``; "cloud" rows).
* Feasibility + body-twist gradient (numpy fast path, ``GraspModel.feasibility_grad``)
  and the torch autograd path for 1 and 1024 poses, median of ``--repeats`` calls (the
  numpy path with the model's default ``threads``, min(2, cores), which splits batches of
  >= 256 poses into row blocks, and with ``threads = 1``). The
  model has the default architecture and encoding with random weights: the cost does
  not depend on the weights' values.
* ``--accuracy OBJ ...`` (``--accuracy all``: every benchmark object): fit the default
  GraspModel with 20 % of the GPG grasps held out and report the held-out table (recall,
  balanced accuracy and AUC against hard and soft negatives, and against the hard
  negatives of each scale c of ``hard_scales`` alone: c = 1 is Sigma_small itself), and the gradient-ascent
  check: held-out GPG grasps perturbed by eps ~ N(0, Sigma_small) that fail the
  independent check, 100 ascent steps on the logit (``refine.ascend_feasibility``),
  share ending valid (which test the failures fail), and the same with 3 restarts (the
  best, by logit, of 4 ascents per start: itself and 3 jittered at 0.3 Sigma_small), and each mining
  round's share of climbs that end valid. Slow: minutes per object (fit_s is recorded per row).
  ``--set mining_rounds=4 ...`` fits with those ``GraspModelCfg`` fields changed (JSON values).

One thread for torch and for BLAS (threadpoolctl; the model's row blocks and GPG's and
the check's chunks run on their own threads, one BLAS thread each). Timings depend on the machine's load:
os.getloadavg() is recorded next to every timing. Writes benchmarks/results/bench_grasp.json.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
YCB = ("YcbPowerDrill", "YcbMustardBottle", "YcbTomatoSoupCan", "YcbScissors")


def machine_info() -> dict:
    """Machine, versions and commit (``jfto_drake.provenance``) plus torch's thread count."""
    import torch

    from jfto_drake.provenance import run_info

    info = run_info()
    info["machine"]["torch_threads"] = torch.get_num_threads()
    return info

def _median_time(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def bench_feasibility(repeats: int) -> dict:
    import torch

    from jfto_drake import geometry as G
    from jfto_drake.geometry import lie_torch as GT
    from jfto_drake.grasp import GraspModel, GraspModelCfg
    from jfto_drake.grasp.encoding import EncodingCfg
    from jfto_drake.grasp.mlp import make_torch_mlp, torch_mlp_weights

    cfg = GraspModelCfg()
    enc = EncodingCfg(half_width=0.15, rotation=cfg.rotation, n_bands_pos=cfg.n_bands_pos, n_bands_rot=cfg.n_bands_rot)
    torch.manual_seed(0)
    model = GraspModel(enc, cfg.hidden, torch_mlp_weights(make_torch_mlp(enc.dim, cfg.hidden)))
    rng = np.random.default_rng(0)
    out = {"hidden": list(cfg.hidden), "encoding_dim": enc.dim}
    for n in (1, 1024):
        X = G.make_pose(G.random_rotations(n, rng), rng.normal(size=(n, 3)) * 0.05)
        Xt = torch.as_tensor(X)

        def torch_path():
            xi = torch.zeros(n, 6, dtype=torch.float64, requires_grad=True)
            f = model.feasibility_torch(Xt @ GT.se3_exp(xi))
            torch.autograd.grad(f.sum(), xi)

        model.threads = 1
        one_thread = 1e3 * _median_time(lambda: model.feasibility_grad(X), repeats)
        model.threads = min(2, os.cpu_count() or 1)
        out[f"n{n}"] = {
            "threads": model.threads,
            "numpy_value_and_grad_ms": 1e3 * _median_time(lambda: model.feasibility_grad(X), repeats),
            "numpy_value_and_grad_1_thread_ms": one_thread,
            "numpy_value_ms": 1e3 * _median_time(lambda: model.feasibility(X), repeats),
            "torch_autograd_value_and_grad_ms": 1e3 * _median_time(torch_path, max(5, repeats // 5)),
            "loadavg": os.getloadavg(),
        }
    return out


def bench_gpg(name: str, P: np.ndarray, N: np.ndarray | None, gripper, threads: int = 0, target: int = 0) -> dict:
    from jfto_drake.grasp import GPGCfg, sample_gpg

    cfg = GPGCfg()
    cfg = GPGCfg(**{**cfg.__dict__, **({"threads": threads} if threads else {}), **({"target_grasps": target} if target else {})})
    t, c = time.perf_counter(), time.process_time()
    res = sample_gpg(P, gripper, cfg, seed=0, normals_O=N)
    dt, dc = time.perf_counter() - t, time.process_time() - c
    ext = np.ptp(P, axis=0)
    return {"object": name, "normals": "mesh" if N is not None else "cloud", "n_grasps": int(len(res.X_OG)),
            "n_rejected_by_check": int(res.n_rejected_by_check), "seconds": dt, "cpu_seconds": dc,
            "threads": cfg.threads, "target_grasps": cfg.target_grasps,
            "extent_m": ext.round(4).tolist(), "loadavg": os.getloadavg()}


def ascent_check(model, gripper, seed: int = 11, steps: int = 100, restarts: int = 3) -> dict:
    """Share of failing Sigma_small perturbations of held-out GPG grasps that end valid, after
    one ascent each and after the best (by logit) of 1 + ``restarts`` jittered ascents."""
    from jfto_drake import geometry as G
    from jfto_drake.grasp import check_grasp
    from jfto_drake.grasp.negatives import KIND_POS
    from jfto_drake.grasp.refine import ascend_feasibility

    gres, ds, _, test = model.training_data
    X_pos = ds.X_OG[test & (ds.kind == KIND_POS)]
    cfg = model.report["sigma_small"]
    sig = np.array([cfg["sigma_t_m"]] * 3 + [cfg["sigma_r_rad"]] * 3)
    rng = np.random.default_rng(seed)
    X0 = G.perturb(X_pos, rng.standard_normal((len(X_pos), 6)) * sig)
    starts = X0[~check_grasp(X0, gres.points_O, gripper, normals_O=gres.normals_O).valid]
    X = ascend_feasibility(model, starts, steps=steps)
    res = check_grasp(X, gres.points_O, gripper, normals_O=gres.normals_O)
    ok = res.valid
    fails = {k: v for k, v in res.counts().items() if k != "valid" and v}
    return {"ascent_starts": int(len(starts)), "ascent_steps": steps,
            "ascent_valid_share": float(ok.mean()) if len(ok) else float("nan"),
            "ascent_failures_by_first_failed_test": fails,
            "ascent_failed_but_classified_feasible": int(np.sum(model.feasibility(X[~ok]) >= 0.5)),
            f"ascent_restarts{restarts}_valid_share": float(check_grasp(
                ascend_feasibility(model, starts, steps=steps, restarts=restarts), gres.points_O, gripper,
                normals_O=gres.normals_O).valid.mean()) if len(starts) else float("nan")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", nargs="*", default=None, help="benchmark objects (default: all)")
    ap.add_argument("--no-ycb", action="store_true")
    ap.add_argument("--accuracy", nargs="*", default=[], help="objects (benchmark or YCB names) to fit and score")
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--gpg-threads", type=int, default=0, help="GPGCfg.threads (0: its default, min(2, cores))")
    ap.add_argument("--gpg-target", type=int, default=0,
                    help="GPGCfg.target_grasps: reference batches stop once this many distinct grasps exist "
                         "(0: its default, 300; 200 is the target count)")
    ap.add_argument("--set", nargs="*", default=[], metavar="FIELD=JSON",
                    help="GraspModelCfg fields for the --accuracy fits, e.g. mining_rounds=3 (JSON values)")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_grasp.json"))
    args = ap.parse_args()

    import torch
    from threadpoolctl import threadpool_limits

    from jfto_drake.data.objects import OBJECT_NAMES, make_object
    from jfto_drake.grasp import GraspModel, GraspModelCfg, gripper_dims
    from jfto_drake.grasp.cloud import mesh_points_normals
    from jfto_drake.robot import Piper

    torch.set_num_threads(1)
    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        if key not in GraspModelCfg.__dataclass_fields__ or not value:
            ap.error(f"--set {item!r}: expected FIELD=JSON with FIELD one of {sorted(GraspModelCfg.__dataclass_fields__)}")
        overrides[key] = json.loads(value)
    fit_cfg = GraspModelCfg(**overrides)
    result = {"machine": machine_info(), "gpg": [], "accuracy": [], "grasp_config_overrides": overrides}
    with threadpool_limits(1):
        dims = gripper_dims(Piper().gripper)
        clouds = {}
        for name in args.objects if args.objects is not None else OBJECT_NAMES:
            clouds[name] = mesh_points_normals(*make_object(name), 5000, seed=0)
        ycb_dir = REPO.parent / "shared" / "reference" / "ycb"
        if not args.no_ycb and ycb_dir.is_dir():
            from jfto_drake._open3d import o3d

            for name in YCB:
                path = ycb_dir / name / "mesh.obj"
                if path.is_file():
                    m = o3d.io.read_triangle_mesh(str(path))
                    clouds[name] = mesh_points_normals(np.asarray(m.vertices), np.asarray(m.triangles), 5000, seed=0)
        runs = [(name, P, N) for name, (P, N) in clouds.items()] + [(name, P, None) for name, (P, _) in clouds.items()]
        for name, P, N in runs:
            r = bench_gpg(name, P, N, dims, args.gpg_threads, args.gpg_target)
            result["gpg"].append(r)
            print(f"GPG {name:16s} {r['normals']:5s} normals {r['n_grasps']:5d} grasps ({r['n_rejected_by_check']} rejected "
                  f"by the check) in {r['seconds']:.2f} s (CPU {r['cpu_seconds']:.2f} s, {r['threads']} threads, target {r['target_grasps']})   load {r['loadavg'][0]:.1f}", flush=True)
        result["feasibility"] = bench_feasibility(args.repeats)
        for n in (1, 1024):
            f = result["feasibility"][f"n{n}"]
            print(f"feasibility+grad {n:5d} poses: numpy {f['numpy_value_and_grad_ms']:.3f} ms ({f['threads']} threads; "
                  f"1 thread {f['numpy_value_and_grad_1_thread_ms']:.3f} ms), "
                  f"torch autograd {f['torch_autograd_value_and_grad_ms']:.3f} ms   load {f['loadavg'][0]:.1f}")
        for name in (OBJECT_NAMES if args.accuracy == ["all"] else args.accuracy):
            if name not in clouds:
                clouds[name] = mesh_points_normals(*make_object(name), 5000, seed=0)
            P, N = clouds[name]
            t, c = time.perf_counter(), time.process_time()
            model = GraspModel.fit(P, seed=0, gripper=dims, holdout=0.2, normals_O=N, config=fit_cfg)
            row = {"object": name, "fit_s": time.perf_counter() - t, "fit_cpu_s": time.process_time() - c,
                   "loadavg": os.getloadavg(), **model.report["test"],
                   "n_gpg": model.report["n_gpg"], "n_train": model.report["n_train"],
                   "mining_valid_share": model.report["mining_valid_share"], "stages_s": model.report["stages_s"],
                   **ascent_check(model, dims)}
            result["accuracy"].append(row)
            print(f"accuracy {name}: recall {row['pos_recall']:.3f}  soft bal.acc {row['soft_balanced_accuracy']:.3f} "
                  f"AUC {row['soft_auc']:.4f}  hard bal.acc {row['hard_balanced_accuracy']:.3f} AUC {row['hard_auc']:.4f}"
                  f"  ascent {row['ascent_valid_share']:.3f} of {row['ascent_starts']}  fit {row['fit_s']:.0f} s "
                  f"(CPU {row['fit_cpu_s']:.0f} s)  load {row['loadavg'][0]:.1f}", flush=True)
            print("    mining rounds, share of climbs ending valid: "
                  + " ".join(f"{v:.3f}" for v in row["mining_valid_share"]), flush=True)
            by_c = "; ".join(f"c = {k[6:-18]}: {row[k]:.3f} of {row['n_' + k[:-18]]}" for k in row
                             if k.startswith("hard_c") and k.endswith("_balanced_accuracy"))
            print(f"    hard balanced accuracy by scale (hard negatives at c^2 Sigma_small): {by_c}", flush=True)
            print(f"    ascent with 3 restarts (best logit of 4): {row['ascent_restarts3_valid_share']:.3f}; "
                  f"single-ascent failures {row['ascent_failures_by_first_failed_test']}, "
                  f"{row['ascent_failed_but_classified_feasible']} of them classified feasible", flush=True)
    result["machine"]["loadavg_end"] = os.getloadavg()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
