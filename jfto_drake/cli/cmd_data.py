"""``jfto data generate|record|extract|show|check``: the benchmark tasks, the video-to-trajectory
pipeline, and the check of a task before any training."""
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

    c = dsub.add_parser("check", help="check a task before training: units, frames, reach, grasps, contacts",
                        description="Check a demonstration set in seconds, before any training: units, frame "
                        "conventions, the arm's reach over the object path, whether some gripper pose follows each "
                        "demonstration (the phases that fail and why: reach, wrist, collision with the scene), the "
                        "put-down and contact phases found in the demonstrations, and the object's size against "
                        "the gripper. Prints a report and writes a figure. Exit status: 0 when the task can be "
                        "planned, 3 when it cannot, 2 for bad input.")
    c.add_argument("--task", required=True, help="benchmark task name or demonstration-set directory")
    c.add_argument("--out", default=None, help="figure path (PNG; default check.png in the current directory)")
    c.add_argument("--json", default=None, metavar="PATH", help="also write the report as JSON")
    c.add_argument("--cheap", action="store_true",
                   help="geometric part only (no IK; what `jfto plan` runs before training)")
    c.add_argument("--no-gpg", action="store_true", help="try the human grasps only (no GPG sampling)")
    c.set_defaults(func=run_check)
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

    from jfto_drake.perception.extract import ExtractCfg, ExtractionWarning, extract_demoset, pose_errors
    from jfto_drake.perception.recording import Recording

    _check_out(args.out)
    cfg = ExtractCfg(mask_source=args.masks, use_pointmaps=False if args.depth else None)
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


#: exit status of ``jfto data check`` (and of ``jfto plan`` stopped by it) when the task cannot be planned
EXIT_CANNOT_PLAN = 3


def run_check(args) -> int:
    from jfto_drake.cli._common import limit_threads, load_task
    from jfto_drake.data.check import check_task, write_check_figure

    limit_threads(1)
    _, demos = load_task(args.task)
    rep = check_task(demos, cheap=args.cheap, use_gpg=not args.no_gpg)
    rep.task = str(args.task)
    for line in rep.lines():
        print(line)
    out = write_check_figure(rep, demos, args.out or "check.png")
    print(f"wrote {out}")
    if args.json:
        from pathlib import Path

        Path(args.json).write_text(json.dumps(rep.to_dict(), indent=1))
        print(f"wrote {args.json}")
    return 0 if rep.plannable else EXIT_CANNOT_PLAN


def precheck(task, out_dir=None) -> int | None:
    """The cheap part of ``jfto data check`` before any training (about a second): ``None`` when
    the task can be planned, else prints the report (and writes ``out_dir/check.png``) and returns
    :data:`EXIT_CANNOT_PLAN`, for ``jfto plan`` to stop with."""
    import time

    from jfto_drake.cli._common import load_task
    from jfto_drake.data.check import check_task, write_check_figure

    t0 = time.perf_counter()
    _, demos = load_task(task)
    rep = check_task(demos, cheap=True)
    if rep.plannable:
        print(f"[{time.perf_counter() - t0:5.1f} s] checked the task (reach, units, frames, contacts): can be planned"
              + "".join(f"\n  {f.line()}" for f in rep.findings if f.level == "warning"), file=sys.stderr)
        return None
    rep.task = str(task)
    print("\n".join(rep.lines()))
    if out_dir is not None:
        from pathlib import Path

        print(f"wrote {write_check_figure(rep, demos, Path(out_dir) / 'check.png')}")
    print(f"stopped before training ({time.perf_counter() - t0:.1f} s): the task cannot be planned; "
          f"`jfto data check --task {task}` gives the full diagnosis")
    return EXIT_CANNOT_PLAN
