"""Human-like demonstrations built in task space: the hand moves the object, not the robot.

A motion is a list of :class:`Keyframe` s (object poses at nominal phases) that say the
task's intent; the intent builders below (:func:`lift`, :func:`carry`, :func:`pour`,
:func:`strike`, :func:`stroke`, :func:`place`, :func:`insert`, :func:`stir`,
:func:`turn_over`) write them from a few task-space numbers. :func:`human_demo` turns
them into one demonstration the way a person would perform it:

- the object rides in the hand: the keyframes become hand poses ``X_WH = X_WO X_OH``
  through the person's grasp ``X_OH``, and the object follows ``X_WO = X_WH inv(X_OH)``;
- timing variability: a smooth monotone time warp of the phase (RMS ``time_warp`` of
  the phase) and a duration drawn around the nominal one;
- path variability: a smooth seeded perturbation of the hand's position (RMS
  ``path_std_m``) and orientation (RMS ``rot_std_rad``) times the RMS of its envelope: the keyframes'
  ``freedom`` (0 at a contact or an insertion, 1 in free carrying) and zero at the ends;
- a human arm's limits (:class:`HumanArm`): the hand stays in the shell around the
  shoulder between ``min_reach_m`` and ``reach_m`` (radial clipping), and the hand's
  rotation from its neutral orientation, in exponential coordinates about H's axes,
  stays in the wrist box (per-axis clipping: radial/ulnar deviation about x_H, the palm's
  normal in a pinch; flexion/extension about y_H, across the wrist from thumb to index;
  forearm roll about z_H);
- the object never goes below the table top (its lowest point is lifted to ``floor_z``).

Nothing here uses the Piper: whether some robot grasp can follow a demonstration is
checked afterwards (``jfto_drake.data.tasks.reach``, ``jfto data check``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from jfto_drake import geometry as G
from jfto_drake.errors import JftoError

FPS = 30.0  #: frames per second of a generated demonstration


@dataclass
class HumanArm:
    """A demonstrator's arm: the shoulder (in W), the pinch point's reach shell around it (m),
    and the wrist box (rad, exponential coordinates of ``R_neutral^T R_WH`` about x_H, y_H, z_H)."""

    shoulder_W: tuple = (0.75, 0.0, 0.40)
    reach_m: float = 0.65
    min_reach_m: float = 0.20
    wrist_lo: tuple = (-0.6, -1.2, -1.6)   # deviation, flexion/extension, forearm roll
    wrist_hi: tuple = (0.6, 1.2, 1.6)

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.wrist_lo, float), np.asarray(self.wrist_hi, float)
        if not (0 <= self.min_reach_m < self.reach_m):
            raise JftoError(f"HumanArm: need 0 <= min_reach_m < reach_m, got {self.min_reach_m}, {self.reach_m}")
        if lo.shape != (3,) or hi.shape != (3,) or np.any(lo > 0) or np.any(hi < 0):
            raise JftoError(f"HumanArm: wrist_lo <= 0 <= wrist_hi per axis (3 values each), got {lo}, {hi}")
        if np.linalg.norm(np.maximum(-lo, hi)) >= np.pi:
            raise JftoError("HumanArm: the wrist box must lie inside the ball of radius pi (a unique rotation log)")

    def clip_position(self, p_W: np.ndarray) -> np.ndarray:
        """Points (..., 3) moved radially into the reach shell."""
        c = np.asarray(self.shoulder_W, float)
        d = np.asarray(p_W, float) - c
        r = np.linalg.norm(d, axis=-1, keepdims=True)
        return c + d * np.clip(r, self.min_reach_m, self.reach_m) / np.maximum(r, 1e-12)

    def clip_wrist(self, w: np.ndarray) -> np.ndarray:
        return np.clip(w, self.wrist_lo, self.wrist_hi)


@dataclass
class Keyframe:
    """The object's pose at nominal phase ``s``: ``p_W`` its origin, ``R_W`` its rotation
    (None: the previous keyframe's); ``freedom`` in [0, 1] scales the path variability there."""

    s: float
    p_W: np.ndarray
    R_W: np.ndarray | None = None
    freedom: float = 1.0


@dataclass
class Variability:
    """Sizes of one demonstration's variability: ``time_warp`` (RMS of warped - nominal phase),
    ``duration_std`` (relative), ``path_std_m`` / ``rot_std_rad`` (RMS of the hand's path
    perturbation where ``freedom`` is 1, before the arm's limits), ``modes`` (sine modes)."""

    time_warp: float = 0.04
    duration_std: float = 0.10
    path_std_m: float = 0.012
    rot_std_rad: float = 0.05
    modes: int = 3


@dataclass
class HumanDemo:
    """One generated demonstration and what was drawn for it."""

    t: np.ndarray
    X_WO: np.ndarray
    X_WH: np.ndarray            # (T, 4, 4): the hand along the motion (X_WH[0] is the demonstration's grasp)
    phase_warp: np.ndarray      # (T,) the warped phase u(s) at which the nominal motion is evaluated
    dp_W: np.ndarray            # (T, 3) the hand's position perturbation before the limits
    dw: np.ndarray              # (T, 3) the hand's rotation perturbation (wrist coordinates)
    clipped: dict = field(default_factory=dict)   # frames the reach, wrist and floor limits moved


# -- the smooth random parts ---------------------------------------------------------
def time_warp(s: np.ndarray, rms: float, rng: np.random.Generator, modes: int = 3) -> np.ndarray:
    """A monotone warp u(s) = s + sum_k c_k sin(k pi s) / (k pi) with u(0) = 0, u(1) = 1 and
    RMS(u - s) = ``rms`` over a uniform s grid; the coefficients are scaled down (smaller RMS)
    only if needed to keep du/ds >= 0.1."""
    s = np.asarray(s, float)
    if rms <= 0:
        return s.copy()
    k = np.arange(1, modes + 1)
    c = rng.normal(size=modes) / k
    base = np.sin(np.pi * np.outer(s, k)) / (np.pi * k)
    d = base @ c
    c *= rms / max(np.sqrt(np.mean(d ** 2)), 1e-12)
    c *= min(1.0, 0.9 / max(np.abs(c).sum(), 1e-12))   # du/ds = 1 + sum c_k cos(k pi s) >= 1 - sum |c_k|
    return s + base @ c


def smooth_perturbation(s: np.ndarray, rms: float, envelope: np.ndarray, rng: np.random.Generator,
                        modes: int = 3) -> np.ndarray:
    """(T, 3) ``envelope(s) * sum_k a_k sin(k pi s)``, zero at s = 0 and 1, scaled so that
    RMS(norm) = ``rms`` * RMS(envelope) (with the envelope 1: RMS ``rms`` exactly)."""
    s = np.asarray(s, float)
    env = np.asarray(envelope, float)
    if rms <= 0 or not np.any(env > 0):
        return np.zeros((len(s), 3))
    k = np.arange(1, modes + 1)
    a = rng.normal(size=(modes, 3)) / k[:, None]
    d = (np.sin(np.pi * np.outer(s, k)) @ a) * env[:, None]
    return d * rms * np.sqrt(np.mean(env ** 2)) / max(np.sqrt(np.mean(np.sum(d ** 2, 1))), 1e-12)


# -- one demonstration ---------------------------------------------------------------
def _lowest_z(X_WO: np.ndarray, P_O: np.ndarray) -> np.ndarray:
    return np.min(np.einsum("tij,nj->tni", X_WO[:, :3, :3], P_O)[..., 2], axis=1) + X_WO[:, 2, 3]


def human_demo(keyframes: list[Keyframe], X_OH: np.ndarray, arm: HumanArm, rng: np.random.Generator,
               duration_s: float, var: Variability | None = None, object_points_O: np.ndarray | None = None,
               floor_z: float | None = 0.0, R_WH_neutral: np.ndarray | None = None,
               tracking_noise: bool = True, fps: float = FPS) -> HumanDemo:
    """One demonstration of the motion ``keyframes`` (first at s = 0: the object's rest pose,
    last at s = 1), held with the grasp ``X_OH`` by ``arm``; ``rng`` draws its variability
    ``var``. ``R_WH_neutral`` (default the hand at the first keyframe) is where the wrist box
    is centred. With ``object_points_O`` and ``floor_z``, the object's lowest point stays above
    the floor. ``fps``: frames per second of the recording."""
    var = var or Variability()
    kf = sorted(keyframes, key=lambda k: k.s)
    if len(kf) < 2 or abs(kf[0].s) > 1e-9 or abs(kf[-1].s - 1.0) > 1e-9:
        raise JftoError("human_demo: keyframes need s = 0 (the rest pose) and s = 1 at the ends")
    if kf[0].R_W is None:
        raise JftoError("human_demo: the first keyframe needs the object's rotation R_W")
    if np.any(np.diff([k.s for k in kf]) <= 0):
        raise JftoError("human_demo: keyframe phases must be strictly increasing")
    X_OH = np.asarray(X_OH, float)
    R_prev = np.asarray(kf[0].R_W, float)
    X_WO_k = []
    for k in kf:
        R_prev = R_prev if k.R_W is None else np.asarray(k.R_W, float)
        X_WO_k.append(G.make_pose(R_prev, np.asarray(k.p_W, float)))
    X_WH_k = np.asarray(X_WO_k) @ X_OH
    R_n = X_WH_k[0, :3, :3] if R_WH_neutral is None else np.asarray(R_WH_neutral, float)
    # the hand's rotation about its neutral orientation (the wrist box lies inside the ball of radius pi, so
    # each keyframe's log is unique; a half turn each way needs the neutral orientation half-way: turn_over)
    w_k = G.so3_log(np.einsum("ji,tjk->tik", R_n, X_WH_k[:, :3, :3]))
    if np.any(w_k[0] < np.asarray(arm.wrist_lo) - 1e-9) or np.any(w_k[0] > np.asarray(arm.wrist_hi) + 1e-9):
        raise JftoError(f"human_demo: the grasp at rest is outside the wrist box ({np.round(w_k[0], 3)} rad "
                        f"not in [{arm.wrist_lo}, {arm.wrist_hi}]): give R_WH_neutral or another grasp")
    s_k = np.array([k.s for k in kf])
    free = np.array([k.freedom for k in kf], float)

    dur = float(duration_s) * float(np.clip(1.0 + var.duration_std * rng.normal(), 0.6, 1.4))
    T = max(int(round(dur * fps)) + 1, 8)
    s = np.linspace(0.0, 1.0, T)
    u = time_warp(s, var.time_warp, rng, var.modes)
    env = np.interp(u, s_k, free) * np.sin(np.pi * s) ** 0.5   # freedom at the warped phase, 0 at the ends
    dp = smooth_perturbation(s, var.path_std_m, env, rng, var.modes)
    dw = smooth_perturbation(s, var.rot_std_rad, env, rng, var.modes)

    clamp = ((1, np.zeros(3)), (1, np.zeros(3)))   # zero velocity at the rest pose and at the end
    p = CubicSpline(s_k, X_WH_k[:, :3, 3], bc_type=clamp)(u) + dp
    w = CubicSpline(s_k, w_k, bc_type=clamp)(u) + dw
    p_c, w_c = arm.clip_position(p), arm.clip_wrist(w)
    clipped = {"reach": int(np.sum(np.linalg.norm(p_c - p, axis=1) > 1e-9)),
               "wrist": int(np.sum(np.abs(w_c - w).max(1) > 1e-9))}
    X_WH = G.make_pose(R_n @ G.so3_exp(w_c), p_c)
    X_WO = X_WH @ np.linalg.inv(X_OH)
    clipped["floor"] = 0
    if object_points_O is not None and floor_z is not None:
        P = np.asarray(object_points_O, float)[:: max(1, len(object_points_O) // 400)]
        lift = np.maximum(floor_z - _lowest_z(X_WO, P), 0.0)
        lift[0] = 0.0   # the rest pose is the caller's
        clipped["floor"] = int(np.sum(lift > 1e-6))
        X_WO[:, 2, 3] += lift
        X_WH[:, 2, 3] += lift
    if tracking_noise:
        from jfto_drake.data.tasks.trajectory import add_tracking_noise

        X_WO = add_tracking_noise(X_WO, rng)
    return HumanDemo(t=np.linspace(0.0, dur, T), X_WO=X_WO, X_WH=X_WH, phase_warp=u, dp_W=dp, dw=dw,
                     clipped=clipped)


def wrist_neutral(keyframes: list[Keyframe], X_OH: np.ndarray, arm: HumanArm,
                  margin_rad: float = 0.05) -> np.ndarray | None:
    """The hand's neutral orientation for carrying ``keyframes`` with the grasp ``X_OH``: the
    chordal mean of the keyframes' hand rotations, when every keyframe's rotation from it lies in
    the wrist box shrunk by ``margin_rad`` per side (room for the path variability); else None,
    a grasp with which this arm cannot perform the motion."""
    R_prev, Rs = None, []
    for k in sorted(keyframes, key=lambda k: k.s):
        R_prev = R_prev if k.R_W is None else np.asarray(k.R_W, float)
        Rs.append(R_prev @ np.asarray(X_OH, float)[:3, :3])
    R_n = G.project_to_so3(np.sum(Rs, axis=0))
    w = G.so3_log(np.einsum("ji,tjk->tik", R_n, np.asarray(Rs)))
    lo, hi = np.asarray(arm.wrist_lo) + margin_rad, np.asarray(arm.wrist_hi) - margin_rad
    return R_n if np.all(w >= lo) and np.all(w <= hi) else None


# -- the intents: keyframes from a few task-space numbers ----------------------------
def _rz(a: float) -> np.ndarray:
    return G.so3_exp(np.array([0.0, 0.0, a]))


def _up(p, h: float) -> np.ndarray:
    return np.asarray(p, float) + [0.0, 0.0, h]


def lift(X_WO0: np.ndarray, height: float = 0.10, s: float = 0.2) -> list[Keyframe]:
    """Rest at s = 0, straight up by ``height`` at ``s`` (the usual start of every intent)."""
    p0, R0 = X_WO0[:3, 3], X_WO0[:3, :3]
    return [Keyframe(0.0, p0, R0, 0.0), Keyframe(s, _up(p0, height), R0, 0.3)]


def carry(X_WO0, goal_p_W, height: float = 0.10, via_W=(), goal_R_W=None) -> list[Keyframe]:
    """Lift, through the ``via_W`` points (around an obstacle: the motion must clear it), to
    ``goal_p_W`` held ``height`` above its end point, then set down there."""
    k = lift(X_WO0, height)
    via = [np.asarray(v, float) for v in via_W]
    n = len(via)
    for i, v in enumerate(via):
        k.append(Keyframe(0.2 + 0.55 * (i + 1) / (n + 1), v))
    k += [Keyframe(0.8, _up(goal_p_W, height), goal_R_W, 0.6), Keyframe(1.0, goal_p_W, None, 0.0)]
    return k


def place(X_WO0, goal_p_W, goal_R_W=None, height: float = 0.10, approach_W=(0.0, 0.0, 1.0),
          approach_m: float = 0.08) -> list[Keyframe]:
    """Lift, carry, and put down at ``goal_p_W`` coming in along -``approach_W`` (a shelf: sideways)."""
    a = np.asarray(approach_W, float) / np.linalg.norm(approach_W)
    pre = np.asarray(goal_p_W, float) + approach_m * a
    k = lift(X_WO0, height)
    mid = 0.5 * (X_WO0[:3, 3] + pre) + [0.0, 0.0, height]
    k += [Keyframe(0.45, mid), Keyframe(0.75, pre, goal_R_W, 0.4), Keyframe(1.0, goal_p_W, None, 0.0)]
    return k


def insert(X_WO0, hole_p_W, axis_W=(0.0, 0.0, -1.0), depth: float = 0.04, goal_R_W=None,
           height: float = 0.12) -> list[Keyframe]:
    """Lift, come above the holder, align, and slide ``depth`` in along ``axis_W`` (no variability inside)."""
    a = np.asarray(axis_W, float) / np.linalg.norm(axis_W)
    end = np.asarray(hole_p_W, float) + depth * a
    pre = np.asarray(hole_p_W, float) - 0.06 * a
    k = lift(X_WO0, height)
    k += [Keyframe(0.5, pre - 0.04 * a, goal_R_W, 0.6), Keyframe(0.7, pre, None, 0.1),
          Keyframe(0.8, np.asarray(hole_p_W, float), None, 0.0), Keyframe(1.0, end, None, 0.0)]
    return k


def pour(X_WO0, over_p_W, tilt_axis_W=(1.0, 0.0, 0.0), angle: float = 1.9, height: float = 0.12) -> list[Keyframe]:
    """Lift, carry over ``over_p_W``, tilt by ``angle`` about ``tilt_axis_W``, hold, tilt back, set down."""
    R0 = X_WO0[:3, :3]
    ax = np.asarray(tilt_axis_W, float) / np.linalg.norm(tilt_axis_W)
    Rt = G.so3_exp(angle * ax) @ R0
    Rh = G.so3_exp(0.5 * angle * ax) @ R0
    over = np.asarray(over_p_W, float)
    k = lift(X_WO0, height)
    k += [Keyframe(0.4, over, R0, 0.6), Keyframe(0.5, over, Rh, 0.3), Keyframe(0.62, over, Rt, 0.2),
          Keyframe(0.72, over, Rt, 0.2), Keyframe(0.85, over, R0, 0.5), Keyframe(1.0, _up(X_WO0[:3, 3], 0.01), R0, 0.0)]
    return k


def strike(X_WO0, target_p_W, n: int = 3, backswing: float = 0.08, swing_axis_W=(0.0, 1.0, 0.0),
           swing_angle: float = 0.5, height: float = 0.12) -> list[Keyframe]:
    """Lift, then ``n`` strikes at ``target_p_W``: raise ``backswing`` m while turning ``swing_angle``
    about ``swing_axis_W``, come down to the target (freedom 0 at each hit)."""
    R0 = X_WO0[:3, :3]
    ax = np.asarray(swing_axis_W, float) / np.linalg.norm(swing_axis_W)
    tgt = np.asarray(target_p_W, float)
    k = lift(X_WO0, height)
    k.append(Keyframe(0.3, _up(tgt, backswing), G.so3_exp(-swing_angle * ax) @ R0, 0.5))
    for i in range(n):
        a = 0.3 + 0.6 * (i + 0.5) / n
        b = 0.3 + 0.6 * (i + 1) / n
        k.append(Keyframe(a, tgt, R0, 0.0))
        k.append(Keyframe(b, _up(tgt, backswing), G.so3_exp(-swing_angle * ax) @ R0, 0.5))
    k.append(Keyframe(1.0, _up(tgt, backswing + 0.03), R0, 0.0))
    return k


def stroke(X_WO0, a_W, b_W, n: int = 2, height: float = 0.10) -> list[Keyframe]:
    """Lift, then ``n`` back-and-forth strokes from ``a_W`` to ``b_W`` (sawing, wiping: freedom 0.1)."""
    a, b = np.asarray(a_W, float), np.asarray(b_W, float)
    k = lift(X_WO0, height)
    k.append(Keyframe(0.3, _up(a, 0.04), None, 0.5))
    for i in range(n):
        k.append(Keyframe(0.35 + 0.55 * (2 * i) / (2 * n), a, None, 0.1))
        k.append(Keyframe(0.35 + 0.55 * (2 * i + 1) / (2 * n), b, None, 0.1))
    k.append(Keyframe(0.9, a, None, 0.1))
    k.append(Keyframe(1.0, _up(a, 0.06), None, 0.0))
    return k


def stir(X_WO0, centre_W, radius: float = 0.03, turns: float = 2.0, R_W=None,
         height: float = 0.12) -> list[Keyframe]:
    """Lift, dip in above ``centre_W`` (where O's origin circles; ``R_W``: the object's rotation
    while stirring) and circle ``turns`` times of ``radius`` m, lift out."""
    c = np.asarray(centre_W, float)
    z = c[2]
    k = lift(X_WO0, height)
    k.append(Keyframe(0.3, _up(c, 0.10), R_W, 0.6))
    n = max(int(round(8 * turns)), 4)
    for i in range(n + 1):
        a = 2 * np.pi * turns * i / n
        k.append(Keyframe(0.38 + 0.47 * i / n, [c[0] + radius * np.cos(a), c[1] + radius * np.sin(a), z], None, 0.15))
    k.append(Keyframe(1.0, _up(c, 0.12), None, 0.0))
    return k


def turn_over(X_WO0, goal_p_W, axis_W=(1.0, 0.0, 0.0), angle: float = np.pi, height: float = 0.12,
              drop_z: float = 0.0) -> list[Keyframe]:
    """Lift, turn the object by ``angle`` (pi: upside down) about ``axis_W`` while carrying it, set it
    down at ``goal_p_W`` (``drop_z`` higher than its rest height: the caller's geometry)."""
    R0 = X_WO0[:3, :3]
    ax = np.asarray(axis_W, float) / np.linalg.norm(axis_W)
    g = np.asarray(goal_p_W, float)
    mid = 0.5 * (X_WO0[:3, 3] + g) + [0.0, 0.0, height + 0.04]
    k = lift(X_WO0, height)
    k += [Keyframe(0.4, mid, G.so3_exp(0.4 * angle * ax) @ R0, 0.6),
          Keyframe(0.6, _up(g, height), G.so3_exp(0.999 * angle * ax) @ R0, 0.5),
          Keyframe(1.0, _up(g, drop_z), None, 0.0)]
    return k


INTENTS = {"lift": lift, "carry": carry, "place": place, "insert": insert, "pour": pour, "strike": strike,
           "stroke": stroke, "stir": stir, "turn_over": turn_over}
