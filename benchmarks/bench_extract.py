"""Record -> extract round trip on every benchmark task: accuracy table and extraction time.

Run:  .venv/bin/python benchmarks/bench_extract.py [--tasks hammer cup ...] [--frames 0]
                                                  [--timing-frames 100] [--out benchmarks/results]

For each task, demonstration 0 of the shipped set is rendered with two RGB-D cameras
(``record_demo``, every frame at its native 12-18 fps unless ``--frames``), extracted (``extract_recording``)
and compared with the rendered ground truth (``pose_errors``). The timing run records
``--timing-frames`` frames of one task (demonstration with the most frames, re-sampled)
and times extraction alone. Writes ``<out>/bench_extract.json`` and prints a table.
Timings depend on machine load: loadavg is recorded beside them.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def machine() -> dict:
    """Machine, versions and commit (``jfto_drake.provenance``) plus torch's thread count."""
    import torch

    from jfto_drake.provenance import run_info

    info = run_info()
    info["machine"]["torch_threads"] = torch.get_num_threads()
    return info

def main(argv=None) -> int:
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import TASK_NAMES, resolve_task
    from jfto_drake.perception.extract import extract_recording, pose_errors
    from jfto_drake.perception.record import record_demo
    from jfto_drake.perception.recording import Recording

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="*", default=list(TASK_NAMES))
    ap.add_argument("--frames", type=int, default=0, help="frames per task, evenly spaced (0: all, native rate)")
    ap.add_argument("--timing-frames", type=int, default=100)
    ap.add_argument("--timing-task", default="cup")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for task in args.tasks:
            ds = DemoSet.load(resolve_task(task))
            rec = Path(tmp) / task
            t0 = time.perf_counter()
            record_demo(ds, task, rec, 0, n_frames=args.frames or None)
            t_rec = time.perf_counter() - t0
            r = extract_recording(rec)
            e = pose_errors(r.X_WO, Recording.open(rec).ground_truth()["X_WO"])
            e.update({"task": task, "record_s": round(t_rec, 2), "extract_s": round(r.timing_s["total_s"], 2),
                      "usable_frames": int(r.usable.sum()), "loadavg": list(os.getloadavg()),
                      "extract_s_per_100_frames": round(100.0 * r.timing_s["total_s"] / max(e["frames"], 1), 2)})
            rows.append(e)
            print(f"{task:22s} pos mean {1e3 * e['mean_pos_m']:5.2f} mm max {1e3 * e['max_pos_m']:5.2f} mm | "
                  f"rot mean {e['mean_rot_deg']:5.2f} deg max {e['max_rot_deg']:5.2f} | growth {e['growth_ratio']:.2f} | "
                  f"usable {e['usable_frames']}/{e['frames']} | extract {e['extract_s']} s "
                  f"({e['extract_s_per_100_frames']} s / 100 frames)", flush=True)
        timing = None
        if args.timing_frames:
            ds = DemoSet.load(resolve_task(args.timing_task))
            i = int(np.argmax([d.n_frames for d in ds]))
            rec = Path(tmp) / "timing"
            record_demo(ds, args.timing_task, rec, i, n_frames=args.timing_frames)
            n = Recording.open(rec).n_frames
            la0 = list(os.getloadavg())
            t0 = time.perf_counter()
            r = extract_recording(rec)
            dt = time.perf_counter() - t0
            e = pose_errors(r.X_WO, Recording.open(rec).ground_truth()["X_WO"])
            timing = {"task": args.timing_task, "demo": i, "frames": n, "extract_s": round(dt, 2),
                      "stages_s": {k: round(float(v), 2) for k, v in r.timing_s.items()},
                      "loadavg_before": la0, "loadavg_after": list(os.getloadavg()), "accuracy": e}
            print(f"timing: {n} frames of {args.timing_task} extracted in {dt:.1f} s (loadavg {la0}) "
                  f"pos mean {1e3 * e['mean_pos_m']:.2f} mm, rot mean {e['mean_rot_deg']:.2f} deg")
    res = {"machine": machine(), "frames_per_task": args.frames, "tasks": rows, "timing": timing}
    (out / "bench_extract.json").write_text(json.dumps(res, indent=1))
    print(f"wrote {out / 'bench_extract.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
