"""The eight benchmark tasks: rest poses, reference grasps, keyframes, human grasps.

Each task's intent (strike the nail, pour over the bowl, ...) is written as keyframes of a
*reference grasp*'s gripper frame G, in G's approach parameters: the object poses at the
keyframes are ``X_WG_key X_GG inv(X_OG_ref)``, poses the Piper can hold the object in. The
motion between and around them is a person's (``generate``: the hand carries the object in
task space, with a person's timing and path variability and arm limits), so whether a
robot grasp can follow a whole demonstration is only measured afterwards. The human
grasps have a family ``human(rng) -> X_OH`` per spec; the generator keeps the first
draw with which the person's wrist can perform the motion and the Piper reaches at rest,
and the later motion breaks most of them (``conflicts``).

Rest poses are physical (``jfto_drake.data.rest``): objects stand on a stable face of
their convex hull, on the table or, for the long tools, on a tool rest (``Stand``,
``stand_rest``) with the handle end over its edge; the tools are lifted straight up
(``lift_m``) before the keyframes.

Gripper keyframes use ``grip_rotation(az, el, roll)``: approach z_G at azimuth ``az``
(radial from the base by default) pitched ``el`` below the horizontal, rolled by
``roll`` about the approach from the Piper's neutral wrist roll. The Piper's wrist pitch
(joint 5, +-70 deg) limits el: near the table only steep approaches work (el ~90 deg at
z = 5 cm), higher up shallow ones (el ~0-20 deg at z >= 0.21 m), not top-down.
Frames: W is the Piper base (x forward, y left, z up, table top z = 0).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from jfto_drake.data.mesh import rot
from jfto_drake.data.tasks.trajectory import axes

D = np.deg2rad
Rx = lambda a: rot("x", a)  # noqa: E731
Ry = lambda a: rot("y", a)  # noqa: E731
Rz = lambda a: rot("z", a)  # noqa: E731


def grip_rotation(az: float, el: float, roll: float) -> np.ndarray:
    """R_WG for approach azimuth ``az``, elevation ``el`` (down), roll ``roll`` (rad)."""
    return Rz(az) @ Ry(np.pi / 2 + el) @ Rz(np.pi + roll)


@dataclass
class GripKey:
    """Gripper keyframe: duration (s) to reach it, pinch point p_WG (m), el, roll (deg), az offset (deg),
    and how free a person's path is there (``free``: 0 at a contact, 1 in free carrying)."""

    duration: float
    p: np.ndarray
    el: float
    roll: float
    daz: float = 0.0
    free: float = 1.0

    def X_WG(self) -> np.ndarray:
        X = np.eye(4)
        az = float(np.arctan2(self.p[1], self.p[0])) + D(self.daz)
        X[:3, :3] = grip_rotation(az, D(self.el), D(self.roll))
        X[:3, 3] = self.p
        return X


@dataclass
class DemoSpec:
    X_WO0: np.ndarray            # object at rest (4, 4)
    X_OG_ref: np.ndarray         # reference robot grasp in O
    keys: list[GripKey]          # keyframes after the rest pose and the lift
    human: Callable              # rng -> a human grasp candidate X_OH (4, 4) in O (H uses G's convention)
    opening: float               # the hand's pinch width (m)
    info: dict = field(default_factory=dict)
    X_GG: np.ndarray = field(default_factory=lambda: np.eye(4))  # keyframe target = k.X_WG() @ X_GG
    lift_m: float = 0.0          # first rise straight up from the rest pose (m), before the keyframes
    support: dict | None = None  # the rest block the object lies on (``stand_rest``), if any


def _pose(R, p) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = p
    return X


def _ref_grasp(X_WO0, p_OG, el, roll, daz=0.0) -> np.ndarray:
    """X_OG for the gripper at rest: pinch point p_OG (in O), approach (el, roll) at the rest pose."""
    p_WG = X_WO0[:3, :3] @ p_OG + X_WO0[:3, 3]
    X_WG = GripKey(0.0, p_WG, el, roll, daz).X_WG()
    return np.linalg.inv(X_WO0) @ X_WG


@dataclass(frozen=True)
class Stand:
    """A rest block the tool lies on, top at ``top_z`` (m). Its footprint, measured from the object
    origin at rest along d (the horizontal direction of x_O) and w = z_W x d, spans ``x_range`` and
    ``w_range`` (m). ``x_keep``: the object part with x_O >= x_keep lies over the block (the rest is
    computed on it; the rest overhangs the edge). ``p_OG`` is put over ``p_WG_xy``."""

    down_O: tuple
    top_z: float
    x_keep: float | None
    x_range: tuple
    w_range: tuple
    p_OG: tuple
    p_WG_xy: tuple
    min_margin_m: float = 0.002


def _axial_X_OG(p_OG, flip: bool = False) -> np.ndarray:
    """The axial reference grasp: approach along +x_O, closing along -y_O (x_G = z_O), pinch at p_OG;
    ``flip``: turned 180 deg about the approach (closing along +y_O, x_G = -z_O)."""
    R = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    return _pose(R @ np.diag([-1.0, -1.0, 1.0]) if flip else R, p_OG)


def stand_rest(obj: str, st: Stand) -> tuple[np.ndarray, dict]:
    """(X_WO0, support) for a tool resting on a stand: the object lies on its stable hull facet
    nearest ``st.down_O`` (of the part with x_O >= ``st.x_keep``), turned so its x_O axis points
    radially away from the robot at the pinch point, the pinch point over ``st.p_WG_xy``.
    ``support``: the block's centre (x, y, top z), size (along, across) and direction (W)."""
    from jfto_drake.data.objects import make_object, object_points
    from jfto_drake.data.rest import rest_rotation

    V, F = make_object(obj)
    P = np.concatenate([V, object_points(obj, 20000, seed=0)])  # vertices: exact corners; samples: cut faces
    keep = P if st.x_keep is None else P[P[:, 0] >= st.x_keep]
    R0 = rest_rotation(V, F, st.down_O, keep, st.min_margin_m)
    az = np.arctan2(st.p_WG_xy[1], st.p_WG_xy[0]) - np.arctan2(R0[1, 0], R0[0, 0])
    R = Rz(az) @ R0
    X = _pose(R, [0.0, 0.0, 0.0])
    p_G = R @ np.asarray(st.p_OG, float)
    X[0, 3], X[1, 3] = st.p_WG_xy[0] - p_G[0], st.p_WG_xy[1] - p_G[1]
    X[2, 3] = st.top_z - float((keep @ R.T)[:, 2].min())
    d = R[:, 0] * np.array([1.0, 1.0, 0.0])
    d /= np.linalg.norm(d)
    w = np.cross([0.0, 0.0, 1.0], d)
    c = X[:3, 3] + d * 0.5 * sum(st.x_range) + w * 0.5 * sum(st.w_range)
    support = {"center_W": [float(c[0]), float(c[1]), float(st.top_z)],
               "size": [float(st.x_range[1] - st.x_range[0]), float(st.w_range[1] - st.w_range[0])],
               "dir_W": [float(d[0]), float(d[1]), 0.0]}
    return X, support


def _human(p_OH, z_O, y_O) -> np.ndarray:
    return _pose(axes(z=z_O, y=y_O), p_OH)


def _across(rng, u_O, p_OH, tilt_deg: float) -> np.ndarray:
    """A human pinch across a part long along ``u_O`` at ``p_OH``: the approach at a uniform angle
    around the part, tilted up to ``tilt_deg`` toward +-u; the fingers close across the part."""
    u = np.asarray(u_O, float) / np.linalg.norm(u_O)
    e1 = np.cross(u, [0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.cross(u, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    a, t = rng.uniform(0, 2 * np.pi), D(rng.uniform(-tilt_deg, tilt_deg))
    z = np.cos(t) * (np.cos(a) * e1 + np.sin(a) * e2) + np.sin(t) * u
    return _human(p_OH, z_O=z, y_O=np.cross(u, z))


def _along(rng, u_O, p_OH, cone_deg: float) -> np.ndarray:
    """A human pinch at ``p_OH`` with the hand coming along a part long along ``u_O`` (approach
    within ``cone_deg`` of +u), the fingers closing across it at a uniform roll."""
    u = np.asarray(u_O, float) / np.linalg.norm(u_O)
    e1 = np.cross(u, [0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.cross(u, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    a, t, b = rng.uniform(0, 2 * np.pi), D(rng.uniform(0, cone_deg)), rng.uniform(0, 2 * np.pi)
    z = np.cos(t) * u + np.sin(t) * (np.cos(a) * e1 + np.sin(a) * e2)
    y = np.cos(b) * e1 + np.sin(b) * e2
    return _human(p_OH, z_O=z, y_O=y)


def _j(rng, s):  # small symmetric jitter
    return rng.uniform(-s, s)


def _p(rng, p, s=0.008):
    return np.asarray(p, float) + rng.uniform(-s, s, 3)


# ---------------------------------------------------------------- tasks
# Tools rest on a block (a tool rest), lying on a stable face, the handle end overhanging the edge
# toward the robot, so a gripper can close round it (its fingertips reach 23 mm past the pinch point
# and its fingers are 39 mm wide: a handle lying on the table itself cannot be pinched).
STANDS: dict[str, Stand] = {
    "hammer": Stand(down_O=(0.0, -1.0, 0.0), top_z=0.20, x_keep=-0.07, x_range=(-0.072, 0.20),
                    w_range=(-0.10, 0.10), p_OG=(-0.11, 0.0, 0.0), p_WG_xy=(0.30, -0.16)),
    "saw": Stand(down_O=(-0.243, 0.0, -0.970), top_z=0.26, x_keep=None, x_range=(-0.06, 0.09),
                 w_range=(-0.045, 0.045), p_OG=(0.03, 0.0, 0.012), p_WG_xy=(0.26, -0.16)),
    "toy_drill": Stand(down_O=(0.0, 0.0, -1.0), top_z=0.07, x_keep=None, x_range=(-0.035, 0.095),
                       w_range=(-0.05, 0.05), p_OG=(-0.03, 0.0, 0.03), p_WG_xy=(0.23, -0.14)),
    "soldering_iron": Stand(down_O=(-0.02, 0.0, 1.0), top_z=0.22, x_keep=0.0, x_range=(-0.002, 0.15),
                            w_range=(-0.045, 0.045), p_OG=(-0.045, 0.0, 0.0), p_WG_xy=(0.30, -0.14)),
}
LIFT_M = 0.05  # tools are first lifted straight off their rest


def _hammer(rng, i, n) -> DemoSpec:
    # at rest on its side on a tool rest, the handle end overhanging toward the robot; the reference grasp
    # holds the handle end with the approach along the handle, so the strikes are wrist pitches
    X_WO0, support = stand_rest("hammer", STANDS["hammer"])
    X_OG = _axial_X_OG(STANDS["hammer"].p_OG)
    beta = rng.uniform(15, 22)                       # swing amplitude (deg of wrist pitch)
    s_p = np.array([0.26, 0.04, 0.33])               # pinch point at impact
    keys = [GripKey(0.9, _p(rng, [0.26, -0.10, 0.36]), 10, 45), GripKey(0.7, _p(rng, s_p + [0, 0, 0.02]), 45 - beta, 0,
                                                                          free=0.5)]
    for _ in range(3):
        keys += [GripKey(0.35, _p(rng, s_p + [0, 0, 0.01], 0.003), 45 - beta * rng.uniform(0.9, 1.1), _j(rng, 3),
                         free=0.2),
                 GripKey(0.25, _p(rng, s_p, 0.002), 45 + _j(rng, 1), _j(rng, 1.5), free=0.0)]
    def human(r):  # humans hold the handle near its end: the hand across it, or wrapped round the end
        if r.uniform() < 0.5:
            return _across(r, [1.0, 0, 0], [r.uniform(-0.11, -0.05), 0, 0], tilt_deg=60)
        return _along(r, [1.0, 0, 0], [r.uniform(-0.125, -0.095), 0, 0], cone_deg=35)
    return DemoSpec(X_WO0, X_OG, keys, human, 0.028, {"swing_deg": round(float(beta), 2)}, lift_m=LIFT_M,
                    support=support)


def _cup(rng, i, n) -> DemoSpec:
    # upright, handle toward -y_W; the reference grasp closes across the body from the robot's side
    X_WO0 = _pose(Rz(-np.pi / 2 + _j(rng, D(10))), [0.33 + _j(rng, 0.015), -0.12 + _j(rng, 0.015), 0.0])
    X_OG = _ref_grasp(X_WO0, [0, 0, 0.05], el=30, roll=0)
    pour = rng.uniform(95, 115)                      # pour: wrist roll toward the bowl (+y)
    pp = np.array([0.28, 0.08, 0.20])
    keys = [GripKey(0.8, _p(rng, [0.30, -0.08, 0.16]), 35, 0),
            GripKey(0.8, _p(rng, pp), 35, 0),
            GripKey(0.6, _p(rng, pp, 0.004), 35, -0.5 * pour, free=0.3),
            GripKey(0.6, _p(rng, pp, 0.004), 35, -pour, free=0.2),
            GripKey(0.9, _p(rng, pp + [0, 0, -0.01], 0.004), 35, -pour * rng.uniform(0.97, 1.03), free=0.2),
            GripKey(0.8, _p(rng, pp + [0, -0.03, 0.01]), 35, 0, free=0.0)]
    def human(r):  # humans: the body from the side, fingers across it, hand at any roll and a little tilt
        a = r.uniform(0, 2 * np.pi)
        c = np.array([np.cos(a), np.sin(a), 0.0])       # closing direction, through the axis
        e = np.cross([0, 0, 1.0], c)
        b, t = r.uniform(0, 2 * np.pi), D(r.uniform(-30, 30))
        z = np.cos(t) * e * np.sign(np.cos(b)) + np.sin(t) * np.array([0, 0, -1.0])
        return _human([0, 0, r.uniform(0.04, 0.065)], z_O=z, y_O=c)
    return DemoSpec(X_WO0, X_OG, keys, human, 0.070, {"pour_roll_deg": round(float(pour), 2)})


def _saw(rng, i, n) -> DemoSpec:
    # at rest standing on the rear of its teeth and the heel of its handle on a tool rest; the reference
    # grasp holds the grip with the approach along the blade, the strokes follow the blade
    X_WO0, support = stand_rest("saw", STANDS["saw"])
    X_OG = _axial_X_OG(STANDS["saw"].p_OG)
    A = rng.uniform(0.035, 0.06)                     # stroke amplitude along the blade (m)
    c = np.array([0.20, 0.10, 0.20])
    keys = [GripKey(0.8, _p(rng, [0.26, -0.06, 0.32]), 15, 60), GripKey(0.8, _p(rng, c + [0, 0, 0.03]), 20, 0, free=0.5)]
    az = np.arctan2(c[1], c[0])
    u = np.array([np.cos(D(20)) * np.cos(az), np.cos(D(20)) * np.sin(az), -np.sin(D(20))])
    depth = 0.0
    for _ in range(4):
        depth += rng.uniform(0.0005, 0.0015)
        keys += [GripKey(0.45, c + A * u + [0, 0, -depth], 20, _j(rng, 2), free=0.1),
                 GripKey(0.45, c - A * u + [0, 0, -depth], 20, _j(rng, 2), free=0.1)]
    keys[-1].free = 0.0
    def human(r):  # humans: on the grip, across its thickness, the hand from behind or above it
        a = D(r.uniform(-180, 180))
        z = np.cos(a) * np.array([1.0, 0, 0]) + np.sin(a) * np.array([0, 0, 1.0])
        return _human([r.uniform(-0.02, 0.03), 0, 0], z_O=z, y_O=[0, -1.0, 0])
    return DemoSpec(X_WO0, X_OG, keys, human, 0.034, {"stroke_amplitude_m": round(float(A), 4)}, lift_m=LIFT_M,
                    support=support)


def _figure8(rng, i, n) -> DemoSpec:
    X_WO0 = _pose(Rz(_j(rng, D(20))), [0.30 + _j(rng, 0.015), -0.20 + _j(rng, 0.015), 0.0])
    X_OG = _rim_grasp(X_WO0)                         # rim pinch on the robot's side
    A, B = rng.uniform(0.09, 0.12), rng.uniform(0.04, 0.06)
    c = np.array([0.30, 0.0, 0.16 + _j(rng, 0.01)])
    keys = [GripKey(0.9, _p(rng, c + [0, -0.05, 0.02]), 60, 90)]
    m = 16
    for k in range(1, m + 1):
        ph = 2 * np.pi * k / m
        keys.append(GripKey(0.27, c + [2 * B * np.sin(ph) * np.cos(ph), A * np.sin(ph), 0.0], 60 + 4 * np.cos(ph), 90,
                            free=0.5))
    keys[-1].free = 0.0
    def human(r):  # humans: a rim pinch anywhere on the rim, from above or tilted outward
        az, t = r.uniform(0, 2 * np.pi), D(r.uniform(0, 45))
        rr = np.array([np.cos(az), np.sin(az), 0.0])
        z = -np.cos(t) * np.array([0, 0, 1.0]) + np.sin(t) * np.cross([0, 0, 1.0], rr)
        return _human(0.072 * rr + [0, 0, 0.055], z_O=z, y_O=rr)
    return DemoSpec(X_WO0, X_OG, keys, human, 0.008, {"width_m": round(float(2 * A), 4), "depth_m": round(float(2 * B), 4)})


def _rim_grasp(X_WO0) -> np.ndarray:
    """Pinch on the bowl rim nearest the robot, approach 60 deg down, fingers closing radially."""
    p_W0 = X_WO0[:3, 3]
    r_W = -p_W0[:2] / np.linalg.norm(p_W0[:2])      # toward the robot
    p_rim_W = p_W0 + 0.072 * np.array([r_W[0], r_W[1], 0.0]) + [0, 0, 0.055]
    az = np.arctan2(p_rim_W[1], p_rim_W[0])
    X_WG = _pose(grip_rotation(az, D(60), D(90)), p_rim_W)
    return np.linalg.inv(X_WO0) @ X_WG


def _drill(rng, i, n) -> DemoSpec:
    # standing upright on its battery on a stand; the reference grasp pinches the body from behind,
    # approach along the bit, so drilling is a push along the approach
    X_WO0, support = stand_rest("toy_drill", STANDS["toy_drill"])
    X_OG = _axial_X_OG(STANDS["toy_drill"].p_OG)
    c = _p(rng, [0.24, 0.0, 0.30], 0.01)             # people drill at slightly different spots
    keys = [GripKey(0.9, _p(rng, [0.20, -0.10, 0.35]), 18, 0), GripKey(0.9, c, 18, 0, free=0.3)]
    u = np.array([np.cos(D(18)), 0.0, -np.sin(D(18))])
    for _ in range(3):
        d = rng.uniform(0.04, 0.06)
        keys += [GripKey(0.6, c + d * u, 18, _j(rng, 2), free=0.0), GripKey(0.5, c + 0.005 * u, 18, 0, free=0.1)]
    keys[-1].free = 0.0
    Rg = Ry(-0.25)

    def human(r):  # humans: the pistol grip, across it, the hand around it at any angle
        return _across(r, Rg @ [0, 0, 1.0], Rg @ [0, 0, r.uniform(-0.06, -0.02)], tilt_deg=50)
    return DemoSpec(X_WO0, X_OG, keys, human, 0.036, {}, lift_m=LIFT_M, support=support)


SOLDER_ROLL_DEG = 90.0


def _solder(rng, i, n) -> DemoSpec:
    # at rest lying on its switch ridge and finger guard on a tool rest, the handle end overhanging toward
    # the robot; the reference grasp holds the handle's back end, approach along the iron, so the insertion
    # into the holder is a push along the approach
    X_WO0, support = stand_rest("soldering_iron", STANDS["soldering_iron"])
    X_OG = _axial_X_OG(STANDS["soldering_iron"].p_OG, flip=True)  # lying on its ridge: the other way round
    r0 = SOLDER_ROLL_DEG  # the iron's switch ridge turned toward the cameras (an axial landmark for tracking)
    keys = [GripKey(0.9, _p(rng, [0.20, -0.04, 0.30]), 15, 45 + 0.5 * r0),
            GripKey(0.9, _p(rng, [0.18, 0.12, 0.24]), 50, r0),
            GripKey(0.7, [0.18, 0.12, 0.24], 50, r0, free=0.2)]
    az = np.arctan2(0.12, 0.18)
    u = np.array([np.cos(D(50)) * np.cos(az), np.cos(D(50)) * np.sin(az), -np.sin(D(50))])
    keys += [GripKey(0.7, np.array([0.18, 0.12, 0.24]) + 0.05 * u, 50, r0, free=0.0),
             GripKey(0.5, np.array([0.18, 0.12, 0.24]) + 0.07 * u, 50, r0, free=0.0)]
    def human(r):  # humans: a pencil grip on the handle, across it, at any angle around it
        return _across(r, [1.0, 0, 0], [r.uniform(-0.05, -0.035), 0, 0], tilt_deg=50)
    return DemoSpec(X_WO0, X_OG, keys, human, 0.022, {}, lift_m=LIFT_M, support=support)


def _tape_human(rng) -> np.ndarray:
    """A pinch across the case (closing along the reel axis y_O), the hand from above toward the side."""
    b, a = D(rng.uniform(0, 70)), rng.uniform(0, 2 * np.pi)
    z = -(np.cos(b) * np.array([0, 0, 1.0]) + np.sin(b) * np.array([np.cos(a), 0, np.sin(a)]))
    return _human([0.0, 0.0, 0.0], z_O=z, y_O=[0, 1.0, 0])


TAPE_PINCH_DZ = 0.012  # the reference pinch this far above the case centre: its fingertips clear the table


def _metertape(rng, i, n) -> DemoSpec:
    X_WO0 = _pose(Rz(_j(rng, D(10))), [0.30 + _j(rng, 0.015), -0.24 + _j(rng, 0.015), 0.034])
    dz = TAPE_PINCH_DZ
    X_OG = _ref_grasp(X_WO0, [0, 0, dz], el=60, roll=0)
    h = rng.uniform(0.10, 0.16)
    xm = 0.32 + _j(rng, 0.03)
    keys = [GripKey(0.7, _p(rng, [0.30, -0.18, 0.034 + dz + 0.7 * h]), 55, 0),
            GripKey(0.8, _p(rng, [xm, 0.0, 0.034 + dz + h]), 55, _j(rng, 15)),
            GripKey(0.8, _p(rng, [0.30, 0.18, 0.034 + dz + 0.7 * h]), 55, _j(rng, 20)),
            GripKey(0.7, np.array([0.30 + _j(rng, 0.015), 0.24 + _j(rng, 0.015), 0.034 + dz]), 60, 0, free=0.0)]
    return DemoSpec(X_WO0, X_OG, keys, _tape_human, 0.036, {"peak_height_m": round(float(h), 4)})


def _metertape_multimodal(rng, i, n) -> DemoSpec:
    front = i < n // 2                               # first half in front of the obstacle, second half behind
    xm = (0.21 if front else 0.45) + _j(rng, 0.015)
    X_WO0 = _pose(Rz(_j(rng, D(10))), [0.33 + _j(rng, 0.01), -0.24 + _j(rng, 0.01), 0.034])
    dz = TAPE_PINCH_DZ
    X_OG = _ref_grasp(X_WO0, [0, 0, dz], el=60, roll=0)
    h = rng.uniform(0.07, 0.10) + dz  # pinch height above the rest height (the case's path is unchanged)
    keys = [GripKey(0.6, _p(rng, [0.33, -0.20, 0.034 + h], 0.004), 55, 0),
            GripKey(0.7, np.array([0.5 * (xm + 0.33), -0.11, 0.034 + h]), 55, 0),
            GripKey(0.6, np.array([xm, 0.0, 0.034 + h]), 55, 0),
            GripKey(0.6, np.array([0.5 * (xm + 0.33), 0.11, 0.034 + h]), 55, 0),
            GripKey(0.7, _p(rng, [0.33, 0.20, 0.034 + h], 0.004), 55, 0),
            GripKey(0.5, np.array([0.33 + _j(rng, 0.01), 0.24 + _j(rng, 0.01), 0.034 + dz]), 60, 0, free=0.0)]
    return DemoSpec(X_WO0, X_OG, keys, _tape_human, 0.036, {"mode": "front" if front else "behind"})


SPECS = {
    "hammer": ("hammer", _hammer), "cup": ("cup", _cup), "saw": ("saw", _saw),
    "figure8": ("bowl", _figure8), "drill": ("toy_drill", _drill), "solder": ("soldering_iron", _solder),
    "metertape": ("measuring_tape", _metertape), "metertape_multimodal": ("measuring_tape", _metertape_multimodal),
}
