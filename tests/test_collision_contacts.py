"""Contact phases (a tool demonstrated inside a fixture) and the task's windows: the cost and
the verification tolerate the demonstrated contact only in its interval, near where the
demonstrations make it, and only as deep as they go (+2 mm). Planted faults: deeper than
demonstrated, outside the interval, away from the demonstrated place."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake.collision import GridDistanceField, SceneCloudError, verify_trajectory
from jfto_drake.collision.synthetic import box_surface, table_top
from jfto_drake.collision.windows import (LIFTOFF_FRACTION, CollisionWindows, ContactPhase, liftoff_waypoints,
                                          task_windows)

DIP = np.array([0.0, 0.04, 0.12, 0.2, 0.26, 0.3, 0.26, 0.2, 0.12, 0.04, 0.0])  # joint 2 offsets, 11 waypoints


@pytest.fixture(scope="module")
def piper():
    from jfto_drake.robot import Piper

    return Piper()


def _object_W(piper, q: np.ndarray, X_OG: np.ndarray, obj_O: np.ndarray) -> np.ndarray:
    """(K, N, 3) object points in W along q (K, 6)."""
    X = np.stack([piper.X_WG(qk) @ np.linalg.inv(X_OG) for qk in q])
    return np.einsum("kij,nj->kni", X[:, :3, :3], obj_O) + X[:, None, :3, 3]


@pytest.fixture(scope="module")
def setup(piper):
    """A block held 15 cm below G dips 1 cm into a foam block at waypoint 5 (phase 0.5)."""
    q = piper.q_home + DIP[:, None] * np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    X_WG = piper.X_WG(q[0])
    X_WO = np.eye(4)
    X_WO[:3, 3] = [X_WG[0, 3], X_WG[1, 3], X_WG[2, 3] - 0.15]
    X_OG = np.linalg.inv(X_WO) @ X_WG
    rng = np.random.default_rng(1)
    obj_O = np.column_stack([rng.uniform(-0.02, 0.02, (800, 2)), rng.uniform(0.0, 0.06, 800)])
    P = _object_W(piper, q, X_OG, obj_O)
    low = P[..., 2].min(axis=1)
    top = float(low[5] + 0.01)
    xy = P[5].mean(axis=0)[:2]
    assert low.min() > 0.03 and low[5] < top  # clear of the table; into the block only around t = 5
    scene = np.concatenate([table_top(spacing=0.01),
                            box_surface((xy[0], xy[1], top / 2), (0.16, 0.16, top), spacing=0.01)])
    X_WO_t = np.stack([piper.X_WG(qk) for qk in q]) @ np.linalg.inv(X_OG)
    return q, X_OG, obj_O, scene, X_WO_t


def _contact(X_WO_t: np.ndarray, start: float, end: float, shift=(0.0, 0.0, 0.0)) -> ContactPhase:
    """A contact phase whose one demonstration is the planned object at waypoints in [start, end]
    (waypoint t has phase t / 10), optionally shifted by ``shift`` (m)."""
    t = np.arange(11)
    k = t[(t / 10 >= start - 1e-9) & (t / 10 <= end + 1e-9)]
    X = X_WO_t[k].copy()
    X[:, :3, 3] += np.asarray(shift)
    far = X.copy()
    far[:, :3, 3] += [0.0, 0.4, 0.0]  # a second demonstration elsewhere (the rule takes the nearest)
    return ContactPhase("foam_block", start, end, k / 10.0, np.stack([far, X]))


def test_demonstrated_contact_is_tolerated_only_as_demonstrated(piper, setup):
    q, X_OG, obj_O, scene, X_WO_t = setup
    n = 10
    strict = verify_trajectory(piper, q, scene, X_OG, obj_O, interp=n)
    assert not strict.collision_free  # without the contact phase the dip is a collision
    first = strict.collisions[0]
    assert (first.kind, first.body_B) == ("scene", "carried_object") and 3 < first.waypoint < 5
    win = CollisionWindows(0.0, (_contact(X_WO_t, 0.3, 0.7),), "test")
    res = verify_trajectory(piper, q, scene, X_OG, obj_O, interp=n, windows=win)
    assert res.collision_free, res.collisions
    rep = res.contacts[0]
    assert rep["fixture"] == "foam_block" and rep["n_tolerated"] > 0
    # the demonstrated depth is the plan's own deepest penetration (the plan follows the demo)
    assert rep["demo_depth_m"] == pytest.approx(-strict.min_clearance_m, abs=1e-9)
    assert rep["demo_depth_m"] > 0.009 and rep["tolerated_to_m"] == pytest.approx(-(rep["demo_depth_m"] + 0.002))
    assert rep["deepest_tolerated_m"] == pytest.approx(strict.min_clearance_m, abs=1e-9)
    assert rep["dense_range"] == [30, 70]


def test_going_deeper_than_demonstrated_is_caught_at_the_right_time(piper, setup):
    q, X_OG, obj_O, scene, X_WO_t = setup
    deeper = q.copy()
    deeper[5, 1] += 0.05  # 5 cm further along the dip at waypoint 5: deeper than demonstrated
    win = CollisionWindows(0.0, (_contact(X_WO_t, 0.3, 0.7),), "test")
    n = 10
    res = verify_trajectory(piper, deeper, scene, X_OG, obj_O, interp=n, windows=win)
    assert not res.collision_free
    hit = res.collisions[0]
    assert (hit.kind, hit.body_A, hit.body_B) == ("scene", "scene", "carried_object")
    assert hit.distance_m < res.contacts[0]["tolerated_to_m"] and 4 < hit.waypoint <= 5
    # ground truth: the first dense configuration whose object goes more than the tolerance
    # below the demonstrated lowest point (the block's top is flat)
    s = np.arange(10 * n + 1) / n
    i0 = np.minimum(np.floor(s).astype(int), 9)
    Q = deeper[i0] + (deeper[i0 + 1] - deeper[i0]) * (s - i0)[:, None]
    low = _object_W(piper, Q, X_OG, obj_O)[..., 2].min(axis=1)
    demo_low = _object_W(piper, q[5:6], X_OG, obj_O)[..., 2].min()
    k_true = int(np.argmax(low < demo_low - 0.002))
    assert abs(hit.dense_index - k_true) <= 2


def test_contact_outside_its_interval_or_away_from_the_demonstration_is_caught(piper, setup):
    q, X_OG, obj_O, scene, X_WO_t = setup
    strict = verify_trajectory(piper, q, scene, X_OG, obj_O, interp=10)
    first = strict.collisions[0]
    for c in (_contact(X_WO_t, 0.8, 1.0),                      # the demonstrations touch later
              _contact(X_WO_t, 0.3, 0.7, shift=(0.0, 0.05, 0.0))):  # ... or 5 cm to the side
        res = verify_trajectory(piper, q, scene, X_OG, obj_O, interp=10, windows=CollisionWindows(0.0, (c,), "t"))
        assert not res.collision_free and res.contacts[0]["n_tolerated"] == 0
        hit = res.collisions[0]
        assert (hit.body_B, hit.dense_index) == ("carried_object", first.dense_index)


def test_cost_prices_only_what_goes_beyond_the_demonstrated_contact(piper, setup):
    from jfto_drake.collision import CollisionCfg, RobotSceneCollision

    q, X_OG, obj_O, scene, X_WO_t = setup
    grid = GridDistanceField.from_points(scene)
    cfg = CollisionCfg(liftoff_fraction=0.0)
    win = CollisionWindows(0.0, (_contact(X_WO_t, 0.3, 0.7),), "test")
    rc = RobotSceneCollision(piper, grid, obj_O, config=cfg, windows=win)
    plain = RobotSceneCollision(piper, grid, obj_O, config=cfg)
    X = torch.tensor(X_OG)
    pts, _, _, off = rc.points_and_offsets_W(torch.tensor(q[None]), X)
    n = rc.n_spheres
    obj = pts[0, :, n:]
    D = rc.contact_depths_m[0]
    assert D == pytest.approx(-float(grid.distance_torch(obj).min()), abs=1e-12) and D > 0.009
    hinge = torch.relu(0.01 - (grid.distance_torch(obj) - off[0, :, n:]))  # (T+1, N)
    assert float(hinge.sum()) == 0.0  # the plan is the demonstration: the contact costs nothing
    assert torch.all(off[0, :3] == 0) and torch.all(off[0, 8:] == 0) and torch.all(off[0, :, :n] == 0)
    assert float(off[0, 5, n:].min()) == pytest.approx(-(D + 0.002) - 0.01)
    assert float(plain.score_torch(torch.tensor(q[None]), X)) > 0.5
    deeper = q.copy()
    deeper[5, 1] += 0.05
    s = float(rc.score_torch(torch.tensor(deeper[None]), X))
    assert s > 0.1  # deeper than demonstrated (+2 mm) costs
    # the same dip outside the interval costs as much as without the contact phase
    late = RobotSceneCollision(piper, grid, obj_O, config=cfg,
                               windows=CollisionWindows(0.0, (_contact(X_WO_t, 0.8, 1.0),), "t"))
    assert float(late.score_torch(torch.tensor(q[None]), X)) == pytest.approx(
        float(plain.score_torch(torch.tensor(q[None]), X)), rel=1e-12)


def test_numpy_offsets_equal_the_torch_offsets_bit_for_bit(piper, setup):
    """The numpy cost's hinge offsets (``_offsets_np``) are the torch route's (``_offsets``) to the bit,
    with lift-off and set-down windows (a margin wide enough that the resting object's points lie
    within it) and a contact phase, for plans on, near and away from the demonstrated contact;
    planted: one offset changed is told apart."""
    from jfto_drake.collision import CollisionCfg, RobotSceneCollision

    q, X_OG, obj_O, scene, X_WO_t = setup
    grid = GridDistanceField.from_points(scene)
    win = CollisionWindows(0.2, (_contact(X_WO_t, 0.3, 0.7, shift=(0.0, 0.0, 0.004)),), "test")  # lift-off 20%
    m = 0.2
    cfg = CollisionCfg(margin=m, liftoff_fraction=0.2, setdown_fraction=0.2)
    rc = RobotSceneCollision(piper, grid, obj_O, config=cfg, windows=win)
    n, N = rc.n_spheres, len(rc.object_points_O)
    seen_contact, seen_ends = set(), set()
    for dq in (0.0, 0.004, 0.3):
        qq = q.copy()
        qq[:, 1] += dq
        pts, _, _, off_t = rc.points_and_offsets_W(torch.tensor(qq[None]), torch.tensor(X_OG))
        obj = pts[0, :, n:].numpy()
        d_obj = grid.distance_and_gradient(obj.reshape(-1, 3))[0].reshape(obj.shape[:2])
        off_np = rc._offsets_np(obj, d_obj)
        off_ref = rc._offsets(torch.as_tensor(obj[None]), torch.float64, d_obj[None])[0].numpy()
        assert off_np.shape == off_ref.shape == (len(qq), n + N)
        assert np.array_equal(off_np, off_ref) and np.array_equal(np.signbit(off_np), np.signbit(off_ref))
        assert np.allclose(off_ref, off_t[0].numpy(), rtol=0, atol=1e-12)  # the route's own field distances
        seen_contact.add(bool((off_np[3:8, n:] < -(m + 0.002)).any()))
        seen_ends.add(bool((off_np[:3, n:] < 0).any() and (off_np[-3:, n:] < 0).any()))
    assert seen_contact == {True, False}  # the contact floor applied to some plans' points, not to others'
    assert True in seen_ends  # and the lift-off and set-down windows to the resting object's
    planted = off_np.copy()
    planted[0, n] = planted[0, n] - 1e-9
    assert not np.array_equal(rc._offsets_np(obj, d_obj), planted)


def test_task_windows_sources_and_validation(monkeypatch):
    import sys

    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import shipped_task_dir

    d = shipped_task_dir("drill")
    if not (d / "task.json").is_file():
        pytest.skip(f"benchmark task not generated at {d}")
    demos = DemoSet.load(d)
    monkeypatch.setitem(sys.modules, "jfto_drake.data.phases", None)  # no phase helpers: metadata or defaults
    w = task_windows(demos)
    if "liftoff_phase" in demos.metadata.extra:
        assert w.liftoff_phase == pytest.approx(demos.metadata.extra["liftoff_phase"])
    else:
        assert w.liftoff_phase == LIFTOFF_FRACTION and "default" in w.source
    demos.metadata.extra = {**demos.metadata.extra, "liftoff_phase": 0.2,
                            "contact_phases": [{"fixture": "foam_block", "start": 0.4, "end": 0.6}]}
    w = task_windows(demos)
    assert w.liftoff_phase == 0.2 and w.source == "task.json extra.liftoff_phase"
    (c,) = w.contacts
    assert c.fixture == "foam_block" and c.X_WO_demos.shape == (len(demos), len(c.phases), 4, 4)
    np.testing.assert_allclose(c.X_WO_demos[3, 0], demos[3].pose_at(np.array([0.4]))[0], atol=1e-12)
    assert liftoff_waypoints(w.liftoff_phase, 33) == 7
    with pytest.raises(SceneCloudError, match="liftoff_phase"):
        CollisionWindows(1.5)
    with pytest.raises(SceneCloudError, match="start <= end"):
        CollisionWindows(0.1, (ContactPhase("x", 0.6, 0.4, np.zeros(2), np.zeros((1, 2, 4, 4))),))
    demos.metadata.extra["contact_phases"] = [{"start": 0.1}]
    with pytest.raises(SceneCloudError, match="fixture"):
        task_windows(demos)
