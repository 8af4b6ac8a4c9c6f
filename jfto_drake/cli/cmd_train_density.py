"""``jfto train density --task NAME_OR_DIR --out DIR``: fit the SE(3) flow density S_T.

Writes ``DIR/density.safetensors`` + ``DIR/density.json`` (load with
``FlowDensity.load(DIR)``), ``DIR/train_density.json`` (timings, losses, fast-vs-exact
agreement on the demonstrations, the smoothing chosen from the data) and the PNG figures ``density_samples.png`` and
``density_slices.png``.
"""
from __future__ import annotations

import argparse
import json
import time

QUICK = dict(hidden=32, n_layers=2, n_iters=100, batch_size=128, fast_hidden=16, fast_points=512, fast_iters=60,
             fast_steps=2, exact_steps=4, sample_steps=4)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", required=True, help="benchmark task name or demonstration-set directory")
    p.add_argument("--out", required=True, help="output directory for the checkpoint and figures")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--iters", type=int, default=None, help="flow-matching iterations (default: the config's)")
    p.add_argument("--quick", action="store_true", help="tiny model and short training (checks the pipeline; not a usable density)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")


def run(args) -> int:
    from pathlib import Path

    import numpy as np
    from tqdm import tqdm

    from jfto_drake.cli._common import limit_threads, load_task
    from jfto_drake.density import FlowDensity

    limit_threads(args.threads)
    task_dir, demos = load_task(args.task)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    options = dict(QUICK) if args.quick else {}
    if args.iters is not None:
        options["n_iters"] = args.iters
    bar = tqdm(total=1, desc="density", unit="it")

    def progress(done: int, total: int, info: dict) -> None:
        bar.total = total
        bar.n = done
        bar.set_postfix(stage=info.get("stage", ""), loss=f"{info.get('loss', float('nan')):.3f}")
        bar.refresh()

    t0 = time.perf_counter()
    density = FlowDensity.fit(demos, seed=args.seed, progress=progress, **options)
    fit_s = time.perf_counter() - t0
    bar.close()
    density.save(out)
    X = density_demos = np.asarray(demos.resample(density.config.n_phase))
    s = np.tile(demos.phase_grid(density.config.n_phase), X.shape[0])
    Xf = X.reshape(-1, 4, 4)
    lf, le = density.log_prob(Xf, s), density.log_prob(Xf, s, exact=True)
    summary = {
        "task": str(task_dir), "seed": args.seed, "fit_s": fit_s, "n_demos": len(demos),
        "config": {k: v for k, v in vars(density.config).items()},
        "mean_log_prob_demos_exact": float(le.mean()), "mean_log_prob_demos_fast": float(lf.mean()),
        "mean_abs_fast_minus_exact_demos": float(np.abs(lf - le).mean()),
        "final_flow_loss": density.info.get("flow_losses", [float("nan")])[-1],
        "distill_loss": density.info.get("distill_loss"),
        "smoothing": density.smoothing,
    }
    (out / "train_density.json").write_text(json.dumps(summary, indent=2))
    if not args.no_figures:
        from jfto_drake.viz.density_figures import plot_log_density_slices, plot_samples_vs_demos

        plot_samples_vs_demos(out / "density_samples.png", density, density_demos)
        plot_log_density_slices(out / "density_slices.png", density, density_demos)
    print(f"density of {task_dir.name}: fit {fit_s:.1f} s, mean log p on demos {le.mean():.2f} (exact) / "
          f"{lf.mean():.2f} (fast), written to {out}")
    return 0
