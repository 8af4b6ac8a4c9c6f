"""Training and caching the learned models a plan needs, and loading a planning context.

The cache lives under ``~/.cache/jfto_drake`` (``$JFTO_CACHE`` or an explicit
``cache_dir`` override it), one folder per ``<task content hash>-<density config hash>``
(the density options, the distance field, the seed): ``density/`` (``FlowDensity.save``),
``key.json`` (what its key was made of), the derived data of the scene and object
(grid field, GPG grasps), and one ``grasp-<grasp config hash>/`` per set of grasp
options (``GraspModel.save`` and its own ``key.json``). Changing a demonstration file
or a model option changes the key of the models it affects, so stale models are never
reused, and a grasp option alone retrains only the grasp model (~3-7 min, not the
density's 4-12 min).
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from jfto_drake.errors import JftoError

from jfto_drake.planning.cache_dir import default_cache_dir  # noqa: F401 - part of this module's API
from jfto_drake.planning.problem import PlanningContext, ProblemCfg

MODEL_CACHE_VERSION = 6  # 2: grasp model trained on mesh points and normals; 3: grasp defaults with three mining
                         # rounds and a calibrated threshold; 4: density and grasp models under separate keys;
                         # 5: density smoothing chosen from the data, fast path with a whitened guard;
                         # 6: the guard measured from the nearest demonstration
GRASP_CACHE_VERSION = 2  # bump when GraspModelCfg's defaults or GraspModel.fit change what is trained
                         # (2: six mining rounds of 10 epochs from fixed starts, calibration recall 0.96)
#: the grasp model's mining schedule in ``ModelCfg.quick()``: version 1's defaults
QUICK_GRASP_MINING = {"mining_rounds": 3, "mining_ratio": 1.0, "mining_epochs": 20, "mining_fixed_starts": False,
                      "calibration_recall": 0.93}


@dataclass
class ModelCfg:
    """Options of the learned models (passed to their ``fit``); part of the cache key.

    density: keyword options of ``FlowDensity.fit``; grasp: of ``GraspModel.fit``;
    field: "grid" (the exact signed distance sampled on a 1 cm grid, trilinear: fast in
    torch), "exact" (KD-tree distance to the scene points) or "learned".
    """

    density: dict = field(default_factory=dict)
    grasp: dict = field(default_factory=dict)
    field: str = "grid"
    seed: int = 0

    @classmethod
    def quick(cls) -> "ModelCfg":
        """Small, fast models for tests and ``--quick`` runs. The grasp model keeps the cheaper mining
        schedule of GRASP_CACHE_VERSION 1 (three rounds of 20 epochs, growing starts, calibration
        recall 0.93: about 2/3 of the default's fit time; its plain ascent was under 90% on cup and
        soldering_iron, see GraspModelCfg)."""
        return cls(density={"n_iters": 300, "fast_iters": 300, "fast_points": 1024, "hidden": 64},
                   grasp={"epochs": 30, **QUICK_GRASP_MINING}, field="grid")


def task_content_hash(task_dir: str | Path) -> str:
    """sha256 over the names and bytes of the demonstration set's own files in the task directory
    (sorted; :func:`jfto_drake.data.demoset_io.is_set_file`). A plan or any other file written into
    the folder leaves the key, and so the cached models, as they are."""
    from jfto_drake.data.demoset_io import is_set_file

    h = hashlib.sha256()
    for p in sorted(Path(task_dir).iterdir()):
        if p.is_file() and is_set_file(p.name):
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _density_key_parts(cfg: ModelCfg) -> dict:
    return {"v": MODEL_CACHE_VERSION, "density": cfg.density, "field": cfg.field, "seed": cfg.seed}


def _grasp_key_parts(cfg: ModelCfg) -> dict:
    return {"v": GRASP_CACHE_VERSION, "grasp": cfg.grasp, "seed": cfg.seed}


def _hash12(parts: dict) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:12]


def cache_key(task_dir: str | Path, cfg: ModelCfg) -> str:
    """The task's cache folder: ``<task content hash>-<hash of the density options, field, seed>``."""
    return f"{task_content_hash(task_dir)}-{_hash12(_density_key_parts(cfg))}"


def grasp_cache_key(cfg: ModelCfg) -> str:
    """The grasp model's sub-folder of the task's cache folder: ``grasp-<hash of the grasp options, seed>``."""
    return f"grasp-{_hash12(_grasp_key_parts(cfg))}"


def source_hash(*modules) -> str:
    """sha256 (12 hex) over the source of ``modules`` (module objects; a package counts with
    every ``.py`` file in its folder): part of the key of derived data cached beside the
    models (the grid field, the GPG grasps, their validity), so a change of the code that
    computes them recomputes them."""
    h = hashlib.sha256()
    for m in modules:
        f = getattr(m, "__file__", None)
        if not f:
            h.update(repr(m).encode())
            continue
        files = sorted(Path(f).parent.glob("*.py")) if Path(f).name == "__init__.py" else [Path(f)]
        for p in files:
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:12]


def _atomic_save(f: Path, save) -> None:
    """``save(tmp_path)`` then rename onto ``f`` (concurrent writers never leave a torn file)."""
    f.parent.mkdir(parents=True, exist_ok=True)
    tmp = f.with_name(f"{f.stem}.{os.getpid()}.tmp{f.suffix}")
    save(tmp)
    os.replace(tmp, f)


def _grid_field_cached(demos, cache_dir: Path | None):
    """``GridDistanceField.from_points(scene)``, stored in ``cache_dir/grid_<hash>.npz``
    (values, origin, spacing) keyed by the source of the collision module's field code;
    sampling the exact field on the grid takes ~4-8 s, loading it ~10 ms."""
    import jfto_drake.collision as C
    from jfto_drake.collision import fields as F

    f = None if cache_dir is None else Path(cache_dir) / f"grid_{source_hash(C)}.npz"
    if f is not None and f.is_file():
        try:
            z = np.load(f)
            out = F.GridDistanceField(z["values"], z["origin_W"], float(z["spacing"]))
            out.points_W = np.asarray(demos.scene_points_W, float)
            return out
        except Exception:  # a damaged cache file: recompute it
            pass
    out = F.GridDistanceField.from_points(demos.scene_points_W)
    if f is not None:
        _atomic_save(f, lambda t: np.savez(t, values=out.values, origin_W=out.origin_W, spacing=np.asarray(out.spacing)))
    return out


def _make_field(demos, kind: str, cache_dir: Path | None = None, seed: int = 0):
    from jfto_drake.collision.fields import ExactDistanceField

    if kind == "grid":
        return _grid_field_cached(demos, cache_dir)
    if kind == "exact":
        return ExactDistanceField(demos.scene_points_W)
    if kind == "learned":
        from jfto_drake.collision.learned import LearnedDistanceField

        return LearnedDistanceField.fit(demos.scene_points_W, seed=seed)
    raise JftoError(f"unknown distance field {kind!r}; use 'grid', 'exact' or 'learned'")


def grasp_gripper(piper):
    """The gripper as the grasp module reads it (``GripperDims``), from the robot's ``GripperGeometry``."""
    from jfto_drake.grasp import gripper_dims

    return gripper_dims(piper.gripper)


def object_normals_O(demos, n: int = 5000, seed: int = 0) -> tuple[np.ndarray, np.ndarray | None]:
    """Object points (n, 3) and outward normals (n, 3) in O sampled on the task's mesh, or
    ``(object_points_O, None)`` (normals estimated by the grasp module) without a mesh.

    Mesh normals matter: estimated normals on thin or concave objects (the figure8 bowl)
    leave GPG with no grasp at all.
    """
    if demos.object_mesh is not None:
        from jfto_drake.grasp.cloud import mesh_points_normals

        V, F = demos.object_mesh
        return mesh_points_normals(np.asarray(V), np.asarray(F), n, seed=seed)
    return np.asarray(demos.object_points_O, float), None


def human_grasps_gripper_O(demos) -> np.ndarray:
    """The human grasps mapped to the gripper frame G, in the object frame (K, 4, 4)
    (``jfto_drake.grasp.human_grasps_O``: keypoints when present, else X_WH)."""
    from jfto_drake.grasp import human_grasps_O

    return np.asarray(human_grasps_O(demos)).reshape(-1, 4, 4)


def _fit_grasp(g: Path, P_O, N_O, gripper, cfg: ModelCfg, task_dir: str, progress: Callable | None = None):
    """Fit the grasp model and store it in the cache folder ``g`` (with its ``key.json``).
    ``cfg.grasp["gpg"]``, when given, is a dict of ``GPGCfg`` fields (so the key stays JSON)."""
    from jfto_drake.grasp import GPGCfg, GraspModel, GraspModelCfg

    opts = dict(cfg.grasp)
    if isinstance(opts.get("gpg"), dict):
        base = GraspModelCfg().gpg
        opts["gpg"] = GPGCfg(**{**base.__dict__, **opts["gpg"]})
    model = GraspModel.fit(P_O, seed=cfg.seed, gripper=gripper, progress=progress,
                           config=GraspModelCfg(**opts), normals_O=N_O)
    model.save(g)
    (g / "key.json").write_text(json.dumps({"task_dir": str(task_dir), **_grasp_key_parts(cfg)}, indent=2))
    return model


def _grasp_worker(queue, g, P_O, N_O, gripper, cfg, task_dir) -> None:
    """A process's grasp fit (:func:`_fit_grasp`) on one torch and one BLAS thread, as the
    ``jfto`` commands run; its progress calls, then ``("done", None)`` or ``("error", text)``,
    go to ``queue``."""
    try:
        import torch
        from threadpoolctl import threadpool_limits

        torch.set_num_threads(1)
        with threadpool_limits(1):
            _fit_grasp(Path(g), P_O, N_O, gripper, cfg, task_dir,
                       progress=lambda done, total, info: queue.put(("progress", (done, total, dict(info)))))
        queue.put(("done", None))
    except BaseException as exc:  # the parent raises it with the child's traceback
        import traceback

        queue.put(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))


class _GraspFitProcess:
    """The grasp model fitted in a spawned process while this one fits the density: on two
    cores the first plan waits for the slower of the two fits, not their sum. Its progress
    is replayed by :meth:`wait` (the density's bars come first); the model is read back
    from the cache folder it was saved to, so the result equals an in-process fit."""

    def __init__(self, g: Path, P_O, N_O, gripper, cfg: ModelCfg, task_dir: str) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")   # no forked torch or Drake state
        self.g = g
        self.queue = ctx.Queue()
        self.proc = ctx.Process(target=_grasp_worker, args=(self.queue, str(g), P_O, N_O, gripper, cfg, task_dir),
                                daemon=True, name="jfto-grasp-fit")
        self.proc.start()

    def wait(self, progress: Callable | None = None):
        import queue as Q

        from jfto_drake.grasp import GraspModel

        pending = None
        try:
            while True:
                if pending is not None:
                    (kind, payload), pending = pending, None
                else:
                    try:
                        kind, payload = self.queue.get(timeout=1.0)
                    except Q.Empty:
                        if not self.proc.is_alive():
                            raise JftoError(f"the grasp model's training process ended (exit code {self.proc.exitcode}) "
                                            "without a model; run `jfto train grasp` to see its error") from None
                        continue
                if kind == "progress":
                    # a backlog (queued while the density trained) is passed on as its newest
                    # report only: its rate and time left are the fit's now, not a replay's
                    try:
                        while pending is None:
                            nxt = self.queue.get_nowait()
                            if nxt[0] == "progress":
                                payload = nxt[1]
                            else:
                                pending = nxt
                    except Q.Empty:
                        pass
                    if progress is not None:
                        progress(*payload)
                elif kind == "error":
                    raise JftoError(f"training the grasp model failed: {payload}")
                else:
                    break
        finally:
            self.proc.join(timeout=30)
            if self.proc.is_alive():
                self.proc.terminate()
        return GraspModel.load(self.g)


def load_or_train(task_dir: str | Path, demos, piper, cfg: ModelCfg, cache_dir: str | Path | None = None,
                  progress: Callable | None = None, retrain: bool = False, parallel: bool | None = None,
                  while_waiting: Callable[[Path], None] | None = None) -> dict:
    """``{"density", "grasp_model", "field", "cache_dir", "trained": bool, "stages_s"}`` for this task.

    When both models are to be trained and ``parallel`` (None: on a machine of two or more
    cores), the grasp model trains in a second process beside the density
    (:class:`_GraspFitProcess`), and ``while_waiting(cache folder)`` (work that needs neither
    model, e.g. the grasp candidates) runs here once the density is done, before waiting for it.
    ``stages_s``: wall seconds of what this call did (density, grasp model, the wait for the
    grasp process, ``while_waiting``, distance field).
    """
    import time

    from jfto_drake.density import FlowDensity
    from jfto_drake.grasp import GraspModel

    clock = time.perf_counter
    stages: dict[str, float] = {}
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    d = root / cache_key(task_dir, cfg)
    g = d / grasp_cache_key(cfg)
    trained = []
    density = grasp_model = None
    if not retrain and _density_cached(d):
        density = FlowDensity.load(d / "density")
    if not retrain and (g / "key.json").is_file():
        try:
            grasp_model = GraspModel.load(g)
        except FileNotFoundError:
            pass
    if parallel is None:
        parallel = (os.cpu_count() or 1) >= 2
    child = None
    if grasp_model is None and density is None and parallel:
        t = clock()
        g.mkdir(parents=True, exist_ok=True)
        child = _GraspFitProcess(g, *object_normals_O(demos), grasp_gripper(piper), cfg, str(task_dir))
        stages["grasp_process_start"] = clock() - t
    if density is None:
        t = clock()
        density = FlowDensity.fit(demos, seed=cfg.seed, progress=progress, **cfg.density)
        d.mkdir(parents=True, exist_ok=True)
        density.save(d / "density")
        (d / "key.json").write_text(json.dumps({"task_dir": str(task_dir), **_density_key_parts(cfg)}, indent=2))
        trained.append("density")
        stages["density"] = clock() - t
    if grasp_model is None:
        t = clock()
        if progress is not None:   # its training set (grasps, negatives) takes a while before the first epoch
            progress(0, 0, {"stage": "grasp dataset"})
        if child is not None:
            if while_waiting is not None:
                while_waiting(d)
                stages["while_waiting"] = clock() - t
            grasp_model = child.wait(progress)
            stages["grasp_wait_after_density"] = clock() - t
        else:
            g.mkdir(parents=True, exist_ok=True)
            grasp_model = _fit_grasp(g, *object_normals_O(demos), grasp_gripper(piper), cfg, str(task_dir), progress)
            stages["grasp"] = clock() - t
        trained.append("grasp")
        stages["grasp_fit_stages"] = dict(grasp_model.report.get("stages_s") or {})
    t = clock()
    field = _make_field(demos, cfg.field, d, cfg.seed)
    stages["field"] = clock() - t
    return {"density": density, "grasp_model": grasp_model, "field": field,
            "cache_dir": d, "trained": bool(trained), "trained_models": trained, "stages_s": stages}


def _density_cached(d: Path) -> bool:
    """Whether the task's cache folder ``d`` holds a density: its key.json and its density folder."""
    return (d / "key.json").is_file() and (d / "density").exists()


def models_to_train(task_dir: str | Path, cfg: ModelCfg, cache_dir: str | Path | None = None) -> list[str]:
    """Which of "density" and "grasp" :func:`load_or_train` would train (their cache entries
    are missing), read from the cache keys alone: nothing is loaded."""
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    d = root / cache_key(task_dir, cfg)
    out = [] if _density_cached(d) else ["density"]
    if not (d / grasp_cache_key(cfg) / "key.json").is_file():
        out.append("grasp")
    return out


def _gpg_grasps_cached(P_O, N_O, gripper, seed: int, cache_dir: Path | None) -> np.ndarray:
    """All GPG grasps (N, 4, 4) of the object (mu = 0.5, as ``sample_gpg_grasps``), stored in
    ``cache_dir/gpg_<hash>.npz`` keyed by the grasp module's source and the seed (sampling
    takes ~4-9 s on this machine, loading ~1 ms). Empty when GPG finds nothing."""
    import jfto_drake.grasp as GP
    from jfto_drake.grasp import GPGCfg, GraspCriteria, sample_gpg

    f = None if cache_dir is None else Path(cache_dir) / f"gpg_{source_hash(GP)}_s{seed}.npz"
    if f is not None and f.is_file():
        try:
            return np.load(f)["X_OG"].reshape(-1, 4, 4)
        except Exception:  # a damaged cache file: sample again
            pass
    try:
        base = GPGCfg()  # the defaults of sample_gpg_grasps, with mu = 0.5 stated
        gcfg = GPGCfg(**{**base.__dict__, "criteria": GraspCriteria(**{**base.criteria.__dict__, "mu": 0.5})})
        X_gpg = np.asarray(sample_gpg(P_O, gripper, gcfg, seed, normals_O=N_O).X_OG).reshape(-1, 4, 4)
    except Exception:  # GPG finding nothing is not fatal: human grasps remain
        return np.zeros((0, 4, 4))
    if f is not None:
        _atomic_save(f, lambda t: np.savez(t, X_OG=X_gpg))
    return X_gpg


#: a parallel-gripper grasp turned half a turn about its approach axis z_G: the same grasp
#: with the fingers swapped, reached with the wrist turned by pi
X_FLIP_Z = np.diag([-1.0, -1.0, 1.0, 1.0])


def grasp_candidates_O(demos, gripper, X_OG_human: np.ndarray, n_near: int = 32, n_spread: int | None = 256,
                       seed: int = 0, cache_dir: str | Path | None = None,
                       return_sources: bool = False, flipped: bool = True):
    """Grasp candidates for the initial guesses (K, 4, 4) in O.

    In this order: the human grasps mapped to the gripper; the ``n_near`` GPG grasps nearest
    to them (D_SE3); then ``n_spread`` more GPG grasps in a seeded random order (None: all of
    them). Only user inputs (the human grasps, the object's points) seed them. With
    ``flipped``, each GPG grasp is followed by its twin turned half a turn about z_G
    (:data:`X_FLIP_Z`; the same contacts, the wrist turned by pi: on cup the GPG grasps
    nearest the reachable ones were the flipped twins). With ``return_sources``: also the
    (K,) source of each ("human", "gpg_near_human", "gpg", and
    "...+flip" for a twin).
    """
    from jfto_drake.planning.starts import rank_grasps_near_human

    P_O, N_O = object_normals_O(demos)
    X_gpg = _gpg_grasps_cached(P_O, N_O, gripper, seed, None if cache_dir is None else Path(cache_dir))
    order = rank_grasps_near_human(X_gpg, X_OG_human)
    near = [int(i) for i in order[:n_near]]
    used = set(near)
    rest = np.array([i for i in order[n_near:] if int(i) not in used], dtype=np.int64)
    rng = np.random.default_rng(seed)
    n_rest = len(rest) if n_spread is None else min(n_spread, len(rest))
    spread = rng.choice(rest, size=n_rest, replace=False) if len(rest) else rest
    X = [np.asarray(X_OG_human, float).reshape(-1, 4, 4)]
    src = ["human"] * len(X[0])
    for idx, name in ((near, "gpg_near_human"), (list(spread), "gpg")):
        for i in idx:
            X.append(X_gpg[int(i)][None])
            src.append(name)
            if flipped:
                X.append((X_gpg[int(i)] @ X_FLIP_Z)[None])
                src.append(name + "+flip")
    X = np.concatenate(X) if len(src) else np.zeros((0, 4, 4))
    src = np.array(src, dtype=object)
    return (X, src) if return_sources else X


def grasp_validity_cached(X_OG: np.ndarray, demos, gripper, cache_dir: str | Path | None = None) -> np.ndarray:
    """(K,) bool: the verification's geometric grasp check (``check_grasp`` on the mesh points
    and normals) for every candidate, in one batched call; stored in ``cache_dir`` keyed by
    the poses and the grasp module's source (the check takes ~2-10 s for ~600 grasps)."""
    import jfto_drake.grasp as GP
    from jfto_drake.grasp import check_grasp

    X = np.asarray(X_OG, float).reshape(-1, 4, 4)
    if len(X) == 0:
        return np.zeros(0, bool)
    key = hashlib.sha256(np.ascontiguousarray(X).tobytes()).hexdigest()[:12]
    f = None if cache_dir is None else Path(cache_dir) / f"grasp_valid_{source_hash(GP)}_{key}.npy"

    def compute():
        P_O, N_O = object_normals_O(demos)
        return check_grasp(X, P_O, gripper, normals_O=N_O, every_test=False).valid

    return _per_grasp_cached(f, len(X), compute, bool)


def _per_grasp_cached(f: Path | None, n: int, compute, dtype) -> np.ndarray:
    """(n,) per-grasp values from the ``.npy`` file ``f`` when it holds n of them, else
    ``compute()`` stored there (``f`` None: computed, not stored)."""
    if f is not None and f.is_file():
        try:
            v = np.load(f)
            if v.shape == (n,):
                return v.astype(dtype)
        except Exception:
            pass
    v = np.asarray(compute(), dtype)
    if f is not None:
        _atomic_save(f, lambda t: np.save(t, v))
    return v


def grasp_geometry_rank_cached(geometry, X_OG: np.ndarray, cache_dir: str | Path | None = None) -> np.ndarray:
    """(K,) :meth:`GraspGeometry.rank <jfto_drake.grasp.grasp_geometry.GraspGeometry.rank>` of every
    candidate (0 within every bound of the smooth grasp tests, 1 all but flushness, 2 else), stored in
    ``cache_dir`` keyed by the poses, the tests' points, normals, gripper boxes, settings and grasp
    criteria (friction cone, contact tolerance and count), and the source of the modules that compute
    them (0.6-3.1 s for ~600 grasps: the planner's second pass ranks its starts by it)."""
    import jfto_drake.grasp.flushness as FL
    import jfto_drake.grasp.grasp_geometry as GGm

    X = np.asarray(X_OG, float).reshape(-1, 4, 4)
    if len(X) == 0:
        return np.zeros(0)
    h = hashlib.sha256()
    for a in (X, geometry.points_O.numpy(), None if geometry.normals_O is None else geometry.normals_O.numpy(),
              geometry.boxes.numpy(), geometry.region.numpy()):
        h.update(b"-" if a is None else np.ascontiguousarray(a).tobytes())
    h.update(repr((geometry.cfg, geometry.cos_cone, geometry.contact_tol, geometry.min_contact_points,
                   geometry.count_scale)).encode())                 # the grasp criteria the tests take
    f = None if cache_dir is None else Path(cache_dir) / f"grasp_geometry_rank_{source_hash(GGm, FL)}_{h.hexdigest()[:12]}.npy"
    return _per_grasp_cached(f, len(X), lambda: geometry.rank(X), float)


def carry_opening(demos, piper, X_OG: np.ndarray | None = None, clearance_m: float = 0.005) -> float:
    """Gripper opening while carrying (m): the object's width between the pads
    (``jfto_drake.grasp.grasp_width`` on the object points) plus ``clearance_m``, capped at
    the maximum opening.

    With ``X_OG`` (4, 4), at that grasp; without it, the median over the human grasps mapped
    to the gripper (the grasps a user brings: the opening the optimisation starts from).
    The maximum opening when no grasp holds object points between its pads.
    """
    from jfto_drake.grasp import grasp_width

    max_o = float(getattr(piper, "max_opening", 2 * piper.finger_travel))
    X = human_grasps_gripper_O(demos) if X_OG is None else np.asarray(X_OG, float).reshape(-1, 4, 4)
    w = grasp_width(X, demos.object_points_O, grasp_gripper(piper)) if len(X) else np.zeros(0)
    w = w[np.isfinite(w)]
    return max_o if len(w) == 0 else float(min(max_o, float(np.median(w)) + clearance_m))


def grasp_carry_opening(ctx, X_OG: np.ndarray) -> float:
    """The carrying opening at the planned grasp ``X_OG`` (:func:`carry_opening`); the context's
    ``opening`` for a context without demonstrations, robot or gripper geometry (a stand-in arm)."""
    demos, piper = getattr(ctx, "demos", None), getattr(ctx, "piper", None)
    if demos is None or piper is None or getattr(demos, "object_points_O", None) is None or \
            not (hasattr(piper, "max_opening") or hasattr(piper, "finger_travel")):
        return float(ctx.opening)
    return carry_opening(demos, piper, X_OG)


@dataclass
class ContextFactory:
    """Picklable recipe for a :class:`PlanningContext` (worker processes, Ray)."""

    task_dir: str
    model_cfg: ModelCfg
    problem_cfg: ProblemCfg
    cache_dir: str | None = None

    def __call__(self) -> PlanningContext:
        return load_context(self.task_dir, self.model_cfg, self.problem_cfg, self.cache_dir)[0]


def load_context(task_dir: str | Path, model_cfg: ModelCfg, problem_cfg: ProblemCfg,
                 cache_dir: str | Path | None = None, progress: Callable | None = None,
                 piper=None) -> tuple[PlanningContext, dict]:
    """Load demos, robot and models (training and caching them if needed) -> (context, info).

    ``info["stages_s"]``: wall seconds of the models' load or training (:func:`load_or_train`'s),
    the grasp candidates (GPG), their validity check and the rest of the context."""
    import time

    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.robot import Piper, PiperTorchFK

    clock = time.perf_counter
    t = clock()
    demos = DemoSet.load(task_dir)
    piper = piper or Piper()
    stages = {"demos_robot": clock() - t}
    X_h = human_grasps_gripper_O(demos)
    got: dict = {}

    def candidates(d: Path) -> None:
        """The grasp candidates (GPG) and their validity, stored in the cache folder ``d``."""
        t = clock()
        cands, sources = grasp_candidates_O(demos, grasp_gripper(piper), X_h, seed=model_cfg.seed,
                                            cache_dir=d, return_sources=True)
        t1 = clock()
        got.update(cands=cands, sources=sources, grasp_candidates=t1 - t,
                   valid=grasp_validity_cached(cands, demos, grasp_gripper(piper), d), candidate_validity=clock() - t1)

    t = clock()
    # a grasp model trained in a second process: the candidates are made here meanwhile
    models = load_or_train(task_dir, demos, piper, model_cfg, cache_dir, progress, while_waiting=candidates)
    stages.update(models.get("stages_s", {}), models_total=clock() - t)
    if progress is not None:   # the models are ready: planning starts (grasp candidates first)
        progress(0, 0, {"stage": "grasp candidates"})
    if not got:
        candidates(models["cache_dir"])
    cands, sources, valid = got["cands"], got["sources"], got["valid"]
    stages["grasp_candidates"], stages["candidate_validity"] = got["grasp_candidates"], got["candidate_validity"]
    t = clock()
    opening = carry_opening(demos, piper)
    from jfto_drake.planning.fk_cache import SharedFK

    # one FK pass per evaluation shared by the objective (X_WG) and the collision term (links)
    ctx = PlanningContext(demos=demos, piper=piper, fk=SharedFK(PiperTorchFK(piper), opening),
                          density=models["density"],
                          grasp_model=models["grasp_model"], field=models["field"], X_OG_human=X_h,
                          cfg=problem_cfg, X_OG_candidates=cands, opening=opening,
                          X_OG_candidate_sources=sources, X_OG_candidate_valid=valid,
                          cache_dir=models["cache_dir"])
    stages["context"] = clock() - t
    return ctx, {"cache_dir": str(models["cache_dir"]), "trained": models["trained"], "stages_s": stages}
