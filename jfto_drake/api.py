"""The public planning API: a task, a planner configured once, the user's constraints, one plan.

::

    import jfto_drake as jfto

    task = jfto.load_task("cup")                     # a benchmark name or a demonstration-set folder
    planner = jfto.Planner(task, solver="snopt", seed=0, quick=True)   # trains or loads the models
    planner.constrain(jfto.ObjectUpright(until_phase=0.4, tol_rad=0.15))
    planner.constrain(jfto.AvoidBox(center=(0.35, -0.1, 0.15), size=(0.1, 0.1, 0.3)))
    plan = planner.plan()                            # verified or not, with the reasons
    plan.success, plan.metrics, plan.report["user_constraints"]
    plan.show()                                      # Drake Meshcat on localhost
    plan.save("out/cup")                             # the folder `jfto plan` writes
    sim = plan.simulate()                            # simulation.json's fields

``jfto plan`` runs the same path (:meth:`Planner.plan`, :meth:`Plan.save`).
"""
from __future__ import annotations

import json
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from jfto_drake.errors import JftoError
from jfto_drake.threads import one_thread

#: the notebooks' smoke setting (``quick="tiny"``): small enough to train in about a minute, not
#: for judging plan quality
TINY_DENSITY = {"n_iters": 100, "fast_iters": 100, "fast_points": 512, "hidden": 32}
TINY_GRASP = {"epochs": 10}


@dataclass
class Task:
    """A demonstration set to plan for: ``name``, its folder ``dir`` and the loaded ``demos``
    (a :class:`~jfto_drake.data.demoset.DemoSet`)."""

    name: str
    dir: Path
    demos: Any = field(repr=False, default=None)

    def __str__(self) -> str:
        return f"Task({self.name!r}, {len(self.demos)} demonstrations, {self.dir})"

    def check(self, cheap: bool = False, figure: str | Path | None = None, **kwargs):
        """``jfto data check`` on this task: units, frames, the arm's reach over the object path,
        which phases no grasp can follow and why, detected contacts, the object's size against
        the gripper. Returns the :class:`~jfto_drake.data.check.CheckReport` (``.plannable``,
        ``.lines()``, ``.findings``, ``.failing_phases()``, ``.to_dict()``: the ``--json`` report);
        ``figure`` (a .png path) also writes the check's figure there (its path: the report's
        ``figure_path``). ``cheap=True`` is the
        geometric part ``jfto plan`` runs first (about a second); ``kwargs`` go to
        :func:`~jfto_drake.data.check.check_task`."""
        from jfto_drake.data.check import check_task, write_check_figure

        rep = check_task(self.demos, cheap=cheap, **kwargs)
        rep.task = self.name if self.dir is None else str(self.dir)
        if figure is not None:
            rep.figure_path = write_check_figure(rep, self.demos, figure)
        return rep


def load_task(name_or_dir, generate_into: str | Path | None = None) -> Task:
    """The benchmark task ``name_or_dir`` (``jfto tasks`` lists them) or a folder in the
    demonstration-set format (``data/README.md``).

    A benchmark task missing from this checkout is generated into ``generate_into`` (default:
    a ``tasks`` folder under ``$JFTO_CACHE`` or ``~/.cache/jfto_drake``).
    """
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import TASK_NAMES, resolve_task

    if isinstance(name_or_dir, Task):
        return name_or_dir
    try:
        d = resolve_task(name_or_dir)
    except FileNotFoundError as exc:
        if str(name_or_dir) not in TASK_NAMES:
            raise JftoError(str(exc)) from exc
        from jfto_drake.data.tasks.generate import generate

        from .planning.cache_dir import default_cache_dir

        root = Path(generate_into) if generate_into is not None else default_cache_dir() / "tasks"
        d = root / str(name_or_dir)
        if not (d / "task.json").is_file():
            generate(root, [str(name_or_dir)])
    name = str(name_or_dir) if not Path(str(name_or_dir)).is_dir() else Path(d).name
    return Task(name=name, dir=Path(d), demos=DemoSet.load(d))


def _model_cfg(quick):
    from jfto_drake.task_models import ModelCfg

    if isinstance(quick, ModelCfg):
        return quick
    if quick == "tiny":
        return ModelCfg(density=dict(TINY_DENSITY), grasp=dict(TINY_GRASP))
    if quick is True or quick == "quick":
        return ModelCfg.quick()
    if quick is False or quick is None or quick == "full":
        return ModelCfg()
    raise JftoError(f"quick must be False (full models), True (small models), 'tiny' or a ModelCfg; got {quick!r}")


class Planner:
    """A planner for one task, configured once; add constraints with :meth:`constrain`, then :meth:`plan`.

    Args:
        task: a :class:`Task`, a benchmark name or a demonstration-set folder.
        solver: "snopt", "ipopt", "nlopt" or "adam" (Adam: the user constraints are penalties,
            then verified like every plan).
        method: "joint" (JFTO), "sequential" or "distance" (the baselines).
        seed: the starts' order and the models' training seed (it replaces a given ``ModelCfg``'s
            ``seed``): each seed is an independent run with its own density, grasp model and field.
        quick: False (full models), True (small, fast models), "tiny" (smoke runs) or a ``ModelCfg``.
        cache: the model cache folder (default ``$JFTO_CACHE`` or ``~/.cache/jfto_drake``).
        n_starts: initial guesses; waypoints: T + 1.
        planner_cfg, problem: a ``PlannerCfg`` / ``ProblemCfg`` for settings not named here.
        progress: ``progress(done, total, info)`` during training and solving.

    The models are trained (or loaded from the cache) here, once; every :meth:`plan` reuses them.
    Training and planning run on one torch / BLAS thread (:func:`jfto_drake.threads.one_thread`).
    """

    def __init__(self, task, solver: str = "snopt", method: str = "joint", seed: int = 0, quick=False,
                 cache: str | Path | None = None, n_starts: int = 4, waypoints: int = 33,
                 planner_cfg=None, problem=None, progress: Callable | None = None):
        from jfto_drake.task_models import load_context
        from jfto_drake.planning.planner import PlannerCfg
        from jfto_drake.planning.problem import ProblemCfg

        self.task = load_task(task)
        self.models = replace(_model_cfg(quick), seed=int(seed))   # the seed trains the models too
        self.problem = problem or ProblemCfg(n_waypoints=int(waypoints))
        if problem is not None and waypoints != 33 and problem.n_waypoints != waypoints:
            self.problem = replace(problem, n_waypoints=int(waypoints))
        base = planner_cfg or PlannerCfg()
        self.cfg = replace(base, method=method, solver=solver, seed=int(seed), n_starts=int(n_starts))
        self.cache = None if cache is None else str(cache)
        self.progress = progress
        self.constraints: list = []
        t0 = time.perf_counter()
        with one_thread():
            self.ctx, self._load_info = load_context(self.task.dir, self.models, self.problem, self.cache, progress)
        self.load_s = time.perf_counter() - t0
        self._obstacle_ctx: dict = {}
        self._path_checker, self._starts = None, None

    @classmethod
    def from_context(cls, ctx, name: str = "context", solver: str = "snopt", method: str = "joint", seed: int = 0,
                     n_starts: int = 4, planner_cfg=None, path_checker: Callable | None = None,
                     starts: list | None = None, progress: Callable | None = None) -> "Planner":
        """A planner on a built :class:`~jfto_drake.planning.problem.PlanningContext` (models of
        one's own, or stand-ins): nothing is loaded or trained. ``path_checker(q, X_OG)`` and
        ``starts`` replace the Drake geometry check and the initial guesses (see
        :func:`jfto_drake.planning.planner.plan`)."""
        from jfto_drake.planning.planner import PlannerCfg

        self = cls.__new__(cls)
        self.task = Task(name=name, dir=None, demos=ctx.demos)
        self.models = self.problem = self.cache = None
        base = planner_cfg or PlannerCfg()
        self.cfg = replace(base, method=method, solver=solver, seed=int(seed), n_starts=int(n_starts))
        self.progress = progress
        self.constraints = []
        self.ctx, self._load_info, self.load_s = ctx, {"trained": False, "cache_dir": None}, 0.0
        self._obstacle_ctx = {}
        self._path_checker, self._starts = path_checker, starts
        return self

    def constrain(self, *constraints) -> "Planner":
        """Add user constraints (``jfto_drake.constraints``: ``ObjectUpright``, ``AvoidBox``,
        ``FinalConfiguration``, ``DrakeHook``, ...) to every later :meth:`plan`; returns the planner."""
        from jfto_drake.constraints import ConstraintError, UserConstraint

        for c in constraints:
            if not isinstance(c, UserConstraint):
                raise ConstraintError(f"{c!r} is not a constraint; use one of jfto_drake.constraints "
                                      "(or DrakeHook(fn) for your own pydrake constraints)")
            if any(c.name == o.name for o in self.constraints):
                raise ConstraintError(f"a constraint named {c.name!r} is already added; give it another name=")
            self.constraints.append(c)
        return self

    def clear_constraints(self) -> "Planner":
        """Remove every user constraint."""
        self.constraints = []
        return self

    def _context(self):
        """The planning context, with the user's extra obstacles in its distance field (so in the
        collision cost S_C and the scene-clearance rows too)."""
        from jfto_drake.constraints import ObstacleField, obstacles_of

        obs = obstacles_of(self.constraints)
        if not obs or self.ctx.field is None:  # no scene field (a stand-in's own collision score): rows only
            return self.ctx
        key = tuple(id(o) for o in obs)
        if key not in self._obstacle_ctx:
            self._obstacle_ctx = {key: replace(self.ctx, field=ObstacleField(self.ctx.field, obs))}
        return self._obstacle_ctx[key]

    def plan(self, **cfg_overrides) -> "Plan":
        """Plan, verify (the user constraints too) and return a :class:`Plan`.

        ``cfg_overrides`` replace ``PlannerCfg`` fields for this call (e.g. ``n_starts=1``).
        A plan that breaks a constraint comes back with ``success`` False and a failure naming
        it and the phases. Constraints that contradict each other or the joint limits outright
        (:func:`~jfto_drake.constraints.find_conflicts`) raise :class:`~jfto_drake.constraints.ConstraintError`
        naming them and the phases, before any solve.
        """
        from jfto_drake.constraints import ConstraintError, find_conflicts
        from jfto_drake.planning.planner import PlannerConfigError, plan
        from jfto_drake.planning.report import build_report, density_smoothing

        cfg = replace(self.cfg, **cfg_overrides, user_constraints=tuple(self.constraints))
        if self.constraints and cfg.parameterization == "bspline":
            raise PlannerConfigError("user constraints are added to the waypoint programs only; use "
                                     "parameterization='waypoints' (the default) with constraints")
        ctx = self._context()
        conflicts = find_conflicts(ctx, self.constraints)
        if conflicts:
            raise ConstraintError("no plan can meet these constraints together (nothing was solved):\n  "
                                  + "\n  ".join(conflicts))
        t0 = time.perf_counter()
        factory = None
        if cfg.workers > 1 or cfg.ray_address:
            if self.constraints:
                raise PlannerConfigError("user constraints are solved in this process; use workers=1 and no Ray")
            from jfto_drake.task_models import ContextFactory

            factory = ContextFactory(str(self.task.dir), self.models, self.problem, self.cache)
        with one_thread():
            result = plan(ctx, cfg, ctx_factory=factory, progress=self.progress, path_checker=self._path_checker,
                          starts=self._starts)
        report = build_report(result, self.task.name, cfg.method, cfg.solver, cfg.seed,
                              extra_timing={"load_models_s": self.load_s, "models_trained": self._load_info["trained"],
                                            "load_stages_s": self._load_info.get("stages_s")})
        report["model_cache"] = self._load_info["cache_dir"]
        report["density_smoothing"] = density_smoothing(getattr(ctx, "density", None))
        report["task_dir"] = None if self.task.dir is None else str(Path(self.task.dir).resolve())
        windows = ctx.collision_windows() if hasattr(ctx, "collision_windows") else None
        if windows is not None:  # the lift-off window and the contact phases, and where each came from
            report["collision_windows"] = windows.to_dict()
        if self.constraints:
            report["user_constraints_mode"] = (
                "penalties in Adam's score, then checked by the verification" if cfg.solver == "adam"
                else f"constraints of the {cfg.solver.upper()} program, then checked by the verification")
        report["timing"]["plan_s"] = time.perf_counter() - t0
        return Plan(report=report, result=result, ctx=ctx, task=self.task, constraints=list(self.constraints))


@dataclass
class Plan:
    """A plan and everything about it: ``report`` (report.json's fields), ``result`` (the planner's
    ``PlanResult``), the context it was planned in and the constraints it was planned with."""

    report: dict
    result: Any = field(repr=False)
    ctx: Any = field(repr=False)
    task: Task = field(repr=False)
    constraints: list = field(default_factory=list, repr=False)
    dir: Path | None = None

    @property
    def success(self) -> bool:
        """Whether the plan passed every check of the verification (the user constraints too)."""
        return bool(self.report["success"])

    @property
    def metrics(self) -> dict:
        """report.json's ``metrics`` (avg_dist_diff_m, avg_rot_diff_rad, avg_log_density, ...)."""
        return self.report["metrics"]

    @property
    def failures(self) -> list[str]:
        """Why the plan is not a success (empty when it is)."""
        return list(self.report["verification"]["failures"])

    @property
    def user_constraints(self) -> list[dict]:
        """Each user constraint's check: name, satisfied, worst_violation, where_phase."""
        return list(self.report.get("user_constraints", []))

    @property
    def q(self) -> np.ndarray:
        """(T+1, 6) joint angles, rad."""
        return np.asarray(self.result.q, float)

    @property
    def X_OG(self) -> np.ndarray:
        """(4, 4) the grasp: the gripper frame G in the object frame."""
        return np.asarray(self.result.X_OG, float)

    @property
    def X_WO(self) -> np.ndarray:
        """(T+1, 4, 4) the carried object's poses along the plan."""
        return np.asarray(self.result.X_WO, float)

    @property
    def t_s(self) -> np.ndarray:
        return np.asarray(self.result.t_s, float)

    @property
    def phase(self) -> np.ndarray:
        return np.asarray(self.result.phase, float)

    def __repr__(self) -> str:
        m = self.metrics
        return (f"Plan({self.task.name}, {self.report['method']}/{self.report['solver']}, success={self.success}, "
                f"avg_dist={m.get('avg_dist_diff_m')}, user constraints: "
                f"{sum(c['satisfied'] for c in self.user_constraints)}/{len(self.user_constraints)} held)")

    def save(self, out_dir: str | Path, html: bool = False) -> Path:
        """Write the plan folder ``jfto plan`` writes (``report.json``, ``plan.npz``, and with ``html``
        a self-contained ``scene.html``); returns it. A scene that cannot be drawn does not stop the
        save: report.json's ``scene_html_error`` says why."""
        from jfto_drake.planning.report import write_outputs

        d = Path(out_dir)
        write_outputs(d, self.report, self.result)
        if html:
            try:
                self.write_html(d / "scene.html")
            except Exception as exc:  # noqa: BLE001 - the plan stands without its picture; say so
                self.report["scene_html_error"] = f"{type(exc).__name__}: {exc}"
                (d / "report.json").write_text(json.dumps(self.report, indent=2) + "\n", encoding="utf-8")
        self.dir = d
        return d

    def _scene_kwargs(self, simulation: dict | None = None) -> dict:
        """The scene around the plan for the viewers; with ``simulation`` (what :meth:`simulate`
        returned) the simulated object and arm at the plan's waypoint times too."""
        demos = self.ctx.demos
        kw = dict(X_OG=self.X_OG, object_mesh=demos.object_mesh, object_points_O=demos.object_points_O,
                  scene_points_W=demos.scene_points_W, X_WO_demos=[d.X_WO for d in demos], opening=self.ctx.opening)
        if simulation is not None:
            X_wp = np.asarray(simulation["object_trajectory"]["X_WO"])
            t_wp = np.asarray(simulation["object_trajectory"]["t"])
            rec = simulation["recording"]
            rows = np.clip(np.searchsorted(np.asarray(rec["t"]), t_wp), 0, len(rec["q"]) - 1)
            kw.update(X_WO_sim=X_wp, t_sim=t_wp, q_sim=np.asarray(rec["q"])[rows])
        return kw

    def write_html(self, path: str | Path, simulation: dict | None = None) -> Path:
        """A self-contained HTML page of the plan (the ``scene.html`` of :meth:`save`), with the
        simulated execution when ``simulation`` (what :meth:`simulate` returned) is given; returns
        the path."""
        from jfto_drake.viz import static_plan_html

        return Path(static_plan_html(Path(path), self.ctx.piper, self.q, self.t_s, **self._scene_kwargs(simulation)))

    def show(self, meshcat=None, simulation: dict | None = None):
        """Draw the plan (robot animation, object, scene, demonstrations, the user's obstacles in red)
        into ``meshcat`` (default: a new Drake Meshcat on localhost); returns the Meshcat.

        ``simulation`` (what :meth:`simulate` returned) adds the simulated execution."""
        from jfto_drake.constraints import obstacles_of
        from jfto_drake.viz.meshcat_scene import add_point_cloud, new_meshcat
        from jfto_drake.viz.static import draw_plan

        meshcat = meshcat or new_meshcat()
        draw_plan(meshcat, self.ctx.piper, self.q, self.t_s, **self._scene_kwargs(simulation))
        for k, o in enumerate(obstacles_of(self.constraints)):
            add_point_cloud(meshcat, f"/user_obstacles/{k}", o.surface_points(), rgba=(0.9, 0.1, 0.1, 1.0))
        return meshcat

    def simulate(self, cfg=None, out_dir: str | Path | None = None, mass_kg: float | None = None) -> dict:
        """Run the Drake simulation of the plan (``jfto simulate``): returns simulation.json's fields
        (``held``, ``slip_m``, ``slip_rad``, ``tracking``, ``unexpected_contacts``,
        ``failure_reasons``, ``holding_margin``, ``metrics``, ...). ``cfg``: a
        :class:`~jfto_drake.sim.config.SimCfg` (``jfto.SimCfg``: grip force, record rate, ...);
        ``mass_kg`` overrides the task's object mass (``jfto simulate --mass``). The plan is saved
        first (to ``out_dir``, its :meth:`save` folder, or a temporary one) and simulation.json
        is written there. The user's extra obstacles are not simulated (the scene is the task's)."""
        from jfto_drake.sim.job import simulate_dir

        if self.task.dir is None:
            raise JftoError("simulate() needs the task's folder (the scene to simulate); this plan was made by "
                            "Planner.from_context without one: plan with Planner(task) instead")
        if out_dir is not None or self.dir is None:
            self.save(out_dir if out_dir is not None else tempfile.mkdtemp(prefix="jfto_plan_"))
        out, _, _ = simulate_dir(self.dir, task=str(self.task.dir), cfg=cfg, piper=self.ctx.piper,
                                 density=self.ctx.density, mass_kg=mass_kg)
        return out

    def tilt_rad(self, axis_O=None, direction_W=(0.0, 0.0, 1.0)) -> np.ndarray:
        """(T+1,) angle (rad) between the object's axis ``axis_O`` and ``direction_W`` along the plan;
        ``axis_O`` None: the axis that pointed along ``direction_W`` at the first demonstration's start."""
        from jfto_drake.constraints import ObjectOrientationCone

        c = ObjectOrientationCone(direction_W, 0.1, axis_O)
        c.bind(self.ctx)
        return c.tilt_rad(self.X_WO)
