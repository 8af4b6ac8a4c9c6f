"""``jfto data generate|record|extract|show``: the benchmark tasks and the video-to-trajectory pipeline."""
from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

from jfto_drake.errors import JftoError


def register(sub) -> None:
    p = sub.add_parser("data", help="generate, record, extract and show demonstration sets")
    dsub = p.add_subparsers(dest="data_command", metavar="SUBCOMMAND")

    g = dsub.add_parser("generate", help="regenerate benchmark tasks deterministically")
    g.add_argument("--task", default="all", help="task name or 'all' (default)")
    g.add_argument("--out", required=True, help="output directory (one sub-directory per task)")
    g.add_argument("--seed", type=int, default=0)
    g.set_defaults(func=run_generate)

    r = dsub.add_parser("record", help="render a demonstration with two RGB-D cameras and a hand")
    r.add_argument("--task", required=True, help="benchmark task name (its scene is rendered)")
    r.add_argument("--demos", default=None, help="demonstration-set directory (default: the shipped task)")
    r.add_argument("--demo", type=int, default=0, help="index of the demonstration to render")
    r.add_argument("--frames", type=int, default=None, help="record this many frames, evenly spaced (default all)")
    r.add_argument("--start", type=int, default=None, help="with --frames: consecutive frames from this one")
    r.add_argument("--pointmaps", action="store_true", help="also write DUSt3R-style up-to-scale point maps")
    r.add_argument("--sam2", action="store_true", help="also write SAM2-layout mask PNGs")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", required=True)
    r.set_defaults(func=run_record)

    e = dsub.add_parser("extract", help="recording directories -> a demonstration set")
    e.add_argument("recordings", nargs="+", help="one or more directories written by `jfto data record`")
    e.add_argument("--out", required=True, help="demonstration-set directory to write")
    e.add_argument("--masks", choices=("auto", "labels", "sam2"), default="auto")
    e.add_argument("--depth", action="store_true", help="use depth images even when point maps exist")
    e.add_argument("--evaluate", action="store_true", help="compare with the recording's ground truth")
    e.set_defaults(func=run_extract)

    s = dsub.add_parser("show", help="write a PNG figure of a task or demonstration set")
    s.add_argument("--task", required=True, help="benchmark task name or demonstration-set directory")
    s.add_argument("--out", required=True, help="PNG path")
    s.set_defaults(func=run_show)
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])


def _check_out(out) -> None:
    """JftoError now, not after the work, when ``--out`` cannot be written."""
    from jfto_drake.fileio import check_output_path

    check_output_path(out, flag="--out", kind="dir")


def _bar(desc: str):
    from tqdm import tqdm

    bar = tqdm(total=0, desc=desc, file=sys.stderr, leave=False)

    def progress(done, total, info):
        bar.total = total
        bar.n = done
        bar.refresh()

    return bar, progress


def run_generate(args) -> int:
    from jfto_drake.data.registry import TASK_NAMES
    from jfto_drake.data.tasks import generate

    _check_out(args.out)
    tasks = list(TASK_NAMES) if args.task == "all" else [args.task]
    for t in tasks:
        if t not in TASK_NAMES:
            raise JftoError(f"unknown task {t!r}; known tasks: {', '.join(TASK_NAMES)} (or 'all')")
    bar, prog = _bar("generate")
    names = generate(args.out, tasks, seed=args.seed, progress=prog)
    bar.close()
    for n in names:
        print(f"wrote {args.out}/{n}")
    return 0


def run_record(args) -> int:
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import TASK_NAMES, resolve_task
    from jfto_drake.perception.record import record_demo

    _check_out(args.out)
    if args.task not in TASK_NAMES:
        raise JftoError(f"unknown task {args.task!r}; known tasks: {', '.join(TASK_NAMES)}")
    demos = DemoSet.load(resolve_task(args.demos or args.task))
    bar, prog = _bar("record")
    out = record_demo(demos, args.task, args.out, args.demo, n_frames=args.frames, start=args.start,
                      pointmaps=args.pointmaps,
                      sam2_masks=args.sam2, seed=args.seed, progress=prog)
    bar.close()
    print(f"wrote {out}")
    return 0


def run_extract(args) -> int:
    import numpy as np

    from jfto_drake.perception.extract import ExtractConfig, ExtractionWarning, extract_demoset, pose_errors
    from jfto_drake.perception.recording import Recording

    _check_out(args.out)
    cfg = ExtractConfig(mask_source=args.masks, use_pointmaps=False if args.depth else None)
    bar, prog = _bar("extract")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ExtractionWarning)
        ds, results = extract_demoset(args.recordings, args.out, cfg, progress=prog)
    bar.close()
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    print(f"wrote {args.out} ({len(ds)} demonstration(s), {len(ds.scene_points_W)} background points)")
    if args.evaluate:
        rows = []
        for rd, r in zip(args.recordings, results):
            gt = Recording.open(rd).ground_truth()
            e = pose_errors(r.X_WO, gt["X_WO"])
            e["recording"] = str(rd)
            e["extract_s"] = round(r.timing_s["total_s"], 2)
            if not np.isnan(gt.get("pointmap_scale", np.nan)):
                e["pointmap_scale_true"] = float(gt["pointmap_scale"])
                e["pointmap_scale_est_median"] = float(np.nanmedian(r.scales))
            rows.append(e)
        print(json.dumps(rows, indent=1))
    return 0


def run_show(args) -> int:
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.fileio import check_output_path
    from jfto_drake.viz.task_figure import write_task_figure

    check_output_path(args.out, flag="--out", kind="file")
    if Path(args.out).suffix.lower() != ".png":
        raise JftoError(f"--out {args.out}: the figure is a PNG; give a path ending in .png")
    try:
        d = resolve_task(args.task)
    except FileNotFoundError as err:
        raise JftoError(str(err)) from None
    out = write_task_figure(DemoSet.load(d), args.out)
    print(f"wrote {out}")
    return 0
