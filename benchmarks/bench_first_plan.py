"""The first ``jfto plan`` on a task never seen (empty model cache): wall time, stages, peak memory.

Each task runs as a ``jfto plan`` subprocess on an empty cache of its own, with this checkout's
code and, with ``--baseline``, another commit's (or a source folder's) beside it in the same run
(:mod:`jfto_drake.bench.first_plan`). The same as ``jfto bench --parts first_plan``.

    .venv/bin/python benchmarks/bench_first_plan.py --tasks cup hammer --baseline main --out /tmp/first

Writes ``OUT/report.json`` (machine, versions, commit, every run with its stages, peak RSS,
verified, Table I metrics, and a summary per code against the targets: median <= 90 s,
worst <= 150 s, peak <= 2 GB) and ``OUT/first_plan.md``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--tasks", nargs="+", default=["cup", "hammer"])
    ap.add_argument("--baseline", action="append", default=[],
                    help="a commit of this repository or a source folder with jfto_drake/ (repeatable)")
    ap.add_argument("--simulate", action="store_true", help="simulate every verified plan (the held verdict)")
    ap.add_argument("--quick", action="store_true", help="jfto plan --quick (small models)")
    ap.add_argument("--nice", type=int, default=0, help="niceness of the plan processes")
    args = ap.parse_args()
    from jfto_drake.bench.first_plan import markdown, run_first_plan

    doc = run_first_plan(args.tasks, args.out, args.baseline, args.simulate,
                         ["--quick"] if args.quick else [], args.nice)
    md = markdown(doc)
    (Path(args.out) / "first_plan.md").write_text(md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
