"""Is the flow density of metertape_multimodal bimodal? log p across the front/behind gap.

For the two demonstrations farthest apart mid-way (a "front" and a "behind" one), the
object poses ``(1 - w) p_a + w p_b`` (rotation of demo a) at a few phases, w from -0.2 to
1.2, under each density configuration: the quick models' density (``ModelCfg.quick``) and
the multimodality study's (``bench.MULTIMODAL_QUICK_DENSITY``). A density that sees two
modes has a dip between w = 0 and w = 1; a unimodal one peaks in between (mean-seeking,
like the distance objective). Exact (ODE) and fast (distilled) log p, fit time each.

    .venv/bin/python benchmarks/bench_multimodal_density.py [--out PATH]

Prints a table and writes ``benchmarks/results/bench_multimodal_density.json`` (machine,
load average, versions, git commit, the numbers). Fits train from scratch (no cache): about
35 s on the 2-core machine at load ~5.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--task", default="metertape_multimodal")
    ap.add_argument("--waypoints", type=int, default=17)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_multimodal_density.json"))
    args = ap.parse_args()

    from jfto_drake.cli._common import limit_threads

    limit_threads(1)
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.density import FlowDensity
    from jfto_drake.bench import harness as B
    from jfto_drake.task_models import ModelCfg
    from jfto_drake.provenance import run_info

    demos = DemoSet.load(resolve_task(args.task))
    D = demos.resample(args.waypoints)
    mid = D.shape[1] // 2
    dd = np.linalg.norm(D[:, None, mid, :3, 3] - D[None, :, mid, :3, 3], axis=-1)
    a, b = (int(i) for i in np.unravel_index(np.argmax(dd), dd.shape))
    ws = np.round(np.linspace(-0.2, 1.2, 15), 3)
    T1 = D.shape[1]
    ts = sorted({T1 // 4, (3 * T1) // 8, mid, (5 * T1) // 8, (3 * T1) // 4})
    out = {**run_info(), "task": args.task, "demo_pair": [a, b], "w": ws.tolist(), "configs": {}}
    for name, opts in (("quick", ModelCfg.quick().density), ("multimodal_study", B.MULTIMODAL_QUICK_DENSITY)):
        t0 = time.perf_counter()
        dens = FlowDensity.fit(demos, seed=0, **opts)
        fit_s = time.perf_counter() - t0
        rows = []
        for t in ts:
            s = t / (T1 - 1)
            X = np.repeat(D[a, t][None], len(ws), 0)
            X[:, :3, 3] = (1 - ws)[:, None] * D[a, t, :3, 3] + ws[:, None] * D[b, t, :3, 3]
            ph = np.full(len(ws), s)
            ex, fa = dens.log_prob(X, ph, exact=True), dens.log_prob(X, ph)
            i0, i1 = int(np.argmin(np.abs(ws))), int(np.argmin(np.abs(ws - 1)))
            inner = slice(i0 + 1, i1)
            rows.append({"phase": s, "exact": ex.tolist(), "fast": fa.tolist(),
                         # depth of the valley between the modes (<= 0: no valley, one mode in between)
                         "exact_dip": float(min(ex[i0], ex[i1]) - ex[inner].min()),
                         "fast_dip": float(min(fa[i0], fa[i1]) - fa[inner].min())})
        out["configs"][name] = {"options": opts, "fit_s": fit_s, "rows": rows}
        print(f"{name} {opts} fit {fit_s:.1f} s")
        for r in rows:
            print(f"  phase {r['phase']:.3f}  dip between the modes: exact {r['exact_dip']:+.1f}, "
                  f"fast {r['fast_dip']:+.1f} nats")
    from jfto_drake.provenance import machine_info

    out["loadavg_end"] = machine_info()["loadavg"]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out} (load {out['machine']['loadavg']} -> {out['loadavg_end']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
