"""Independent verification with Drake SceneGraph: caught at the right time and body,
between waypoints, carried object, expected contacts, self-collision, caching."""
from __future__ import annotations

import numpy as np
import pytest

from jfto_drake.collision import SceneCloudError, SceneVerifyCfg, scene_verifier, verify_trajectory
from jfto_drake.collision.synthetic import cylinder_surface, table_top

SELF_COLLIDING_Q = np.array([0.604, 1.205, -0.008, 1.762, 0.453, 0.945])


@pytest.fixture(scope="module")
def piper():
    from jfto_drake.robot import Piper

    return Piper()


@pytest.fixture(scope="module")
def table() -> np.ndarray:
    return table_top(spacing=0.01)


def _lowest_point_per_link(piper, q: np.ndarray, samples: dict) -> dict[str, float]:
    """min z in W of each link's collision primitives (dense surface samples, analytic shapes)."""
    poses = piper.link_poses(q)
    out = {}
    for link, p_L in samples.items():
        X = poses[link]
        out[link] = float((p_L @ X[:3, :3].T + X[:3, 3])[:, 2].min())
    return out


def test_path_into_the_table_is_caught_at_the_right_time_and_body(piper, table):
    rng = np.random.default_rng(0)
    samples: dict[str, list] = {}
    for prim in piper.primitives:
        if prim.link == "base_link":
            continue
        p_L = prim.sample_surface(4000, rng)  # in the link frame
        samples.setdefault(prim.link, []).append(p_L)
    samples = {k: np.concatenate(v) for k, v in samples.items()}
    q = np.linspace(piper.q_home, piper.q_home + np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0]), 11)
    res = verify_trajectory(piper, q, table, interp=10)
    assert not res.collision_free
    first = res.collisions[0]
    assert first.kind == "scene" and first.body_A == "scene"
    # ground truth from the primitives' own geometry: first dense configuration below z = 0
    s = np.arange(101) / 10
    Q = q[0] + (q[-1] - q[0]) * (s / 10)[:, None]
    low = [_lowest_point_per_link(piper, qk, samples) for qk in Q]
    k_true = next(k for k, lk in enumerate(low) if min(lk.values()) < 0.0)
    assert abs(first.dense_index - k_true) <= 1
    touching = {n for n, z in low[first.dense_index].items() if z < 2e-3}
    assert first.body_B in touching
    assert res.worst_scene.dense_index == 100 and res.min_clearance_m < -0.03  # deepest at the end


def test_contact_only_between_waypoints_is_caught(piper, table):
    # a pole the gripper sweeps through when joint 1 turns from -0.5 to +0.5 rad
    scene = np.concatenate([table, cylinder_surface((0.30, 0.0), 0.015, 0.0, 0.5, spacing=0.005)])
    q = np.array([piper.q_home + [-0.5, 0, 0, 0, 0, 0], piper.q_home + [0.5, 0, 0, 0, 0, 0]])
    coarse = verify_trajectory(piper, q, scene, interp=1)
    assert coarse.collision_free  # both waypoints are clear of the pole
    dense = verify_trajectory(piper, q, scene, interp=10)
    assert not dense.collision_free
    assert dense.worst_scene.body_B in {"link5", "link6", "link7", "link8"}
    assert 0.3 <= dense.worst_scene.waypoint <= 0.7  # symmetric sweep: deepest near the middle
    assert all(0.0 < c.waypoint < 1.0 for c in dense.collisions)


def test_carried_object_lift_off_fingers_and_object_collisions(piper, table):
    q_low = piper.q_home + np.array([0.0, 0.6, 0.0, 0.0, 0.0, 0.0])  # G at z ~ 0.11 m
    q = np.linspace(q_low, piper.q_home, 21)                         # straight up to z ~ 0.30 m
    X_WG = piper.X_WG(q_low)
    X_WO = np.eye(4)
    X_WO[:3, 3] = [X_WG[0, 3], X_WG[1, 3], -0.003]  # stands on the table at t = 0 (3 mm into its box)
    X_OG = np.linalg.inv(X_WO) @ X_WG
    rng = np.random.default_rng(1)
    obj_O = np.column_stack([rng.uniform(-0.02, 0.02, (800, 2)), rng.uniform(0.0, 0.06, 800)])
    res = verify_trajectory(piper, q, table, X_OG, obj_O, interp=5)
    assert res.collision_free, res.collisions
    strict = verify_trajectory(piper, q, table, X_OG, obj_O, interp=5,
                               config=SceneVerifyCfg(liftoff_fraction=0.0))
    assert not strict.collision_free
    assert strict.collisions[0].body_B == "carried_object" and strict.collisions[0].dense_index == 0
    # an object filling the space between the fingers is not a collision (the grasp) ...
    between = rng.uniform(-0.01, 0.01, (300, 3))
    held = verify_trajectory(piper, q[-1:].repeat(2, axis=0), table, np.eye(4), between, interp=1)
    assert held.collision_free and held.min_object_robot_distance_m == pytest.approx(SceneVerifyCfg().query_distance)
    # ... but the same object held 0.25 m ahead of G (along the approach axis z_G) hits the
    # table at the low configuration while the robot itself clears it
    X_OG_low = np.eye(4)
    X_OG_low[:3, 3] = [0.0, 0.0, -0.25]  # G at -0.25 m along z_O: O is 0.25 m along +z_G
    X_GO = np.linalg.inv(X_OG_low)
    q_mid = q[0]
    p_W = (piper.X_WG(q_mid) @ X_GO)[:3, 3]
    assert p_W[2] < 0.0  # the object's origin would be under the table
    hit = verify_trajectory(piper, q_mid[None].repeat(2, axis=0), table, X_OG_low, between, interp=1,
                            config=SceneVerifyCfg(liftoff_fraction=0.0))
    assert not hit.collision_free and {c.body_B for c in hit.collisions} == {"carried_object"}


def test_self_collision_is_reported_with_its_bodies(piper, table):
    res = verify_trajectory(piper, np.array([piper.q_home, SELF_COLLIDING_Q]), table, interp=4)
    self_hits = [c for c in res.collisions if c.kind == "self"]
    assert self_hits and {self_hits[0].body_A, self_hits[0].body_B} == {"link1", "link4"}
    assert res.min_self_distance_m < 0 and res.worst_self.dense_index == 4


def test_verifier_is_cached_and_inputs_are_checked(piper, table):
    cfg = SceneVerifyCfg(interp=1)
    v1 = scene_verifier(piper, table, None, cfg)
    assert v1.diagram is scene_verifier(piper, table.copy(), None, cfg).diagram  # built once per scene
    v10 = scene_verifier(piper, table, None, SceneVerifyCfg(interp=10))  # same diagram, own settings
    assert v10.diagram is v1.diagram and v10.cfg.interp == 10 and v1.cfg.interp == 1
    with pytest.raises(SceneCloudError, match=r"\(T\+1, 6\)"):
        verify_trajectory(piper, np.zeros((3, 5)), table)
    with pytest.raises(SceneCloudError, match="X_OG"):
        verify_trajectory(piper, np.zeros((3, 6)), table, X_OG=np.eye(4))
    geo = scene_verifier(piper, table, None, cfg).scene_geometry
    assert geo["n_boxes"] == 1 and geo["cell_m"] == 0.01  # a flat table top is one box


# ---------------------------------------------------------------- lift-off (planted faults)
def _resting_object(piper, depth: float):
    """A 4x4x6 cm block held at G, its base ``depth`` m below the table top z = 0 at q_low."""
    q_low = piper.q_home + np.array([0.0, 0.6, 0.0, 0.0, 0.0, 0.0])  # G at z ~ 0.11 m
    X_WG = piper.X_WG(q_low)
    X_WO = np.eye(4)
    X_WO[:3, 3] = [X_WG[0, 3], X_WG[1, 3], -depth]
    X_OG = np.linalg.inv(X_WO) @ X_WG
    rng = np.random.default_rng(1)
    obj_O = np.column_stack([rng.uniform(-0.02, 0.02, (800, 2)), rng.uniform(0.0, 0.06, 800)])
    return q_low, X_OG, obj_O


def _object_low_z(piper, Q: np.ndarray, X_OG: np.ndarray, obj_O: np.ndarray) -> np.ndarray:
    """Lowest z in W of the object's points at each dense configuration Q (K, 6)."""
    X_GO = np.linalg.inv(X_OG)
    return np.array([float((obj_O @ (piper.X_WG(qk) @ X_GO)[:3, :3].T + (piper.X_WG(qk) @ X_GO)[:3, 3])[:, 2].min())
                     for qk in Q])


def _dense(q: np.ndarray, n: int) -> np.ndarray:
    s = np.arange((len(q) - 1) * n + 1) / n
    i0 = np.minimum(np.floor(s).astype(int), len(q) - 2)
    f = (s - i0)[:, None]
    return q[i0] * (1 - f) + q[i0 + 1] * f


def test_object_resting_deep_in_the_support_lifts_off(piper, table):
    q_low, X_OG, obj_O = _resting_object(piper, 0.015)
    q = np.linspace(q_low, piper.q_home, 21)  # straight up, ~1 cm per waypoint
    res = verify_trajectory(piper, q, table, X_OG, obj_O, interp=5)
    assert res.collision_free, res.collisions
    lift = res.lift_off
    top = float(scene_verifier(piper, table, obj_O).solid.top_z.max())
    assert 0.0 <= top <= 0.005  # the box top: the table at z = 0, rounded up
    # start depth = base depth + box top (+- the pieces' 1 mm thickening)
    assert lift["start_depth_m"] == pytest.approx(0.015 + top, abs=1.5e-3)
    assert lift["start_distance_m"] == pytest.approx(-lift["start_depth_m"])
    assert lift["window_waypoints"] == 3  # ceil(0.1 * 21), the cost's mask
    assert lift["tolerated_to_m"] == pytest.approx(lift["start_distance_m"] - SceneVerifyCfg().support_tolerance)
    assert lift["n_tolerated"] >= 1 and lift["deepest_tolerated_m"] >= lift["tolerated_to_m"]
    # the old fixed 1 cm tolerance would have called the demonstrated start a collision
    strict = verify_trajectory(piper, q, table, X_OG, obj_O, interp=5, config=SceneVerifyCfg(liftoff_fraction=0.0))
    assert strict.collisions[0].body_B == "carried_object" and strict.collisions[0].dense_index == 0
    assert strict.lift_off["tolerated_to_m"] is None and strict.lift_off["window_waypoints"] == 0


def test_clearance_without_the_resting_contact_is_what_the_lifted_object_keeps(piper, table):
    """The least scene clearance of a lift is the object leaving its support (about 0: the
    resting contact); without that contact it is the object's height above the table at
    the end of the lift-off window."""
    q_low, X_OG, obj_O = _resting_object(piper, 0.015)
    q = np.linspace(q_low, piper.q_home, 21)  # straight up, ~1 cm per waypoint
    n = 5
    res = verify_trajectory(piper, q, table, X_OG, obj_O, interp=n)
    assert res.collision_free and res.lift_off["window_waypoints"] == 3
    assert res.worst_scene.body_B == "carried_object" and res.worst_scene.waypoint < 3
    assert 0.0 <= res.min_clearance_m < 2e-3   # emerging from the support, inside the window
    top = float(scene_verifier(piper, table, obj_O).solid.top_z.max())
    low = _object_low_z(piper, _dense(q, n), X_OG, obj_O)
    k = 3 * n                                  # the first configuration after the window
    assert res.worst_scene_excl_rest.body_B == "carried_object" and res.worst_scene_excl_rest.dense_index == k
    assert res.min_clearance_excl_rest_m == pytest.approx(low[k] - top, abs=1.5e-3)
    assert 0.008 < res.min_clearance_excl_rest_m < res.min_clearance_m + 0.02


def test_going_deeper_than_at_the_start_during_lift_off_is_caught(piper, table):
    q_low, X_OG, obj_O = _resting_object(piper, 0.015)
    q_down = q_low + np.array([0.0, 0.08, 0.0, 0.0, 0.0, 0.0])  # pushes the object further down
    q = np.concatenate([np.linspace(q_low, q_down, 3), np.linspace(q_down, piper.q_home, 19)[1:]])  # 21 waypoints
    n = 10
    res = verify_trajectory(piper, q, table, X_OG, obj_O, interp=n)
    assert not res.collision_free
    hit = res.collisions[0]
    assert (hit.kind, hit.body_A, hit.body_B) == ("scene", "scene", "carried_object")
    assert hit.waypoint < res.lift_off["window_waypoints"] == 3  # inside the window
    assert hit.distance_m < res.lift_off["tolerated_to_m"]
    # ground truth: the first dense configuration whose lowest object point is more than the
    # tolerance below its start height
    low = _object_low_z(piper, _dense(q, n), X_OG, obj_O)
    k_true = int(np.argmax(low < low[0] - SceneVerifyCfg().support_tolerance))
    assert k_true > 0 and abs(hit.dense_index - k_true) <= 2


def test_touching_the_scene_after_the_lift_off_window_is_caught(piper, table):
    q_low, X_OG, obj_O = _resting_object(piper, 0.015)
    # up to q_home in 2 waypoints, hold, then back down to the start pose at the end
    q = np.concatenate([np.linspace(q_low, piper.q_home, 3), np.linspace(piper.q_home, q_low, 9)[1:]])  # 11 waypoints
    n = 10
    res = verify_trajectory(piper, q, table, X_OG, obj_O, interp=n)
    assert res.lift_off["window_waypoints"] == 2 and res.lift_off["n_tolerated"] >= 1
    assert not res.collision_free
    hit = [c for c in res.collisions if c.body_B == "carried_object"][0]
    assert hit.kind == "scene" and hit.waypoint >= 2  # after the window
    top = float(scene_verifier(piper, table, obj_O).solid.top_z.max())
    low = _object_low_z(piper, _dense(q, n), X_OG, obj_O)
    k_true = next(k for k in range(2 * n, len(low)) if low[k] < top)
    assert abs(hit.dense_index - k_true) <= 2
    assert res.min_clearance_m == pytest.approx(res.lift_off["start_distance_m"], abs=2e-3)  # back at the start depth


def test_lift_off_window_is_the_costs_window():
    from jfto_drake.collision import CollisionCfg
    from jfto_drake.collision.robot_terms import liftoff_waypoints

    assert SceneVerifyCfg().liftoff_fraction == CollisionCfg().liftoff_fraction == 0.1
    assert [liftoff_waypoints(0.1, n) for n in (1, 10, 11, 21, 33, 64)] == [1, 1, 2, 3, 4, 7]
    assert liftoff_waypoints(0.0, 33) == 0 and liftoff_waypoints(1.0, 33) == 33
    with pytest.raises(SceneCloudError, match="liftoff_fraction"):
        liftoff_waypoints(1.5, 33)


def test_the_tasks_lift_off_window_replaces_the_fixed_fraction(piper, table):
    from jfto_drake.collision import CollisionWindows

    q_low, X_OG, obj_O = _resting_object(piper, 0.015)
    # rises only from waypoint 4 on: the fixed 10% window (3 of 21 waypoints) calls the
    # resting start a collision at waypoint 3, the task's 20% window (5) tolerates it
    q = np.concatenate([np.repeat(q_low[None], 4, axis=0), np.linspace(q_low, piper.q_home, 18)[1:]])  # 21
    fixed = verify_trajectory(piper, q, table, X_OG, obj_O, interp=5)
    assert not fixed.collision_free and fixed.collisions[0].waypoint == pytest.approx(3.0)
    w = CollisionWindows(0.2, (), "task.json extra.liftoff_phase")
    res = verify_trajectory(piper, q, table, X_OG, obj_O, interp=5, windows=w)
    assert res.collision_free, res.collisions
    assert res.lift_off["window_waypoints"] == 5 and res.lift_off["source"] == w.source
