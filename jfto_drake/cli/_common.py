"""Small pieces shared by the command modules."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from jfto_drake.errors import JftoError


def limit_threads(n: int) -> None:
    """Run torch and numpy's BLAS on ``n`` threads (at least 1).

    On this project's 2-core machines, BLAS threads left uncapped beside torch made one
    grasp-training run 12x slower (684 s against 54 s).
    """
    import torch
    from threadpoolctl import threadpool_limits

    n = max(1, int(n))
    torch.set_num_threads(n)
    threadpool_limits(n)


def load_task(name_or_dir: str | Path) -> tuple[Path, Any]:
    """A benchmark task name or a demonstration-set directory -> (directory, DemoSet).

    A name or path that resolves to nothing is a ``JftoError`` (printed without a traceback).
    """
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task

    try:
        task_dir = resolve_task(name_or_dir)
    except (FileNotFoundError, KeyError) as err:
        raise JftoError(str(err)) from err
    return task_dir, DemoSet.load(task_dir)


#: the steps of a first ``jfto plan``: (what is said, the callbacks' ``info["stage"]`` names in it;
#: the grasp model's epochs report no stage, "train")
PLAN_STEPS = (("training the density", ("flow matching", "distillation")),
              ("training the grasp model", ("grasp dataset", "train")),
              ("planning", ("grasp candidates", "initial guesses", "solve", "solve (ray)")))


class StageBars:
    """A ``progress(done, total, info)`` callback drawing one tqdm bar per ``info["stage"]``.

    Each bar counts its own stage: with ``info["stage_done"]`` / ``info["stage_total"]``
    (the density's flow matching and distillation, which also count the whole fit in
    ``done`` / ``total``) those, else ``done`` / ``total``; so a stage that starts at 2501 of
    the fit's 6500 shows 1/4000 and its own rate. A call with ``total`` 0 only marks that
    its stage began (no bar).

    With ``steps`` (e.g. :data:`PLAN_STEPS`) it also writes to ``file`` (stderr) a line with
    the elapsed time when a step starts ("[  12.3 s] training the grasp model (2 of 3) ...")
    and ends ("training the grasp model: done in 40.1 s"), and once per stage, after 10% of
    its count and 2 s, the time its step needs at that stage's rate, or, from a stage that
    estimates its own time left (``info["left_s"]``, the grasp model's fit), once that
    estimate is known. ``expected_s`` (one
    entry per step: seconds, 0 for a step this run skips, None when unknown) adds an
    estimate of the whole run: the steps not yet done at their expected time scaled by how
    fast the steps so far went against theirs (a machine twice as fast halves the rest).

    ``clock`` (default ``time.perf_counter``) gives the seconds; the printed times count from
    ``t0`` (default: now). Call :meth:`close` (or use it as a context manager) when the job ends.
    """

    def __init__(self, steps=None, expected_s=None, file=None, clock=None, t0: float | None = None) -> None:
        import sys
        import time

        self._steps = list(steps or ())
        self._step_of = {st: k for k, (_, names) in enumerate(self._steps) for st in names}
        self._expected = list(expected_s) if expected_s is not None else [None] * len(self._steps)
        if len(self._expected) != len(self._steps):
            raise ValueError(f"expected_s has {len(self._expected)} entries for {len(self._steps)} steps")
        self._file = file if file is not None else sys.stderr
        self._clock = clock or time.perf_counter   # seconds (a test passes its own)
        self._t0 = self._clock() if t0 is None else t0   # the times printed count from here
        self._bars: dict[str, Any] = {}
        self._stage_t0: dict[str, tuple] = {}
        self._eta_said: set[str] = set()
        self._step: int | None = None        # index of the step under way
        self._step_t0 = 0.0
        self._done_s: dict[int, float] = {}  # step -> seconds it took

    # -- lines -------------------------------------------------------------------------
    def _say(self, msg: str) -> None:
        from tqdm import tqdm

        tqdm.write(f"[{self._clock() - self._t0:5.1f} s] {msg}", file=self._file)

    def _speed(self, k_now: int | None = None, now_total_s: float | None = None) -> float | None:
        """Measured / expected seconds over the finished steps (and the one under way, by its
        estimate ``now_total_s``); None without a step of known expected time."""
        meas = exp = 0.0
        for k, t in self._done_s.items():
            if self._expected[k]:
                meas, exp = meas + t, exp + self._expected[k]
        if k_now is not None and now_total_s is not None and self._expected[k_now]:
            meas, exp = meas + now_total_s, exp + self._expected[k_now]
        return meas / exp if exp > 0 else None

    def _left_after(self, k: int, speed: float | None) -> float | None:
        """Expected seconds of the steps after ``k`` (scaled by ``speed``); None when unknown."""
        rest = [self._expected[j] for j in range(k + 1, len(self._steps))]
        if any(e is None for e in rest):
            return None
        return sum(rest) * (speed if speed is not None else 1.0)

    def estimate_left_s(self, k: int, step_left_s: float | None = None, step_elapsed_s: float = 0.0) -> float | None:
        """Seconds the whole run still needs while step ``k`` is under way with ``step_left_s``
        to go (None: its expected time less what it has run); None when unknown."""
        if step_left_s is None:
            if self._expected[k] is None:
                return None
            speed = self._speed()
            step_left_s = max(self._expected[k] * (speed if speed is not None else 1.0) - step_elapsed_s, 0.0)
            rest = self._left_after(k, speed)
        else:
            rest = self._left_after(k, self._speed(k, step_elapsed_s + step_left_s))
        return None if rest is None else step_left_s + rest

    @staticmethod
    def _dur(s: float) -> str:
        return f"{s:.0f} s" if s < 90 else f"{s / 60:.1f} min"

    def _enter_step(self, k: int) -> None:
        if self._step == k:
            return
        self._end_step()
        self._step, self._step_t0 = k, self._clock()
        left = self.estimate_left_s(k)
        self._say(f"{self._steps[k][0]} ({k + 1} of {len(self._steps)}) ..."
                  + ("" if left is None else f" (about {self._dur(left)} left in all, an estimate)"))

    def _end_step(self) -> None:
        if self._step is not None:
            took = self._clock() - self._step_t0
            self._done_s[self._step] = took
            self._say(f"{self._steps[self._step][0]}: done in {took:.1f} s")
            self._step = None

    def begin(self, note: str | None = None) -> None:
        """Say what the run will do (the steps it does not skip), about how long it takes
        with ``expected_s``, and ``note``."""
        todo = [k for k in range(len(self._steps)) if self._expected[k] != 0]
        if not todo:
            return
        exp = [self._expected[k] for k in todo]
        names = ", ".join(self._steps[k][0] for k in todo)
        self._say(f"{len(todo)} step{'s' if len(todo) > 1 else ''}: {names}"
                  + ("" if None in exp else f"; about {self._dur(sum(exp))} in all, an estimate")
                  + (f"; {note}" if note else ""))

    # -- the callback ------------------------------------------------------------------
    def __call__(self, done: int, total: int, info: dict) -> None:
        from tqdm import tqdm

        stage = info.get("stage", "train")
        k = self._step_of.get(stage)
        if k is not None:
            self._enter_step(k)
        n, N = info.get("stage_done", done), info.get("stage_total", total)
        if not N:
            return
        bar = self._bars.get(stage)
        if bar is None:
            bar = self._bars[stage] = tqdm(total=N, desc=stage, leave=False)
            self._stage_t0[stage] = (self._clock(), n)   # the rate counts from the stage's first report
        bar.total, bar.n = N, n
        bar.refresh()
        if "left_s" in info:   # the stage's own estimate of its time left (None: not known yet)
            if k is not None and stage not in self._eta_said and info["left_s"] is not None:
                self._say_eta(stage, n, N, k, float(info["left_s"]), "by its own estimate")
            return
        t_first, n_first = self._stage_t0[stage]
        el = self._clock() - t_first
        if k is not None and stage not in self._eta_said and n >= 0.1 * N and el > 2.0 and n > n_first:
            rate = (n - n_first) / el                       # this stage's own count per second
            self._say_eta(stage, n, N, k, (total - done) / rate, "at this rate")   # the rest of the step

    def _say_eta(self, stage: str, n: int, N: int, k: int, step_left: float, how: str) -> None:
        """Say, once per stage, the time step ``k`` still needs and the whole run's estimate."""
        self._eta_said.add(stage)
        el = self._clock() - self._step_t0
        left = self.estimate_left_s(k, step_left, el)
        self._say(f"  {stage}: {n}/{N} after {el:.1f} s of {self._steps[k][0]}, which needs about "
                  f"{self._dur(step_left)} more {how}" + ("" if left is None else f", the whole run about {self._dur(left)}"))

    def close(self) -> None:
        for bar in self._bars.values():
            bar.close()
        self._bars.clear()
        self._end_step()

    def __enter__(self) -> "StageBars":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
