"""Torch (or numpy) costs inside a Drake ``MathematicalProgram``.

The pattern of Drake's ``tutorials/custom_gradients.ipynb``: a Python cost receives
either a float array or an ``AutoDiffXd`` array. For floats we return the value; for
``AutoDiffXd`` we take the values (``ExtractValue``), compute value and gradient
ourselves (torch autograd or numpy), and push the gradient through the input's own
derivatives (``ExtractGradient``, chain rule) into a returned ``AutoDiffXd``.

Three things matter inside a solver (``docs/decisions.md``, "learned costs in the Drake program"):

- one vectorised cost over all waypoint variables (never one per waypoint);
- the last evaluation is cached: solvers often ask twice at the same point;
- the cost never raises: an exception inside a Python cost can hang SNOPT (Drake
  issue #17079). We catch it, record it, and return a large finite value with a zero
  gradient; :attr:`TorchCostAdapter.errors` reports what happened.

:class:`TorchJacobian` gives the numpy value and Jacobian of a vector torch function of a
few inputs (the planner's constraints on ``q_0``), for ``program.add_vector_constraint``.
"""
from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

#: value returned when the wrapped function raised or gave a non-finite value.
FAILED_COST_VALUE = 1.0e10

ValueAndGrad = Callable[[np.ndarray], "tuple[float, np.ndarray]"]


def torch_value_and_grad(fn: Callable, dtype=None) -> ValueAndGrad:
    """Wrap a torch scalar function ``fn(x (n,) tensor) -> () tensor`` as numpy value+grad.

    The returned callable takes ``x`` (n,) float64 numpy and returns ``(value, grad (n,))``.
    """
    import torch

    dt = dtype or torch.float64

    def value_and_grad(x: np.ndarray) -> tuple[float, np.ndarray]:
        xt = torch.tensor(x, dtype=dt, requires_grad=True)
        with torch.enable_grad():
            v = fn(xt)
            if v.ndim != 0:
                raise ValueError(f"torch cost must return a scalar tensor, got shape {tuple(v.shape)}")
            (g,) = torch.autograd.grad(v, xt, allow_unused=True)
        g_np = np.zeros_like(x) if g is None else g.detach().to(torch.float64).numpy()
        return float(v.detach()), g_np

    return value_and_grad


class TorchJacobian:
    """``x (n,) -> (v (m,), J (m, n))`` numpy value and Jacobian of a torch function of few inputs.

    ``fn`` maps ``x`` as a tensor of ``shape`` (``prod(shape) = n``, float64, requires grad) to
    an ``(m,)`` tensor, or to a list/tuple of tensors of one element each (the rows). The
    Jacobian is exact reverse mode; how it is taken (the results are the same):

    - rows given as a list: one backward pass per row, each through its own part of the graph
      only (the stacked form sends zero cotangents through every other row's part);
    - one row: one backward pass;
    - a stacked ``(m,)`` tensor: one batched backward pass (``is_grads_batched``, a vmap over
      the m unit cotangents: 37 -> 22 ms CPU for the 8 rows of the cup's grasp geometry). A
      graph vmap cannot batch falls back, once and for good, to one backward pass per row
      (``fallback_reason`` says why).
    """

    def __init__(self, fn: Callable, shape: tuple) -> None:
        self.fn = fn
        self.shape = tuple(shape)
        self.batched = True
        self.fallback_reason: str | None = None

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import torch

        xt = torch.tensor(np.asarray(x, float).reshape(self.shape), requires_grad=True)
        with torch.enable_grad():
            out = self.fn(xt)
            if isinstance(out, (list, tuple)):
                rows = [r.reshape(()) for r in out]
                v = torch.stack([r.detach() for r in rows])
                J = torch.stack([self._grad(r, xt, retain=k < len(rows) - 1) for k, r in enumerate(rows)])
                return v.numpy(), J.reshape(len(rows), -1).numpy()
            v = out.reshape(-1)
            m = v.shape[0]
            if m == 1:
                J = self._grad(v[0], xt, retain=False)[None]
            elif self.batched:
                try:
                    (J,) = torch.autograd.grad(v, xt, torch.eye(m, dtype=v.dtype), is_grads_batched=True,
                                               retain_graph=True, allow_unused=True)
                    J = torch.zeros((m,) + self.shape, dtype=v.dtype) if J is None else J
                except Exception as exc:  # vmap cannot batch this graph: rows one by one from now on
                    self.batched = False
                    self.fallback_reason = f"{type(exc).__name__}: {exc}"
                    J = None
                if J is None:
                    J = torch.stack([self._grad(v[k], xt, retain=k < m - 1) for k in range(m)])
            else:
                J = torch.stack([self._grad(v[k], xt, retain=k < m - 1) for k in range(m)])
        return v.detach().numpy(), J.reshape(len(v), -1).detach().numpy()

    @staticmethod
    def _grad(r, xt, retain: bool):
        import torch

        (g,) = torch.autograd.grad(r, xt, retain_graph=retain, allow_unused=True)
        return torch.zeros_like(xt) if g is None else g


@dataclass
class CostError:
    """One caught failure of the wrapped cost."""

    evaluation: int
    message: str
    traceback: str


@dataclass
class TorchCostAdapter:
    """A Python cost for ``MathematicalProgram.AddCost`` with torch/numpy value and gradient.

    Args:
        value_and_grad: ``x (n,) float64 -> (value float, grad (n,))``.
        n: number of bound decision variables.
        name: description used for the binding and in reports.
        record_history: keep ``(wall time since first call s, value)`` per new evaluation.

    Call it with an (n,) float array or an (n,) ``AutoDiffXd`` object array.
    """

    value_and_grad: ValueAndGrad
    n: int
    name: str = "torch_cost"
    record_history: bool = True
    evaluations: int = 0          # distinct points evaluated (cache misses)
    calls: int = 0                # all calls, cache hits included
    cache_hits: int = 0
    errors: list = field(default_factory=list)
    history: list = field(default_factory=list)
    _last_x: np.ndarray | None = None
    _last_v: float = 0.0
    _last_g: np.ndarray | None = None
    _t0: float | None = None

    def reset_counters(self) -> None:
        """Forget evaluation counts, errors, history and the cache."""
        self.evaluations = self.calls = self.cache_hits = 0
        self.errors = []
        self.history = []
        self._last_x = None
        self._t0 = None

    def evaluate(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """Value and gradient at float ``x`` (n,), cached, never raising."""
        self.calls += 1
        if self._t0 is None:
            self._t0 = time.perf_counter()
        x = np.asarray(x, dtype=float).reshape(-1)
        if self._last_x is not None and np.array_equal(x, self._last_x):
            self.cache_hits += 1
            return self._last_v, self._last_g
        self.evaluations += 1
        try:
            if x.shape != (self.n,):
                raise ValueError(f"cost {self.name!r} expects {self.n} variables, got {x.shape}")
            v, g = self.value_and_grad(x)
            v = float(v)
            g = np.asarray(g, dtype=float).reshape(-1)
            if g.shape != (self.n,):
                raise ValueError(f"cost {self.name!r} returned a gradient of shape {g.shape}, expected ({self.n},)")
            if not np.isfinite(v) or not np.all(np.isfinite(g)):
                raise FloatingPointError(f"cost {self.name!r} returned a non-finite value or gradient")
        except Exception as exc:  # never let it reach the solver (Drake #17079)
            self.errors.append(CostError(self.evaluations, f"{type(exc).__name__}: {exc}", traceback.format_exc()))
            v, g = FAILED_COST_VALUE, np.zeros(self.n)
        self._last_x, self._last_v, self._last_g = x.copy(), v, g
        if self.record_history:
            self.history.append((time.perf_counter() - self._t0, v))
        return v, g

    def __call__(self, x: np.ndarray):
        x = np.asarray(x)
        if x.dtype != object:
            return self.evaluate(x)[0]
        from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue

        try:
            x_val = ExtractValue(x).reshape(-1)
            dx = ExtractGradient(x)  # (n, k)
        except Exception as exc:  # malformed input: record and return a safe constant
            self.errors.append(CostError(self.evaluations, f"{type(exc).__name__}: {exc}", traceback.format_exc()))
            return AutoDiffXd(FAILED_COST_VALUE)
        v, g = self.evaluate(x_val)
        if dx.shape[1] == 0:
            return AutoDiffXd(v)
        return AutoDiffXd(v, g @ dx)

    def add_to(self, prog, variables: np.ndarray):
        """Add this cost to ``prog`` over ``variables`` (flattened, length n); returns the binding."""
        flat = np.asarray(variables).reshape(-1)
        if flat.shape[0] != self.n:
            raise ValueError(f"cost {self.name!r} expects {self.n} variables, got {flat.shape[0]}")
        return prog.AddCost(self, vars=flat, description=self.name)

    def error_summary(self) -> list[str]:
        """One line per distinct error message, with how often it happened."""
        counts: dict[str, int] = {}
        for e in self.errors:
            counts[e.message] = counts.get(e.message, 0) + 1
        return [f"{m} (x{c})" for m, c in counts.items()]
