"""``jfto train density|grasp``: fit the learned models of a task.

Each target lives in its own module (``cmd_train_density``, ``cmd_train_grasp``) with
``add_arguments(parser)`` and ``run(args) -> int``.
"""
from __future__ import annotations

import importlib

TARGETS = {
    "density": "fit the SE(3) flow-matching density over object poses (S_T)",
    "grasp": "sample GPG grasps and fit the grasp feasibility classifier (S_G)",
}


def register(sub) -> None:
    p = sub.add_parser("train", help="train the learned models of a task (density, grasp)")
    tsub = p.add_subparsers(dest="target", metavar="TARGET")
    for name, help_text in TARGETS.items():
        try:
            module = importlib.import_module(f"jfto_drake.cli.cmd_train_{name}")
        except ModuleNotFoundError as err:
            if err.name == f"jfto_drake.cli.cmd_train_{name}":
                continue
            raise
        tp = tsub.add_parser(name, help=help_text)
        module.add_arguments(tp)
        tp.set_defaults(func=module.run)
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])
