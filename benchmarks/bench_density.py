"""Benchmark of the SE(3) flow density.

    .venv/bin/python benchmarks/bench_density.py [--task NAME_OR_DIR] [--threads 1] [--reps 200]

Measures: training time and peak memory of one task's density (a shipped task when
given, else a synthetic task of 12 demonstrations x 64 frames); fast log p + gradient
for 64 poses (numpy path, and torch autograd path); exact log p (and + gradient) for 64
poses at several RK4 step counts with the error against 32 steps; batches of 4096
poses; the fast-vs-exact agreement on demonstration-support poses. Prints and writes
``benchmarks/results/bench_density.json`` with machine, versions, commit and load.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))


def _median_time(fn, reps: int) -> tuple[float, float]:
    fn()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)), float(np.percentile(ts, 90))


def _machine() -> dict:
    """Machine, versions and commit (``jfto_drake.provenance``) plus torch's thread count."""
    import torch

    from jfto_drake.provenance import run_info

    info = run_info()
    info["machine"]["torch_threads"] = torch.get_num_threads()
    return info

def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default=None, help="benchmark task name or directory (default: synthetic 12 x 64)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_density.json"))
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from jfto_drake import geometry as G
    from jfto_drake.density import FlowDensity

    res = _machine()
    rng = np.random.default_rng(0)
    if args.task:
        from jfto_drake.data.demoset import DemoSet
        from jfto_drake.data.registry import resolve_task

        demos = DemoSet.load(resolve_task(args.task))
        X = demos.resample(64)
        res["task"] = args.task
    else:
        from _density_synth import demo_task

        X, _ = demo_task(rng)
        res["task"] = "synthetic 12 demos x 64 frames (tests/_density_synth.demo_task)"
    ph = np.linspace(0, 1, X.shape[1])
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t = time.perf_counter()
    m = FlowDensity.fit_arrays(X, ph, seed=0)
    res["train"] = {"fit_s": time.perf_counter() - t, "peak_rss_mb_before": rss0,
                    "peak_rss_mb_after": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                    "loadavg_after": os.getloadavg(), "n_demos": int(X.shape[0]), "n_frames": int(X.shape[1])}
    print("train", res["train"])

    Xs, ss = X.reshape(-1, 4, 4), np.tile(ph, X.shape[0])
    idx = rng.choice(len(Xs), 64, replace=False)
    X64 = G.perturb(Xs[idx], np.concatenate([rng.normal(size=(64, 3)) * 0.01, rng.normal(size=(64, 3)) * 0.05], 1))
    s64 = ss[idx]
    fast = {}
    fast["numpy_logp_grad_64_ms"] = [1e3 * v for v in _median_time(lambda: m.log_prob_and_grad(X64, s64), args.reps)]
    fast["numpy_logp_64_ms"] = [1e3 * v for v in _median_time(lambda: m.log_prob(X64, s64), args.reps)]
    Xt = torch.as_tensor(X64)

    def torch_fb():
        x = Xt.clone().requires_grad_(True)
        m.log_prob_torch(x, s64).sum().backward()

    fast["torch_logp_backward_64_ms"] = [1e3 * v for v in _median_time(torch_fb, args.reps // 2)]
    XB = torch.as_tensor(np.repeat(X64[None], 16, 0)[:, :64].reshape(16, 64, 4, 4))

    def torch_batch():
        x = XB.clone().requires_grad_(True)
        m.log_prob_torch(x, np.broadcast_to(s64, (16, 64))).sum().backward()

    fast["torch_logp_backward_16x64_ms"] = [1e3 * v for v in _median_time(torch_batch, 20)]
    X4k = G.perturb(Xs[rng.integers(0, len(Xs), 4096)], rng.normal(size=(4096, 6)) * 0.02)
    s4k = rng.random(4096)
    fast["numpy_logp_grad_4096_ms"] = [1e3 * v for v in _median_time(lambda: m.log_prob_and_grad(X4k, s4k), 10)]
    res["fast"] = fast
    print("fast [median, p90] ms", fast)

    exact = {}
    ref = m.log_prob(X64, s64, exact=True, n_steps=32)
    for steps in (2, 4, 8, 16):
        tm = _median_time(lambda: m.log_prob(X64, s64, exact=True, n_steps=steps), 5)
        err = float(np.abs(m.log_prob(X64, s64, exact=True, n_steps=steps) - ref).max())
        exact[f"steps_{steps}"] = {"logp_64_ms": 1e3 * tm[0], "max_abs_err_vs_32_steps": err,
                                   "network_passes": 4 * steps}
    steps = m.config.exact_steps
    exact[f"steps_{steps}"]["logp_grad_64_ms"] = 1e3 * _median_time(lambda: m.log_prob_and_grad(X64, s64, exact=True), 5)[0]
    exact[f"steps_{steps}"]["logp_4096_ms"] = 1e3 * _median_time(lambda: m.log_prob(X4k, s4k, exact=True), 2)[0]
    res["exact"] = exact
    print("exact", exact)

    lf, gf = m.log_prob_and_grad(X64, s64)
    le, ge = m.log_prob_and_grad(X64, s64, exact=True)
    cos = (gf * ge).sum(1) / (np.linalg.norm(gf, axis=1) * np.linalg.norm(ge, axis=1))
    res["fast_vs_exact_64_support"] = {"mean_abs_nats": float(np.abs(lf - le).mean()), "grad_cos_mean": float(cos.mean())}
    # checks 3 and 4 on this task (same protocol as tests/test_density_checks.py)
    from _density_synth import displaced
    from jfto_drake.density.refine import ascend_log_prob

    n = 200
    i_ph, i_d = rng.integers(0, len(ph), n), rng.integers(0, X.shape[0], n)
    idx = rng.choice(len(Xs), 400, replace=False)
    Xp = G.perturb(Xs[idx], np.concatenate([rng.normal(size=(400, 3)) * 0.01, rng.normal(size=(400, 3)) * 0.05], 1))
    lf, gf = m.log_prob_and_grad(Xp, ss[idx])
    le, ge = m.log_prob_and_grad(Xp, ss[idx], exact=True)
    cos = (gf * ge).sum(1) / (np.linalg.norm(gf, axis=1) * np.linalg.norm(ge, axis=1))
    Xfar = displaced(rng, Xs[idx])
    ff, fe = m.log_prob(Xfar, ss[idx]), m.log_prob(Xfar, ss[idx], exact=True)
    Xf, _ = ascend_log_prob(m, displaced(rng, X[i_d, i_ph]), ph[i_ph])
    demos_at = X[:, i_ph]  # (n_demos, n, 4, 4)
    dt = np.linalg.norm(demos_at[..., :3, 3] - Xf[None, :, :3, 3], axis=-1)
    da = G.rotation_angle(demos_at[..., :3, :3], Xf[None, :, :3, :3])
    res["task_checks"] = {
        "check4_support_mean_abs_nats": float(np.abs(lf - le).mean()), "check4_grad_cos_mean": float(cos.mean()),
        "check4_grad_cos_p5": float(np.percentile(cos, 5)), "check4_far_frac_fast_above_exact": float((ff > fe).mean()),
        "check4_far_max_fast_minus_exact": float((ff - fe).max()),
        "check3_frac_within_2cm_10deg": float(((dt <= 0.02) & (da <= np.deg2rad(10))).any(0).mean()),
    }
    print("task checks", res["task_checks"])
    res["loadavg_end"] = os.getloadavg()
    print("fast vs exact", res["fast_vs_exact_64_support"], "loadavg", res["loadavg_end"])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    print("wrote", out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
