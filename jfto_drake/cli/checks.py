"""Checks the commands run before any training or solving: arguments, outputs, the task's files.

Each check raises :class:`jfto_drake.errors.JftoError` with the flag, the value and what
to do, so a run that cannot succeed ends within seconds, not after minutes of training.
The task check here is about its files and units: the set loads (poses are finite rigid
transforms in metres); reach is the task check's (``jfto_drake.data.check``).
"""
from __future__ import annotations

from pathlib import Path


from jfto_drake.errors import JftoError

def _positive_int(value, flag: str, minimum: int = 1, hint: str = "") -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise JftoError(f"{flag} must be an integer >= {minimum}, got {value!r}" + (f"; {hint}" if hint else ""))


def check_plan_args(args):
    """Validate ``jfto plan``'s arguments, output locations and task; returns (task_dir, DemoSet).

    Runs before torch, Drake or any model is loaded: integers in range, ``--out`` (and
    ``--cache``) writable, the task's files readable and in metres (``DemoSet.load``
    validates every field and flags values that look like millimetres). Whether the arm can
    follow the task is the task check's question (``jfto data check``; ``jfto plan`` runs its
    cheap part next and exits 3 when the task cannot be planned).
    """
    from jfto_drake.cli._common import load_task
    from jfto_drake.fileio import check_output_path

    _positive_int(args.waypoints, "--waypoints", 2, "the plan needs T + 1 >= 2 waypoints (default 33)")
    _positive_int(args.starts, "--starts", 1, "the number of initial guesses (default 4)")
    _positive_int(args.workers, "--workers", 1, "the number of local processes (default 1)")
    if args.iterations is not None and args.iterations < 1:  # the wording `jfto plan` has always used
        raise JftoError(f"--iterations must be a positive number of iterations, got {args.iterations}")
    _positive_int(args.seed, "--seed", 0, "seeds are non-negative integers")
    if args.parameterization == "bspline":
        from jfto_drake.planning.bspline import BsplineCfg

        _positive_int(args.control_points, "--control-points", BsplineCfg.order,
                      f"a B-spline of order {BsplineCfg.order} needs at least that many control points")
    check_output_path(args.out, flag="--out", kind="dir")
    if args.cache is not None:
        check_output_path(args.cache, flag="--cache", kind="dir")
    else:
        from jfto_drake.planning.cache_dir import default_cache_dir

        check_output_path(default_cache_dir(), flag="the model cache (set --cache or $JFTO_CACHE)", kind="dir")
    task_dir, demos = load_task(args.task)
    return Path(task_dir), demos
