"""The plan a simulation executes: ``plan.npz`` (written by ``jfto plan``).

Keys read (``q`` and ``X_OG`` required, the rest optional):

- ``q`` (T+1, 6) rad: the joint trajectory, waypoint 0 is the grasp configuration;
- ``X_OG`` (4, 4): the grasp, gripper frame G in the object frame O;
- ``X_WO`` (T+1, 4, 4): the planned object poses in W (= ``X_WG(q_t) inv(X_OG)``);
- ``t`` (T+1,) s: waypoint times (otherwise the simulation times the path itself);
- ``phase`` (T+1,) in [0, 1]: demonstration phase of each waypoint;
- ``opening`` (): the gripper opening before closing, m.

Alternative spellings ``q_traj``/``joint_trajectory`` and ``X_WO_plan`` are accepted
so older outputs still load. Missing or misshapen keys raise :class:`PlanFormatError`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jfto_drake import fileio
from jfto_drake.errors import PlanFormatError

__all__ = ["PlanData", "PlanFormatError", "load_plan", "read_plan_json", "save_plan"]


@dataclass
class PlanData:
    """A joint plan with its grasp. Shapes: q (T+1, 6) rad, X_OG (4, 4), X_WO (T+1, 4, 4) | None."""

    q: np.ndarray
    X_OG: np.ndarray
    X_WO: np.ndarray | None = None
    t: np.ndarray | None = None
    phase: np.ndarray | None = None
    opening: float | None = None
    task: str | None = None

    def __post_init__(self) -> None:
        self.q = np.asarray(self.q, dtype=float)
        self.X_OG = np.asarray(self.X_OG, dtype=float)
        if self.q.ndim != 2 or self.q.shape[1] != 6 or self.q.shape[0] < 2:
            raise PlanFormatError(f"plan q must be (T+1, 6) joint angles with T >= 1, got {self.q.shape}")
        if not np.all(np.isfinite(self.q)):
            raise PlanFormatError("plan q contains NaN or inf")
        if self.X_OG.shape != (4, 4):
            raise PlanFormatError(f"plan X_OG must be (4, 4), got {self.X_OG.shape}")
        n = self.q.shape[0]
        if self.X_WO is not None:
            self.X_WO = np.asarray(self.X_WO, dtype=float)
            if self.X_WO.shape != (n, 4, 4):
                raise PlanFormatError(f"plan X_WO must be ({n}, 4, 4) like q, got {self.X_WO.shape}")
        for name in ("t", "phase"):
            v = getattr(self, name)
            if v is not None:
                v = np.asarray(v, dtype=float).reshape(-1)
                if v.shape != (n,):
                    raise PlanFormatError(f"plan {name} must be ({n},) like q, got {v.shape}")
                setattr(self, name, v)
        if self.t is not None and np.any(np.diff(self.t) <= 0):
            raise PlanFormatError("plan t must be strictly increasing")
        if self.opening is not None:
            self.opening = float(self.opening)


_ALIASES = {"q": ("q", "q_traj", "joint_trajectory"), "X_OG": ("X_OG",), "X_WO": ("X_WO", "X_WO_plan"),
            "t": ("t", "t_s", "time"), "phase": ("phase",), "opening": ("opening",), "task": ("task",)}


def load_plan(path: str | Path) -> PlanData:
    """Read ``path`` (a ``plan.npz`` or the directory holding one); PlanFormatError naming the file."""
    path = Path(path)
    if path.is_dir():
        path = path / "plan.npz"
    if not path.is_file() and not path.is_symlink():
        raise PlanFormatError(f"no plan at {path}: run `jfto plan --out DIR` first")
    todo = "write the plan again with `jfto plan --out DIR`"
    z = fileio.read_npz(path, error=PlanFormatError, kinds="biufU", todo=todo)  # other arrays are ignored
    found = {}
    for key, alias in _ALIASES.items():
        for n in alias:
            if n in z:
                found[key] = z[n]
                break
    for key in ("q", "X_OG"):
        if key not in found:
            raise fileio.fail(PlanFormatError, path, f"missing (the file holds {sorted(z)})", field=key, todo=todo)
    for key, v in found.items():
        if key != "task" and v.dtype.kind not in "biuf":
            raise fileio.fail(PlanFormatError, path, f"has dtype {v.dtype}, expected numbers", field=key, todo=todo)
    if "opening" in found:
        if found["opening"].size != 1 or not np.isfinite(found["opening"]).all():
            raise fileio.fail(PlanFormatError, path, f"must be one finite number, got shape {found['opening'].shape}",
                              field="opening", todo=todo)
    for key in ("q", "X_OG", "X_WO", "t", "phase"):
        if key in found and not np.all(np.isfinite(found[key])):
            raise fileio.fail(PlanFormatError, path, "contains NaN or inf", field=key, todo=todo)
    # the grasp and the object poses are rigid transforms in m (a corrupt one would be drawn
    # and simulated as a sheared gripper)
    found["X_OG"] = fileio.check_poses(found["X_OG"], path, PlanFormatError, "X_OG", single=True, todo=todo)
    if "X_WO" in found:
        found["X_WO"] = fileio.check_poses(found["X_WO"], path, PlanFormatError, "X_WO", todo=todo)
    if "task" in found:
        if found["task"].size != 1:
            raise fileio.fail(PlanFormatError, path, "must be one string", field="task", todo=todo)
        found["task"] = str(found["task"].reshape(()))
    try:
        return PlanData(**found)
    except PlanFormatError as err:
        raise PlanFormatError(f"file {path}: {err}") from None


def read_plan_json(path: str | Path, *, required: bool = False) -> dict:
    """The JSON object in ``path`` (a plan directory's report.json or simulation.json); {} when absent."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        if required:
            raise PlanFormatError(f"file {path}: missing")
        return {}
    todo = f"write it again (`jfto plan --out {path.parent}` or `jfto simulate {path.parent}`)"
    doc = fileio.read_json(path, error=PlanFormatError, top=dict, todo=todo)
    for key, types in _JSON_FIELDS.items():
        if doc.get(key) is not None:
            fileio.require(doc, key, types, path, PlanFormatError, todo=todo)
    return doc


#: Fields of report.json / simulation.json that readers use, with their JSON types.
_JSON_FIELDS = {"task": str, "task_dir": str, "model_cache": str, "opening": (int, float), "metrics": dict,
                "recording": dict, "object_trajectory": dict}


def save_plan(path: str | Path, plan: PlanData) -> Path:
    """Write ``plan`` as ``plan.npz`` (``path`` is the file or its directory)."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path / "plan.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: v for k, v in (("q", plan.q), ("X_OG", plan.X_OG), ("X_WO", plan.X_WO), ("t", plan.t),
                                 ("phase", plan.phase)) if v is not None}
    if plan.opening is not None:
        arrays["opening"] = np.asarray(plan.opening)
    if plan.task is not None:
        arrays["task"] = np.asarray(plan.task)
    np.savez(path, **arrays)
    return path
