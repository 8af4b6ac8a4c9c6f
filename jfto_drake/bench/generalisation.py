"""The generalisation suite: tasks nobody tuned the planner on, built the way a user builds one.

:func:`build_suite` writes seven demonstration sets into a directory the caller names, using
only the public API (``DemoSet``, ``Demonstration``, ``TaskMetadata``) and the task-space
generator ``jfto_drake.data.tasks.human_motion`` (a human arm moves the object; the Piper
plays no part in making them):

============================  =======================================  ==========================================
task                          object                                   motion and scene
============================  =======================================  ==========================================
``gen_shelf_bottle``          YCB mustard bottle (else a bottle)       place it on a shelf board on the left
``gen_handover_can``          YCB tomato soup can (else a can)         hand it over: held out in the air at the end
``gen_stir_spatula``          a wooden spatula (procedural)            stir in a pot, tool pitched into it
``gen_insert_peg``            a peg (procedural)                       insert into a holder's hole
``gen_turnover_box``          a juice box (procedural)                 turn it upside down and set it down
``gen_obstacle_hammer``       YCB hammer (else a mallet)               carry it over a wall
``gen_farside_drill``         YCB power drill (else a spray bottle)    a target on the far side of the robot
============================  =======================================  ==========================================

The YCB meshes are read at run time from ``ycb_dir`` (default ``../shared/reference/ycb``
beside the repository, when present) and written only into the generated task folders;
without them the procedural stand-ins are used, so the suite builds in any clone. The
tasks' metadata says which object was used (``extra.suite``). Nothing the planner reads
comes from the generator: the demonstrations carry X_WO and the human's grasp X_WH only.

:func:`run_generalisation` plans each task (``jfto plan``'s job, resumable like the other
bench parts), simulates the plan, and returns one row per task and seed: verified, held in
simulation, errors against the closest demonstration, log-density, time, and the failure
reason from ``report.json`` for a failed plan.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from jfto_drake import geometry as G
from jfto_drake.data import mesh as M
from jfto_drake.data.tasks import human_motion as H

SUITE_VERSION = 2
N_DEMOS = 10
N_OBJECT_POINTS = 3000
TASKS = ("gen_handover_can", "gen_shelf_bottle", "gen_insert_peg", "gen_obstacle_hammer", "gen_turnover_box",
         "gen_farside_drill", "gen_stir_spatula")
#: the demonstrator stands beside the robot, to its right (shoulder 45 cm above the table)
DEFAULT_ARM = H.HumanArm(shoulder_W=(0.12, -0.30, 0.45), reach_m=0.68)


def default_ycb_dir() -> Path:
    return Path(__file__).resolve().parents[3] / "shared" / "reference" / "ycb"


# -- objects ------------------------------------------------------------------------------
def _bottom_centred(V: np.ndarray) -> np.ndarray:
    lo, hi = V.min(0), V.max(0)
    return V - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]


def _ycb(ycb_dir: Path | None, name: str, file: str = "mesh.obj") -> M.Mesh | None:
    if ycb_dir is None:
        return None
    f = Path(ycb_dir) / name / file
    from jfto_drake.perception.obj import read_obj

    return read_obj(f) if f.is_file() else None


def _bottle() -> M.Mesh:
    prof = np.array([[0.0, 0.0], [0.030, 0.0], [0.032, 0.01], [0.032, 0.13], [0.018, 0.16], [0.012, 0.19], [0.0, 0.19]])
    return M.revolve(prof, n_seg=32, cap_bottom=False, cap_top=False)


def _can() -> M.Mesh:
    return M.transform(M.cylinder(0.033, 0.10, 32), M.pose(None, (0, 0, 0.05)))


def _spatula() -> M.Mesh:   # handle along x_O, origin at the handle's centre
    return M.merge([M.box((0.20, 0.022, 0.022)), M.box((0.07, 0.045, 0.008), (0.13, 0.0, 0.0))])


def _peg() -> M.Mesh:
    return M.transform(M.cylinder(0.011, 0.10, 24), M.pose(None, (0, 0, 0.05)))


def _juice_box() -> M.Mesh:
    return M.box((0.06, 0.045, 0.12), (0.0, 0.0, 0.06))


def _mallet() -> M.Mesh:    # lying flat, handle along x_O, origin at the handle's centre
    return M.merge([M.box((0.22, 0.026, 0.026)), M.box((0.05, 0.11, 0.04), (0.135, 0.0, 0.007))])


def _spray_bottle() -> M.Mesh:
    body = M.revolve(np.array([[0.0, 0.0], [0.032, 0.0], [0.032, 0.15], [0.014, 0.17], [0.0, 0.17]]), 32, False, False)
    head = M.box((0.06, 0.028, 0.035), (0.015, 0.0, 0.19))
    return M.merge([body, head])


def _hammer_O(V: np.ndarray) -> np.ndarray:
    """YCB hammer vertices in a frame with x_O along the handle toward the head, z up, origin at
    the handle's centre (the mesh lies flat with the handle along its y)."""
    y = V[:, 1]
    lo, hi = y.min(), y.max()
    bins = np.linspace(lo, hi, 21)
    wid = np.array([np.ptp(V[(y >= a) & (y <= b), 0]) if np.any((y >= a) & (y <= b)) else 0.0
                    for a, b in zip(bins[:-1], bins[1:])])
    head_at_hi = wid[-4:].mean() > wid[:4].mean()
    handle = wid < 0.05
    ys = 0.5 * (bins[:-1] + bins[1:])[handle]
    c_y = 0.5 * (ys.min() + ys.max())
    sel = np.abs(y - c_y) < 0.03
    c = np.array([np.median(V[sel, 0]), c_y, V[:, 2].min()])
    R = M.rot("z", -np.pi / 2 if head_at_hi else np.pi / 2)   # handle direction (toward the head) -> +x_O
    P = (V - c) @ R.T
    P[:, 2] -= 0.5 * np.ptp(P[:, 2])                          # origin mid-height of the lying tool
    return P


# -- scenes -------------------------------------------------------------------------------
def table_points(rng: np.random.Generator, spacing: float = 0.01) -> np.ndarray:
    """The table top z = 0 in front of the robot, a grid with 1 mm noise in z."""
    x, y = np.meshgrid(np.arange(0.08, 0.75, spacing), np.arange(-0.45, 0.45 + 1e-9, spacing), indexing="ij")
    P = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    P[:, 2] += rng.normal(0.0, 0.001, len(P))
    return P


def fixture_points(meshes: list[M.Mesh], rng: np.random.Generator, per_m2: float = 40000.0) -> np.ndarray:
    """Surface samples of the fixtures (about one per 0.25 cm^2)."""
    out = []
    for V, F in meshes:
        n = max(int(M.triangle_areas(V, F).sum() * per_m2), 200)
        out.append(M.sample_surface(V, F, n, rng))
    return np.concatenate(out) if out else np.zeros((0, 3))


def _pot(c, r: float = 0.09, h: float = 0.10) -> M.Mesh:
    prof = np.array([[0.0, 0.0], [r, 0.0], [r, h], [r - 0.006, h], [r - 0.006, 0.006], [0.0, 0.006]])
    return M.transform(M.revolve(prof, 40, False, False), M.pose(None, c))


def _holder_points(c, rng, size=(0.08, 0.08, 0.06), hole_r: float = 0.018, hole_bottom: float = 0.015) -> np.ndarray:
    """A block with a vertical hole: its sides, its top outside the hole, the hole's wall and bottom."""
    sx, sy, sz = size
    V, F = M.box(size, (0, 0, sz / 2))
    P = fixture_points([(V, F)], rng)
    P = P[~((P[:, 2] > sz - 1e-6) & (np.hypot(P[:, 0], P[:, 1]) < hole_r))]
    a = rng.uniform(0, 2 * np.pi, 1500)
    z = rng.uniform(hole_bottom, sz, 1500)
    wall = np.c_[hole_r * np.cos(a), hole_r * np.sin(a), z]
    rr = hole_r * np.sqrt(rng.uniform(0, 1, 300))
    b = rng.uniform(0, 2 * np.pi, 300)
    bottom = np.c_[rr * np.cos(b), rr * np.sin(b), np.full(300, hole_bottom)]
    return np.concatenate([P, wall, bottom]) + np.asarray(c, float)


def _rest_blocks(V: np.ndarray, x_at: tuple, lift: float, size=(0.04, 0.06)) -> list[M.Mesh]:
    """Blocks under a lying object (vertices ``V`` in O, its origin ``-min z`` above its lowest
    point), centred at ``x_at`` along x_O: each reaches up to the object's underside there when
    the lowest point is ``lift`` above the table (the mesh in O; place it with the object's pose)."""
    z_low = V[:, 2].min()
    out = []
    for x in x_at:
        sel = np.abs(V[:, 0] - x) < size[0] / 2
        under = V[sel, 2].min() if np.any(sel) else z_low
        h = lift + under - z_low
        out.append(M.box((size[0], size[1], h), (x, 0.0, z_low - lift + h / 2)))
    return out


# -- grasps -------------------------------------------------------------------------------
def _frame(p, y, z) -> np.ndarray:
    return G.make_pose(_axes_yz(y, z), np.asarray(p, float))


def _axes_yz(y, z) -> np.ndarray:
    z = np.asarray(z, float) / np.linalg.norm(z)
    y = np.asarray(y, float) - np.dot(y, z) * z
    y /= np.linalg.norm(y)
    return np.stack([np.cross(y, z), y, z], axis=1)


def side_grasp_W(p_W, shoulder_W, tilt_down: float = 0.35) -> np.ndarray:
    """A pinch at ``p_W`` approaching from the shoulder's side, horizontal turned ``tilt_down`` rad down."""
    d = np.asarray(p_W, float) - np.asarray(shoulder_W, float)
    d[2] = 0.0
    d /= np.linalg.norm(d)
    z = np.cos(tilt_down) * d + np.sin(tilt_down) * np.array([0.0, 0.0, -1.0])
    return _frame(p_W, np.cross([0.0, 0.0, 1.0], d), z)


def top_grasp_W(p_W, closing_W) -> np.ndarray:
    """A pinch at ``p_W`` from above, closing along ``closing_W`` (horizontal)."""
    return _frame(p_W, closing_W, [0.0, 0.0, -1.0])


def _surface(V, F, n: int = 6000) -> np.ndarray:
    return M.sample_surface(V, F, n, np.random.default_rng(0))


def narrowest_slice_O(P_O: np.ndarray, z_range: tuple) -> tuple[float, np.ndarray, float]:
    """(height, closing direction in the xy plane, width): the horizontal slice of the standing
    object in ``z_range`` (fractions of its height) whose narrowest width is smallest."""
    h = P_O[:, 2].max()
    best = (np.inf, None, None)
    for z in np.linspace(z_range[0] * h, z_range[1] * h, 12):
        S = P_O[np.abs(P_O[:, 2] - z) < 0.006, :2]
        if len(S) < 20:
            continue
        for a in np.linspace(0, np.pi, 36, endpoint=False):
            u = np.array([np.cos(a), np.sin(a)])
            w = np.ptp(S @ u)
            if w < best[0]:
                best = (w, z, u)
    if best[1] is None:
        raise ValueError("narrowest_slice_O: no slice of the object in range")
    return float(best[1]), np.r_[best[2], 0.0], float(best[0])


# -- the task definitions -----------------------------------------------------------------
@dataclass
class SuiteTask:
    """One task of the suite, built per demonstration by :func:`build_task`."""

    name: str
    description: str
    motion: str
    mesh: M.Mesh
    object_source: str
    scene_W: np.ndarray
    rest: Callable                 # rng -> X_WO0 (the object's rest pose of one demonstration)
    grasp: Callable                # (X_WO0, rng) -> X_WH at t = 0
    keyframes: Callable            # X_WO0 -> list of Keyframe
    duration_s: float = 5.0
    mass_kg: float = 0.2
    arm: H.HumanArm = field(default_factory=lambda: DEFAULT_ARM)
    neutral: Callable | None = None    # (X_WH0) -> the wrist box's neutral hand rotation
    variability: H.Variability = field(default_factory=H.Variability)


def _yaw_pose(p, yaw, R_extra=None) -> np.ndarray:
    R = M.rot("z", yaw) if R_extra is None else M.rot("z", yaw) @ R_extra
    return G.make_pose(R, np.asarray(p, float))


def _jitter(rng, p, xy: float = 0.015) -> np.ndarray:
    return np.asarray(p, float) + np.r_[rng.uniform(-xy, xy, 2), 0.0]


def suite_tasks(ycb_dir: Path | None = None, seed: int = 0) -> list[SuiteTask]:
    """The suite's task definitions (meshes read from ``ycb_dir`` where present)."""
    rng = np.random.default_rng([seed, 1])
    tab = table_points(rng)
    arm = DEFAULT_ARM
    sh = np.asarray(arm.shoulder_W, float)
    out = []

    # 1. a bottle onto a shelf board on the left
    ycb = _ycb(ycb_dir, "YcbMustardBottle")
    V, F = (_bottom_centred(ycb[0]), ycb[1]) if ycb is not None else _bottle()
    src = "ycb:YcbMustardBottle" if ycb is not None else "procedural:bottle"
    shelf = [M.box((0.18, 0.24, 0.02), (0.37, 0.17, 0.11)), M.box((0.18, 0.02, 0.10), (0.37, 0.06, 0.05)),
             M.box((0.18, 0.02, 0.10), (0.37, 0.28, 0.05))]
    zb, ub, _ = narrowest_slice_O(_surface(V, F), (0.35, 0.65))

    def shelf_grasp(X, r, zb=zb, ub=ub):
        g = side_grasp_W(X[:3, :3] @ [0, 0, zb] + X[:3, 3], sh, 0.3)
        return g

    out.append(SuiteTask("gen_shelf_bottle", "pick a bottle off the table and place it on a shelf board on the left",
                         "place on a shelf", (V, F), src, np.concatenate([tab, fixture_points(shelf, rng)]),
                         rest=lambda r: _yaw_pose(_jitter(r, (0.30, -0.20, 0.0)), r.uniform(-0.2, 0.2)),
                         grasp=shelf_grasp,
                         keyframes=lambda X: H.place(X, (0.37, 0.17, 0.12), height=0.16),
                         duration_s=5.0, mass_kg=0.35))

    # 2. a can handed over: held out in the air at the end
    ycb = _ycb(ycb_dir, "YcbTomatoSoupCan")
    V, F = (_bottom_centred(ycb[0]), ycb[1]) if ycb is not None else _can()
    src = "ycb:YcbTomatoSoupCan" if ycb is not None else "procedural:can"
    hc = float(np.ptp(V[:, 2]))

    def handover(X):   # lift, carry up and forward, hold it out toward the receiver
        return H.lift(X, 0.08) + [H.Keyframe(0.5, (0.38, -0.02, 0.18), None, 0.8),
                                  H.Keyframe(0.8, (0.45, 0.04, 0.22), None, 0.3),
                                  H.Keyframe(1.0, (0.48, 0.05, 0.22), None, 0.0)]

    out.append(SuiteTask("gen_handover_can", "pick up a can and hand it over: held out in the air in front",
                         "hand over", (V, F), src, tab,
                         rest=lambda r: _yaw_pose(_jitter(r, (0.28, -0.22, 0.0)), r.uniform(-np.pi, np.pi)),
                         grasp=lambda X, r: side_grasp_W(X[:3, 3] + [0, 0, 0.6 * hc], sh, 0.4),
                         keyframes=handover, duration_s=4.5, mass_kg=0.35))

    # 3. a spatula lying across two rest blocks, dipped into a pot and stirred
    V, F = _spatula()
    pitch = 1.0
    pot_c = np.array([0.40, 0.12, 0.0])
    blocks_at = (-0.07, 0.13)

    def spat_rest(r):
        return _yaw_pose(_jitter(r, (0.30, -0.20, 0.04 + 0.011)), r.uniform(-0.15, 0.15))

    def spat_scene():
        X = spat_rest(np.random.default_rng([seed, 3]))
        bl = [M.transform(M.box((0.04, 0.06, 0.04), (a, 0.0, -0.011 - 0.02)), X) for a in blocks_at]
        return np.concatenate([tab, fixture_points([_pot(pot_c)] + bl, rng)])

    R_stir = M.rot("y", pitch)
    paddle = np.array([0.13, 0.0, 0.0])
    origin_c = pot_c + [0.0, 0.0, 0.05] - R_stir @ paddle   # the paddle 5 cm above the pot's bottom

    out.append(SuiteTask("gen_stir_spatula", "take a spatula from its rest and stir in a pot on the left",
                         "stir", (V, F), "procedural:spatula", spat_scene(),
                         rest=spat_rest,
                         grasp=lambda X, r: top_grasp_W(X[:3, :3] @ [-0.03, 0, 0.011] + X[:3, 3], X[:3, 1]),
                         keyframes=lambda X: H.stir(X, origin_c, radius=0.025, turns=2.0,
                                                    R_W=M.rot("z", float(np.arctan2(X[1, 0], X[0, 0]))) @ R_stir),
                         duration_s=6.0, mass_kg=0.08))

    # 4. a peg into a holder's hole
    V, F = _peg()
    hole = np.array([0.40, 0.10, 0.06])
    out.append(SuiteTask("gen_insert_peg", "pick up a peg and insert it 4 cm into the hole of a holder",
                         "insert into a holder", (V, F), "procedural:peg",
                         np.concatenate([tab, _holder_points(hole - [0, 0, 0.06], rng)]),
                         rest=lambda r: _yaw_pose(_jitter(r, (0.28, -0.18, 0.0)), 0.0),
                         grasp=lambda X, r: side_grasp_W(X[:3, 3] + [0, 0, 0.085], sh, 0.5),
                         keyframes=lambda X: H.insert(X, hole, depth=0.04, goal_R_W=np.eye(3), height=0.14),
                         duration_s=5.0, mass_kg=0.05,
                         variability=H.Variability(path_std_m=0.008)))

    # 5. a juice box turned upside down about the approach axis (forearm roll) and set down
    V, F = _juice_box()
    box_p = np.array([0.30, -0.15, 0.0])
    d = box_p - sh
    d[2] = 0.0
    d /= np.linalg.norm(d)
    yaw_box = float(np.arctan2(d[1], d[0]))

    def box_grasp(X, r):
        return _frame(X[:3, 3] + [0, 0, 0.06], X[:3, 1], X[:3, 0])   # approach along x_O (horizontal), close along y_O

    out.append(SuiteTask("gen_turnover_box", "turn a juice box upside down and set it down a little to the left",
                         "turn upside down", (V, F), "procedural:juice_box", tab,
                         rest=lambda r: _yaw_pose(_jitter(r, box_p, 0.01), yaw_box + r.uniform(-0.1, 0.1)),
                         grasp=box_grasp,
                         keyframes=lambda X: H.turn_over(X, X[:3, 3] + [0.02, 0.12, 0.0], axis_W=X[:3, 0],
                                                         angle=np.pi, height=0.12, drop_z=0.12),
                         neutral=lambda X_WH0: G.so3_exp(0.5 * np.pi * X_WH0[:3, 2]) @ X_WH0[:3, :3],
                         duration_s=5.0, mass_kg=0.2))

    # 6. a hammer carried over a wall
    ycb = _ycb(ycb_dir, "YcbHammer", "collision_vhacd.obj")
    if ycb is not None:
        V, F, src = _hammer_O(ycb[0]), ycb[1], "ycb:YcbHammer (collision_vhacd)"
    else:
        (V, F), src = _mallet(), "procedural:mallet"
    # it lies on two rest blocks, at the start and at the goal: on the table top a pinch from
    # above puts the fingertips (2.3 cm past the pads' centre) below a 3 cm thick handle
    zh, th = -V[:, 2].min(), float(np.ptp(V[:, 2]))
    lift_h, carry_W = 0.04, np.array([0.0, 0.40, 0.0])
    hammer_start = np.array([0.30, -0.20, lift_h + zh])
    hammer_blocks = _rest_blocks(V, (V[:, 0].min() + 0.03, V[:, 0].max() - 0.03), lift_h)
    X_h = _yaw_pose(hammer_start, 0.0)
    wall = [M.box((0.30, 0.03, 0.16), (0.32, 0.0, 0.08))]
    wall += [M.transform(b, X_h) for b in hammer_blocks]
    wall += [M.transform(b, G.make_pose(np.eye(3), hammer_start + carry_W)) for b in hammer_blocks]
    out.append(SuiteTask("gen_obstacle_hammer", "carry a hammer from the right to the left over a wall between them",
                         "carry over an obstacle", (V, F), src, np.concatenate([tab, fixture_points(wall, rng)]),
                         rest=lambda r: _yaw_pose(_jitter(r, hammer_start, 0.01), r.uniform(-0.1, 0.1)),
                         grasp=lambda X, r: top_grasp_W(X[:3, 3] + [0, 0, 0.6 * th - zh], X[:3, 1]),
                         keyframes=lambda X: H.carry(X, X[:3, 3] + carry_W, height=0.10,
                                                     via_W=[(0.30, -0.08, 0.27), (0.30, 0.08, 0.27)]),
                         duration_s=5.5, mass_kg=0.45))

    # 7. a drill moved to a target on the far side of the robot (past its base, to the left)
    ycb = _ycb(ycb_dir, "YcbPowerDrill")
    V, F = (_bottom_centred(ycb[0]), ycb[1]) if ycb is not None else _spray_bottle()
    src = "ycb:YcbPowerDrill" if ycb is not None else "procedural:spray_bottle"
    zd, ud, _ = narrowest_slice_O(_surface(V, F), (0.3, 0.7))
    arm_far = H.HumanArm(shoulder_W=(0.32, 0.0, 0.50), reach_m=0.68)

    def far_grasp(X, r, zd=zd, ud=ud):
        c = X[:3, :3] @ [0, 0, zd] + X[:3, 3]
        close = X[:3, :3] @ ud
        z = np.cross([0, 0, 1.0], close)
        z = z if np.dot(z, c - arm_far.shoulder_W) > 0 else -z
        return _frame(c, close, z)

    out.append(SuiteTask("gen_farside_drill", "move a drill from the right front to the far left, past the robot's base",
                         "target on the far side", (V, F), src, tab,
                         rest=lambda r: _yaw_pose(_jitter(r, (0.38, -0.22, 0.0)), r.uniform(-0.2, 0.2)),
                         grasp=far_grasp,
                         keyframes=lambda X: H.carry(X, (0.18, 0.30, 0.0), height=0.10, via_W=[(0.32, 0.02, 0.14)]),
                         duration_s=5.0, mass_kg=0.5, arm=arm_far))
    return out


def build_task(task: SuiteTask, out_dir: Path, seed: int = 0, n_demos: int = N_DEMOS):
    """Generate ``task``'s demonstrations and save the set to ``out_dir/<name>`` (public API only)."""
    from jfto_drake.data.demoset import DemoSet, Demonstration, TaskMetadata

    V, F = task.mesh
    rng = np.random.default_rng([seed, TASKS.index(task.name) if task.name in TASKS else 99, 0])
    P_O = M.sample_surface(V, F, N_OBJECT_POINTS, rng)
    demos, clipped = [], []
    for i in range(n_demos):
        r = np.random.default_rng([seed, TASKS.index(task.name) if task.name in TASKS else 99, 1, i])
        X0 = task.rest(r)
        X_WH0 = task.grasp(X0, r)
        X_OH = np.linalg.inv(X0) @ X_WH0
        neutral = None if task.neutral is None else task.neutral(X_WH0)
        d = H.human_demo(task.keyframes(X0), X_OH, task.arm, r, task.duration_s, task.variability,
                         object_points_O=P_O, floor_z=0.0, R_WH_neutral=neutral)
        d.X_WO[0] = X0   # the rest pose as the demonstrator left it (no tracking noise at rest)
        demos.append(Demonstration(d.t, d.X_WO, X_WH=d.X_WH[0], name=f"demo_{i:03d}"))
        clipped.append(d.clipped)
    meta = TaskMetadata(name=task.name, description=task.description, object_mass_kg=task.mass_kg,
                        extra={"suite": {"name": "generalisation", "version": SUITE_VERSION, "seed": int(seed),
                                         "motion": task.motion, "object": task.object_source,
                                         "human_arm": {"shoulder_W": list(task.arm.shoulder_W),
                                                       "reach_m": task.arm.reach_m},
                                         "limits_active_frames": clipped}})
    ds = DemoSet(demos, P_O, task.scene_W, object_mesh=(V, F), metadata=meta)
    d = Path(out_dir) / task.name
    ds.save(d)
    return d


def build_suite(out_dir, seed: int = 0, ycb_dir: str | Path | None = "default", tasks=None,
                n_demos: int = N_DEMOS) -> list[Path]:
    """Write the suite's tasks into ``out_dir`` (one folder each); ``ycb_dir``: "default" is
    ``../shared/reference/ycb`` beside the repository, None uses the procedural objects only."""
    ycb = default_ycb_dir() if ycb_dir == "default" else (None if ycb_dir is None else Path(ycb_dir))
    if ycb is not None and not ycb.is_dir():
        ycb = None
    names = set(tasks or TASKS)
    unknown = names - set(TASKS)
    if unknown:
        from jfto_drake.errors import JftoError

        raise JftoError(f"unknown generalisation task(s) {sorted(unknown)}; the suite has {list(TASKS)}")
    todo = sorted((t for t in suite_tasks(ycb, seed) if t.name in names), key=lambda t: TASKS.index(t.name))
    return [build_task(t, Path(out_dir), seed, n_demos) for t in todo]


def suite_task_dirs(tasks_dir) -> list[Path]:
    """The suite's task folders found in ``tasks_dir`` (in the suite's order)."""
    return [Path(tasks_dir) / n for n in TASKS if (Path(tasks_dir) / n / "task.json").is_file()]


# -- plan, simulate, report -----------------------------------------------------------------
def failure_reason(rep: dict) -> str:
    """Why a plan failed, from its report: the runner's error, unreachable phases, or the best
    candidate's verification failures."""
    if rep.get("error"):
        return rep["error"]
    if rep.get("success"):
        return ""
    up = rep.get("unreachable_phases")
    if up:
        return f"unreachable phases {up}"
    fails = (rep.get("verification") or {}).get("failures") or []
    if fails:
        return "; ".join(str(f) for f in fails[:3])
    return f"solver: {rep.get('solver_status')}"


def run_generalisation(cfg, out_dir, tasks_dir=None, progress: Callable | None = None, contexts: dict | None = None,
                       simulate: bool = True) -> list[dict]:
    """Plan (joint, SNOPT, ``cfg``'s models and starts) and simulate every suite task x seed.

    ``tasks_dir``: read the tasks from there; None builds them into ``out_dir/tasks``.
    """
    from jfto_drake.bench.harness import _job, run_job

    tdir = Path(tasks_dir) if tasks_dir is not None else Path(out_dir) / "tasks"
    dirs = suite_task_dirs(tdir)
    if not dirs:
        if tasks_dir is not None and not Path(tasks_dir).is_dir():
            from jfto_drake.errors import JftoError

            raise JftoError(f"--generalisation-tasks {tasks_dir}: no such directory (omit it to build the suite)")
        dirs = build_suite(tdir)
    rows, total, k = [], len(dirs) * cfg.seeds, 0
    contexts = {} if contexts is None else contexts
    if progress:
        progress(0, total, {"stage": "generalisation"})
    for d in dirs:
        for seed in range(cfg.seeds):
            rd = Path(out_dir) / "runs" / "generalisation" / f"{d.name}-joint-snopt-{seed}"
            t0 = time.perf_counter()
            rep = run_job(_job(str(d), rd, "joint", "snopt", seed, cfg), contexts, resume=cfg.resume)
            row = {"task": d.name, "seed": seed, "verified": bool(rep.get("success")),
                   "time_s": (rep.get("timing") or {}).get("total_s", time.perf_counter() - t0),
                   "resumed": bool(rep.get("resumed")), "failure": failure_reason(rep)}
            m = rep.get("metrics") or {}
            row.update({k2: m.get(k2) for k2 in ("avg_dist_diff_m", "avg_rot_diff_rad", "avg_log_density")})
            row["held"] = None
            if simulate and (rd / "plan.npz").is_file() and rep.get("success"):
                row.update(_simulate_row(rd, d))
            rows.append(row)
            k += 1
            if progress:
                progress(k, total, {"stage": "generalisation", "task": d.name})
    return rows


def _simulate_row(plan_dir: Path, task_dir: Path) -> dict:
    """``jfto simulate`` of a plan (reused when ``simulation.json`` is newer than ``plan.npz``)."""
    f = plan_dir / "simulation.json"
    t0 = time.perf_counter()
    try:
        if f.is_file() and f.stat().st_mtime >= (plan_dir / "plan.npz").stat().st_mtime:
            out = json.loads(f.read_text())
        else:
            from jfto_drake.sim.job import simulate_dir

            out = simulate_dir(plan_dir, task=str(task_dir))[0]
    except Exception as exc:  # the plan's row stands; say why it was not simulated
        return {"held": None, "sim_error": f"{type(exc).__name__}: {exc}"}
    return {"held": bool(out.get("held")), "sim_failures": out.get("failure_reasons") or [],
            "sim_s": time.perf_counter() - t0}


def generalisation_summary(rows: list[dict]) -> dict:
    """Shares over the rows: verified, held (of all rows), and the failures with their reasons."""
    n = max(len(rows), 1)
    return {"n": len(rows), "verified_share": sum(r["verified"] for r in rows) / n,
            "held_share": sum(bool(r.get("held")) for r in rows) / n,
            "failures": [{"task": r["task"], "seed": r["seed"], "reason": r["failure"] or
                          "; ".join(map(str, r.get("sim_failures") or [])) or r.get("sim_error", "")}
                         for r in rows if not (r["verified"] and r.get("held"))]}


def generalisation_markdown(rows: list[dict]) -> str:
    def f(x, fmt):
        return "—" if x is None or not np.isfinite(x) else format(x, fmt)

    L = ["## Generalisation suite (joint, SNOPT; per task and seed)", "",
         "| task | seed | verified | held in simulation | avg pos err (m) | avg rot err (rad) | log-density | time (s) | "
         "why it failed (plan: report.json; held: simulation.json) |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        held = "—" if r.get("held") is None else ("yes" if r["held"] else "no")
        why = r["failure"] or ("" if r.get("held") else
                               "; ".join(map(str, r.get("sim_failures") or [])) or r.get("sim_error", ""))
        L.append(f"| {r['task']} | {r['seed']} | {'yes' if r['verified'] else 'no'} | {held} | "
                 f"{f(r.get('avg_dist_diff_m'), '.4f')} | {f(r.get('avg_rot_diff_rad'), '.3f')} | "
                 f"{f(r.get('avg_log_density'), '.2f')} | {f(r.get('time_s'), '.0f')} | {why[:160]} |")
    s = generalisation_summary(rows)
    L += ["", f"verified {s['verified_share']:.0%}, verified and held {s['held_share']:.0%} of {s['n']} runs"]
    return "\n".join(L)


def main(argv=None) -> int:
    """``python -m jfto_drake.bench.generalisation OUT [--seed S] [--no-ycb]``: write the suite's tasks."""
    import argparse

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-ycb", action="store_true", help="procedural objects only")
    ap.add_argument("--ycb", default="default", help="folder of the YCB meshes (default ../shared/reference/ycb)")
    a = ap.parse_args(argv)
    for d in build_suite(a.out, a.seed, None if a.no_ycb else a.ycb):
        print(d)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
