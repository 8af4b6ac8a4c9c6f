"""Run a ``jfto`` command with the code of another commit, for same-hour A/B timings.

The machine's speed wanders (1.3-1.8x slower per evaluation from one hour to the next),
so a speed-up is only measured against a baseline run in the same hour on the same machine. This
checks the commit out as a git worktree (``benchmarks/results/worktrees/<sha>``, git-ignored, made
once) and runs ``jfto`` from it in this environment, with the project's editable install bypassed
(the imported package's path is checked), so both codes share the interpreter, the packages and the
model cache.

    .venv/bin/python benchmarks/run_at_commit.py 352bdc4 -- bench --parts solvers --seeds 3 --out /tmp/base
    .venv/bin/jfto bench --parts solvers --seeds 3 --out /tmp/new       # then the same with this code

Models are cached by content, so both codes load the same ones as long as the model code is the same.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORKTREES = ROOT / "benchmarks" / "results" / "worktrees"

_RUNNER = """
import sys
sys.meta_path = [f for f in sys.meta_path
                 if "editable" not in getattr(f, "__module__", "") and "editable" not in repr(f).lower()]
sys.path.insert(0, {src!r})
import jfto_drake
if not jfto_drake.__file__.startswith({src!r}):
    sys.exit(f"run_at_commit: imported jfto_drake from {{jfto_drake.__file__}}, not from {src!r}")
from jfto_drake.cli.main import main
sys.argv = ["jfto"] + sys.argv[1:]
sys.exit(main())
"""


def worktree(commit: str) -> Path:
    """The worktree of ``commit`` (made on first use)."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--verify", f"{commit}^{{commit}}"], cwd=ROOT, check=True,
                             capture_output=True, text=True).stdout.strip()
    except subprocess.CalledProcessError as exc:
        raise SystemExit(f"run_at_commit: {commit!r} is not a commit of this repository ({exc.stderr.strip()})")
    path = WORKTREES / sha[:12]
    if not (path / "jfto_drake" / "__init__.py").exists():
        WORKTREES.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "worktree", "add", "--detach", "-f", str(path), sha], cwd=ROOT, check=True,
                       capture_output=True, text=True)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("commit", help="a commit, branch or tag of this repository")
    p.add_argument("args", nargs=argparse.REMAINDER, help="-- then the jfto command line")
    a = p.parse_args(argv)
    args = a.args[1:] if a.args[:1] == ["--"] else a.args
    if not args:
        p.error("give the jfto command after --, e.g. -- bench --parts solvers --seeds 1")
    src = str(worktree(a.commit))
    env = dict(os.environ, JFTO_RUN_AT_COMMIT=a.commit)
    return subprocess.call([sys.executable, "-c", _RUNNER.format(src=src), *args], env=env)


if __name__ == "__main__":
    sys.exit(main())
