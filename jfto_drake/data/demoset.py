"""Demonstration sets: object pose trajectories, human grasps, object and scene geometry.

Frames (see docs/architecture.md): W = world = robot base frame, O = object frame,
H = human grasp frame. Units: metres, radians, seconds.

A :class:`DemoSet` is built from arrays in code or loaded from a directory
(``DemoSet.load(path)``; format in ``data/README.md``). Both paths validate every array
and raise :class:`~jfto_drake.errors.DemoFormatError` naming the file, the
demonstration and the field. numpy only: no torch, pydrake or open3d.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, Iterator, Sequence

import numpy as np

from jfto_drake.data import validate as V
from jfto_drake.errors import DemoFormatError
from jfto_drake.geometry.lie import so3_exp, so3_log

#: The on-disk schema version this code reads and writes.
SCHEMA_VERSION = 1
SUPPORTED_SCHEMA_VERSIONS = (1,)
#: Default object width limits (m): anything the Piper's gripper can close on (max opening 0.076 m).
DEFAULT_WIDTH_LIMITS = (0.0, 0.076)


class Demonstration:
    """One demonstration: timestamps and object poses, optionally the human grasp.

    Args:
        t: (T,) timestamps in seconds, strictly increasing, T >= 2.
        X_WO: (T, 4, 4) object poses in W (robot base frame), metres.
        X_WH: (4, 4) human grasp frame H in W at t[0], or None.
        hand_keypoints_W: (21, 3) hand keypoints in W at t[0] (HaMeR / OpenPose order), or None.
        name: a label (unique within a DemoSet).

    Arrays are copied to float64. Raises DemoFormatError for bad input.
    """

    __slots__ = ("t", "X_WO", "X_WH", "hand_keypoints_W", "name")

    def __init__(
        self,
        t: np.ndarray,
        X_WO: np.ndarray,
        X_WH: np.ndarray | None = None,
        hand_keypoints_W: np.ndarray | None = None,
        name: str = "",
        *,
        _where: V.Where | None = None,
    ) -> None:
        if not isinstance(name, str):
            raise DemoFormatError(f"demonstration name must be a str, got {type(name).__name__}")
        where = _where or V.Where(demo_name=name or None)
        self.X_WO = V.check_poses(X_WO, "X_WO", where)
        self.t = V.check_timestamps(t, where, len(self.X_WO))
        self.X_WH = None if X_WH is None else V.check_poses(X_WH, "X_WH", where, single=True)
        self.hand_keypoints_W = None if hand_keypoints_W is None else V.check_keypoints(hand_keypoints_W, where)
        self.name = name

    @property
    def n_frames(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """t[-1] - t[0] in seconds."""
        return float(self.t[-1] - self.t[0])

    @property
    def phase(self) -> np.ndarray:
        """(T,) phase s = (t - t[0]) / (t[-1] - t[0]) in [0, 1]; s[0] = 0 and s[-1] = 1 exactly."""
        return (self.t - self.t[0]) / (self.t[-1] - self.t[0])

    def pose_at(self, phase: np.ndarray) -> np.ndarray:
        """Object poses X_WO at phases (K,) in [0, 1] -> (K, 4, 4).

        Piecewise between frames: translation linear, rotation geodesic (slerp,
        R_i exp(a log(R_i^T R_{i+1}))). Exact at the recorded frames.
        """
        s = np.asarray(phase, dtype=np.float64)
        if s.ndim != 1 or not np.all(np.isfinite(s)) or (s.size and (s.min() < 0.0 or s.max() > 1.0)):
            raise ValueError(f"phase must be a finite 1-D array in [0, 1], got shape {s.shape}")
        knots = self.phase
        i = np.clip(np.searchsorted(knots, s, side="right") - 1, 0, len(knots) - 2)
        a = np.clip((s - knots[i]) / (knots[i + 1] - knots[i]), 0.0, 1.0)
        X0, X1 = self.X_WO[i], self.X_WO[i + 1]
        R0 = X0[:, :3, :3]
        dphi = so3_log(np.swapaxes(R0, -1, -2) @ X1[:, :3, :3])
        out = np.zeros((len(s), 4, 4))
        out[:, :3, :3] = R0 @ so3_exp(a[:, None] * dphi)
        out[:, :3, 3] = (1.0 - a)[:, None] * X0[:, :3, 3] + a[:, None] * X1[:, :3, 3]
        out[:, 3, 3] = 1.0
        return out

    def __repr__(self) -> str:
        extras = [k for k in ("X_WH", "hand_keypoints_W") if getattr(self, k) is not None]
        return f"Demonstration({self.name!r}, {self.n_frames} frames, {self.duration:.3g} s, with {extras or 'no grasp'})"


#: optional task.json keys of the object's physics (data/README.md)
OBJECT_PHYSICS_KEYS = ("object_mass_kg", "object_inertia_kg_m2", "object_friction")


@dataclass(eq=False)
class TaskMetadata:
    """What a demonstration set is about.

    Attributes:
        name: task name (e.g. "cup").
        schema_version: on-disk schema version; must be one of SUPPORTED_SCHEMA_VERSIONS.
        object_width_limits: (min, max) object width in metres the gripper may close on.
        X_WB: (4, 4) pose of the robot base B in W (identity when W is the base frame).
        description: free text.
        extra: any further JSON-serialisable fields (generator settings, provenance, ...).
        object_mass_kg: the object's mass (kg), None when not given (the simulation then
            uses its default, ``SimCfg.object_mass_kg``).
        object_inertia_kg_m2: (3, 3) rotational inertia about the object's centre of mass in
            O's axes (kg m^2), or None (from its mesh at uniform density).
        object_friction: Coulomb friction coefficient between the gripper's pads and the
            object, or None (``SimCfg.friction``).
    """

    name: str = "unnamed"
    schema_version: int = SCHEMA_VERSION
    object_width_limits: tuple[float, float] = DEFAULT_WIDTH_LIMITS
    X_WB: np.ndarray = field(default_factory=lambda: np.eye(4))
    description: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    object_mass_kg: float | None = None
    object_inertia_kg_m2: np.ndarray | None = None
    object_friction: float | None = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, where: V.Where | None = None) -> None:
        """Check every field (DemoFormatError naming the field); normalises types in place."""
        where = where or V.Where()
        if not isinstance(self.name, str) or not self.name:
            raise where.error("name", f"must be a non-empty str, got {self.name!r}")
        if not isinstance(self.description, str):
            raise where.error("description", f"must be a str, got {type(self.description).__name__}")
        if isinstance(self.schema_version, bool) or self.schema_version not in SUPPORTED_SCHEMA_VERSIONS:
            raise where.error(
                "schema_version",
                f"unknown schema version {self.schema_version!r}; this jfto_drake reads "
                f"{list(SUPPORTED_SCHEMA_VERSIONS)} (a newer jfto_drake may have written it: upgrade)",
            )
        self.object_width_limits = V.check_width_limits(self.object_width_limits, where)
        self.X_WB = V.check_poses(self.X_WB, "X_WB", where, single=True)
        self.object_mass_kg, self.object_inertia_kg_m2, self.object_friction = V.check_object_physics(
            self.object_mass_kg, self.object_inertia_kg_m2, self.object_friction, where)
        if not isinstance(self.extra, dict):
            raise where.error("extra", f"must be a dict, got {type(self.extra).__name__}")
        try:
            json.dumps(self.extra, allow_nan=False)
        except (TypeError, ValueError) as err:
            raise where.error("extra", f"must be JSON-serialisable without NaN/Inf ({err})") from None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TaskMetadata):
            return NotImplemented
        return self.to_json_dict() == other.to_json_dict()

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: V.Where | None = None) -> "TaskMetadata":
        known = {"name", "schema_version", "object_width_limits", "X_WB", "description", "extra", *OBJECT_PHYSICS_KEYS}
        unknown = sorted(set(d) - known)
        if unknown:
            raise (where or V.Where()).error(
                unknown[0], f"unknown metadata key(s) {unknown}; known: {sorted(known)}; put custom fields under 'extra'"
            )
        return cls(**d)

    def to_json_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "schema_version": self.schema_version,
            "description": self.description,
            "object_width_limits": [float(x) for x in self.object_width_limits],
            "X_WB": np.asarray(self.X_WB, dtype=float).tolist(),
            "extra": self.extra,
            # the object's physics only when given: sets without them keep their task.json (and cache key)
            **({} if self.object_mass_kg is None else {"object_mass_kg": float(self.object_mass_kg)}),
            **({} if self.object_inertia_kg_m2 is None
               else {"object_inertia_kg_m2": np.asarray(self.object_inertia_kg_m2, float).tolist()}),
            **({} if self.object_friction is None else {"object_friction": float(self.object_friction)}),
        }


class DemoSet:
    """A set of demonstrations of one task with its object and scene geometry.

    Args:
        demos: one or more :class:`Demonstration` (names must be unique).
        object_points_O: (N, 3) object point cloud in the object frame O, metres.
        scene_points_W: (M, 3) static scene point cloud in W, metres.
        object_mesh: (vertices (V, 3) in O, triangles (F, 3) int) or None.
        metadata: a :class:`TaskMetadata` or a dict of its fields (None -> defaults).

    Raises DemoFormatError naming the demonstration and field for bad input.
    """

    def __init__(
        self,
        demos: Sequence[Demonstration],
        object_points_O: np.ndarray,
        scene_points_W: np.ndarray,
        object_mesh: tuple[np.ndarray, np.ndarray] | None = None,
        metadata: TaskMetadata | dict | None = None,
    ) -> None:
        if isinstance(demos, Demonstration) or not isinstance(demos, Sequence):
            raise DemoFormatError(f"demos must be a list of Demonstration, got {type(demos).__name__}")
        self._demos = list(demos)
        if metadata is None:
            metadata = TaskMetadata()
        elif isinstance(metadata, dict):
            metadata = TaskMetadata.from_dict(metadata)
        elif not isinstance(metadata, TaskMetadata):
            raise DemoFormatError(f"metadata must be a TaskMetadata or dict, got {type(metadata).__name__}")
        self.metadata = metadata
        self.object_points_O = V.check_points(object_points_O, "object_points_O", V.Where(), frame="object")
        self.scene_points_W = V.check_points(scene_points_W, "scene_points_W", V.Where(), frame="world")
        self.object_mesh = None if object_mesh is None else V.check_mesh(object_mesh, V.Where())
        self._check_demos()

    def _check_demos(self) -> None:
        if not self._demos:
            raise DemoFormatError("a DemoSet needs at least one demonstration, got none")
        seen: dict[str, int] = {}
        for i, d in enumerate(self._demos):
            if not isinstance(d, Demonstration):
                raise DemoFormatError(f"demonstration {i}: expected a Demonstration, got {type(d).__name__}")
            if d.name in seen:
                raise V.Where(demo=i, demo_name=d.name).error(
                    "name", f"is also the name of demonstration {seen[d.name]}; names must be unique"
                )
            seen[d.name] = i

    def validate(self) -> None:
        """Re-run every check (arrays may have been edited in place since construction)."""
        self.metadata.validate()
        V.check_points(self.object_points_O, "object_points_O", V.Where(), frame="object")
        V.check_points(self.scene_points_W, "scene_points_W", V.Where(), frame="world")
        if self.object_mesh is not None:
            V.check_mesh(self.object_mesh, V.Where())
        self._check_demos()
        for i, d in enumerate(self._demos):
            Demonstration(d.t, d.X_WO, d.X_WH, d.hand_keypoints_W, d.name, _where=V.Where(demo=i, demo_name=d.name))

    # -- container -------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._demos)

    def __iter__(self) -> Iterator[Demonstration]:
        return iter(self._demos)

    def __getitem__(self, i):
        """``ds[i]`` -> Demonstration; ``ds[a:b]`` -> a DemoSet of those demonstrations (same geometry)."""
        if isinstance(i, slice):
            return DemoSet(self._demos[i], self.object_points_O, self.scene_points_W, self.object_mesh, self.metadata)
        return self._demos[i]

    @property
    def demos(self) -> list[Demonstration]:
        return list(self._demos)

    @property
    def name(self) -> str:
        return self.metadata.name

    def __repr__(self) -> str:
        return (
            f"DemoSet({self.metadata.name!r}, {len(self)} demonstrations, {len(self.object_points_O)} object points, "
            f"{len(self.scene_points_W)} scene points, mesh={'yes' if self.object_mesh is not None else 'no'})"
        )

    # -- grasps ------------------------------------------------------------------------
    def human_grasps_W(self) -> np.ndarray:
        """(K, 4, 4) human grasps X_WH of the K demonstrations that have one (in order)."""
        Xs = [d.X_WH for d in self._demos if d.X_WH is not None]
        return np.stack(Xs) if Xs else np.zeros((0, 4, 4))

    def human_grasps_O(self) -> np.ndarray:
        """(K, 4, 4) human grasps in the object frame, X_OH = inv(X_WO[0]) X_WH, same order."""
        Xs = []
        for d in self._demos:
            if d.X_WH is None:
                continue
            X_WO0 = d.X_WO[0]
            X_OW = np.eye(4)
            X_OW[:3, :3] = X_WO0[:3, :3].T
            X_OW[:3, 3] = -X_WO0[:3, :3].T @ X_WO0[:3, 3]
            Xs.append(X_OW @ d.X_WH)
        return np.stack(Xs) if Xs else np.zeros((0, 4, 4))

    def human_grasp_indices(self) -> np.ndarray:
        """(K,) indices of the demonstrations that have a human grasp (rows of human_grasps_*)."""
        return np.array([i for i, d in enumerate(self._demos) if d.X_WH is not None], dtype=np.int64)

    # -- phase -------------------------------------------------------------------------
    @staticmethod
    def phase_grid(n: int) -> np.ndarray:
        """(n,) evenly spaced phases from 0 to 1 inclusive (n >= 2)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ValueError(f"n_phase must be an integer >= 2, got {n!r}")
        return np.linspace(0.0, 1.0, int(n))

    def resample(self, n_phase: int) -> np.ndarray:
        """All demonstrations on a common phase grid -> (n_demos, n_phase, 4, 4) poses X_WO.

        Demonstrations of any lengths; see :meth:`Demonstration.pose_at`.
        """
        s = self.phase_grid(n_phase)
        return np.stack([d.pose_at(s) for d in self._demos])

    # -- files -------------------------------------------------------------------------
    @classmethod
    def load(cls, path: str | os.PathLike) -> "DemoSet":
        """Read a demonstration-set directory (format: data/README.md). Writes nothing."""
        from jfto_drake.data.demoset_io import load_demoset

        return load_demoset(path)

    def save(self, path: str | os.PathLike, *, overwrite: bool = True) -> None:
        """Write this set to directory ``path`` atomically (temp dir + rename).

        An existing demonstration set at ``path`` is replaced only once the new one is
        complete (``overwrite=False`` refuses instead); a directory that is not a
        demonstration set is never replaced.
        """
        from jfto_drake.data.demoset_io import save_demoset

        save_demoset(self, path, overwrite=overwrite)
