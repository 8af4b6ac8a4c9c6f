"""Checks the commands run before any training or solving: arguments, outputs, the task's files.

Each check raises :class:`jfto_drake.errors.JftoError` with the flag, the value and what
to do, so a run that cannot succeed ends within seconds, not after minutes of training.
The task check here is about its files, units and reach: the set loads (poses are
finite rigid transforms in metres), and some frame of some demonstration lies within a
bound of the arm's reach read from ``models/piper/piper.urdf`` (no Drake, no IK). Which
phases the arm reaches exactly is found later by the planner's IK starts.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from jfto_drake.errors import JftoError

#: Added to the reach bound: the fingers' half opening and the slack of the bound (m).
REACH_MARGIN_M = 0.05


def _positive_int(value, flag: str, minimum: int = 1, hint: str = "") -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise JftoError(f"{flag} must be an integer >= {minimum}, got {value!r}" + (f"; {hint}" if hint else ""))


def check_plan_args(args):
    """Validate ``jfto plan``'s arguments, output locations and task; returns (task_dir, DemoSet).

    Runs before torch, Drake or any model is loaded: integers in range, ``--out`` (and
    ``--cache``) writable, the task's files readable and in metres (``DemoSet.load``
    validates every field and flags values that look like millimetres) and some frame
    within the arm's reach (:func:`check_task_reach`).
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
    check_task_reach(task_dir, demos)
    return Path(task_dir), demos


def arm_reach() -> tuple[np.ndarray, float]:
    """(shoulder position in the base frame (m), an upper bound of the shoulder-to-G distance (m)).

    From the Piper description: the shoulder is joint1's origin (joint1 turns about its z
    axis through it); every point the grasp frame G reaches lies within the sum of the
    lengths of the offsets from joint2 to G (triangle inequality), 0.745 m for the Piper.
    """
    import xml.etree.ElementTree as ET

    from jfto_drake.robot.resources import piper_urdf_path

    root = ET.parse(piper_urdf_path()).getroot()
    xyz = {j.get("name"): np.array([float(v) for v in j.find("origin").get("xyz").split()])
           for j in root.iter("joint") if j.find("origin") is not None}
    g = next(f for f in root.iter("frame") if f.get("name") == "G")
    chain = [xyz[f"joint{i}"] for i in range(2, 7)] + [np.array([float(v) for v in g.get("xyz").split()])]
    return xyz["joint1"], float(sum(np.linalg.norm(v) for v in chain))


def check_task_reach(task_dir, demos) -> None:
    """JftoError when no frame of any demonstration is within the arm's reach.

    A frame is out of reach when its object origin is farther from the shoulder than the
    reach bound plus the object's radius (its farthest model point from O, where a grasp
    can sit) plus :data:`REACH_MARGIN_M`. A task with no frame in reach cannot be
    planned; one with some frames out of reach is left to the planner, which reports
    the phases its IK could not reach.
    """
    shoulder, reach = arm_reach()
    P = demos.object_points_O if demos.object_points_O is not None else np.zeros((1, 3))
    radius = float(np.linalg.norm(P, axis=1).max())
    d = np.concatenate([np.linalg.norm(x.X_WO[:, :3, 3] - shoulder, axis=1) for x in demos])
    limit = reach + radius + REACH_MARGIN_M
    if d.min() > limit:
        raise JftoError(
            f"task {task_dir}: no frame of its {len(demos)} demonstration(s) is within the arm's reach: the nearest "
            f"object origin is {d.min():.2f} m from the shoulder at {shoulder.round(3).tolist()} m, farther than the "
            f"{reach:.3f} m the arm reaches plus the object's {radius:.3f} m radius and {REACH_MARGIN_M} m; the poses "
            "must be in the robot base frame W, in metres (move the demonstrations within reach)")
