"""Entry point of the ``jfto`` command.

Each command lives in its own module ``jfto_drake.cli.cmd_<name>`` exposing
``register(subparsers)``, which adds a parser whose ``func(args) -> int`` runs it.
Modules import their heavy dependencies inside ``func`` so ``jfto --help`` is fast.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from jfto_drake.errors import JftoError as UserError

# Order is the order shown by --help.
COMMANDS = [
    "doctor",
    "tasks",
    "data",
    "train",
    "plan",
    "simulate",
    "view",
    "bench",
    "demo",
]


def build_parser() -> argparse.ArgumentParser:
    from jfto_drake import __version__

    parser = argparse.ArgumentParser(
        prog="jfto",
        description="jfto-drake: plan one grasp and one joint trajectory for the AgileX Piper "
        "from human demonstrations of an object (Joint Flow Trajectory Optimization, in Drake).",
        epilog="Environment: JFTO_CACHE is the model cache directory (default ~/.cache/jfto_drake); "
        "--cache overrides it.",
    )
    parser.add_argument("--version", action="version", version=f"jfto-drake {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"jfto_drake.cli.cmd_{name}")
        except ModuleNotFoundError as err:
            if err.name == f"jfto_drake.cli.cmd_{name}":
                continue  # command not built yet in this checkout
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except UserError as err:
        print(f"jfto {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
