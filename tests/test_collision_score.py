"""S_C (closed forms, normalisation, masks), its gradient on the Piper, the hard
clearance constraint (Jacobian vs finite differences, Drake Eval) and self-collision."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake.collision import ExactDistanceField, GridDistanceField, SceneCloudError, collision_score_torch
from jfto_drake.collision.synthetic import table_top, tabletop_scene

SELF_COLLIDING_Q = np.array([0.604, 1.205, -0.008, 1.762, 0.453, 0.945])  # link1 vs link4 (Drake: -8.8 mm)


@pytest.fixture(scope="module")
def plane() -> ExactDistanceField:
    return ExactDistanceField(table_top(x=(-0.5, 0.5), y=(-0.5, 0.5), spacing=0.005))


@pytest.fixture(scope="module")
def piper():
    from jfto_drake.robot import Piper

    return Piper()


@pytest.fixture(scope="module")
def fk(piper):
    from jfto_drake.robot import PiperTorchFK

    return PiperTorchFK(piper)


@pytest.fixture(scope="module")
def grid() -> GridDistanceField:
    return GridDistanceField.from_points(tabletop_scene())


def test_score_closed_form_on_a_plane(plane):
    # points straight above cloud points (x, y on the 5 mm lattice): distance = height exactly
    l = 0.01
    z = torch.tensor([[0.30, 0.012], [0.015, 0.004], [0.020, 0.000]], dtype=torch.float64)  # (T+1=3, P=2)
    radii = torch.tensor([0.005, 0.0], dtype=torch.float64)
    pts = torch.zeros(1, 3, 2, 3, dtype=torch.float64)
    pts[0, :, 0, :2] = torch.tensor([0.1, 0.2], dtype=torch.float64)
    pts[0, :, 1, :2] = torch.tensor([-0.2, 0.05], dtype=torch.float64)
    pts[0, :, :, 2] = z
    clear = z - radii
    expect = torch.clamp(l - clear, min=0).sum() / l / 2  # (1/T) with T = 2 (three waypoints)
    s = collision_score_torch(plane, pts, radii, margin=l)
    assert s.shape == (1,)
    assert float(s[0]) == pytest.approx(float(expect), abs=1e-12)
    # by hand: clearances 0.295, 0.012 | 0.010, 0.004 | 0.015, 0.0 -> hinges 0, 0 | 0, 0.6 | 0, 1.0 -> 1.6 / 2
    assert float(s[0]) == pytest.approx(0.8, abs=1e-12)


def test_score_is_zero_when_safe_and_grows_as_spheres_enter_the_margin(plane):
    heights = np.linspace(0.05, -0.01, 61)  # sphere of radius 2 cm descending onto the table
    pts = torch.zeros(len(heights), 4, 1, 3, dtype=torch.float64)
    pts[..., 2] = torch.as_tensor(heights + 0.02)[:, None, None]
    s = collision_score_torch(plane, pts, torch.tensor([0.02], dtype=torch.float64)).numpy()
    assert np.all(s[heights >= 0.01] == 0.0)
    inside = heights < 0.01
    assert np.all(np.diff(s[inside]) > 0)  # strictly growing once within the margin
    # one waypoint of four at clearance -l counts (1 - (-l)/l)... every waypoint equal: 4 * 2 / 3
    assert s[-1] == pytest.approx(4 * (0.01 - (-0.01)) / 0.01 / 3, abs=1e-9)


def test_active_mask_and_bad_inputs(plane):
    pts = torch.zeros(2, 3, 2, 3, dtype=torch.float64)  # every point on the table: hinge 1
    radii = torch.zeros(2, dtype=torch.float64)
    full = collision_score_torch(plane, pts, radii)
    np.testing.assert_allclose(full.numpy(), [3.0, 3.0])
    active = torch.ones(3, 2, dtype=torch.bool)
    active[0] = False
    np.testing.assert_allclose(collision_score_torch(plane, pts, radii, active=active).numpy(), [2.0, 2.0])
    with pytest.raises(SceneCloudError, match="margin"):
        collision_score_torch(plane, pts, radii, margin=0.0)
    with pytest.raises(SceneCloudError, match="B, T"):
        collision_score_torch(plane, pts[0], radii)
    with pytest.raises(SceneCloudError, match="radii"):
        collision_score_torch(plane, pts, torch.zeros(3, dtype=torch.float64))


def test_gradient_of_S_C_moves_a_colliding_piper_out_of_the_table(piper, fk, grid):
    from jfto_drake.collision import RobotSceneCollision, verify_trajectory

    rc = RobotSceneCollision(piper, grid, fk=fk)
    q0 = piper.q_home + np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])  # fingers 4 cm into the table
    q = torch.tensor(q0[None, None], requires_grad=True)
    s0 = float(rc.score_torch(q)[0].detach())
    assert s0 > 1.0
    opt = torch.optim.SGD([q], lr=0.002)
    for _ in range(60):
        opt.zero_grad()
        s = rc.score_torch(q).sum()
        if float(s.detach()) == 0.0:
            break
        s.backward()
        opt.step()
    assert float(rc.score_torch(q.detach())[0]) == 0.0
    clear, _ = rc.clearance_torch(q.detach())
    assert float(clear.min()) >= 0.01 - 1e-9
    # the independent check agrees that the gripper left the table
    qe = q.detach().numpy()[0]
    res = verify_trajectory(piper, np.repeat(qe, 2, axis=0), tabletop_scene(), interp=1)
    assert res.collision_free and res.min_clearance_m > 0.0
    assert not verify_trajectory(piper, np.repeat(q0[None], 2, axis=0), tabletop_scene(), interp=1).collision_free


def test_offsets_shift_the_hinge_closed_form(plane):
    # heights above the plane (exact distance = height), offsets o: hinge max(0, l - (d - o)) / l
    l = 0.01
    z = torch.tensor([[0.004, -0.003], [0.002, -0.006], [0.030, 0.000]], dtype=torch.float64)  # (T+1, P)
    pts = torch.zeros(1, 3, 2, 3, dtype=torch.float64)
    pts[0, :, 0, :2] = torch.tensor([0.1, 0.2], dtype=torch.float64)
    pts[0, :, 1, :2] = torch.tensor([-0.2, 0.05], dtype=torch.float64)
    pts[0, :, :, 2] = z
    radii = torch.zeros(2, dtype=torch.float64)
    o = torch.tensor([[-0.006, -0.013], [-0.006, -0.013], [0.0, 0.0]], dtype=torch.float64)  # min(d_0 - l, 0)
    s = collision_score_torch(plane, pts, radii, margin=l, offsets=o)
    # by hand: t=0 hinges 0, 0 (resting as at t = 0); t=1: 0.2, 0.3 (2 and 3 mm deeper); t=2: 0, 1
    assert float(s[0]) == pytest.approx((0.2 + 0.3 + 1.0) / 2, abs=1e-12)
    assert float(collision_score_torch(plane, pts, radii, margin=l, offsets=torch.zeros(3, 2, dtype=torch.float64))[0]) \
        == pytest.approx(float(collision_score_torch(plane, pts, radii, margin=l)[0]), abs=1e-15)  # paper's S_C
    with pytest.raises(SceneCloudError, match="offsets"):
        collision_score_torch(plane, pts, radii, offsets=torch.zeros(3, 3, dtype=torch.float64))


def _resting_object_on_table(piper, depth: float = 0.0):
    q0 = piper.q_home
    X_WG = piper.X_WG(q0)
    X_WO = np.eye(4)
    X_WO[:3, 3] = [X_WG[0, 3], X_WG[1, 3], 0.002 - depth]  # object standing on (or in) the table under G
    X_OG = np.linalg.inv(X_WO) @ X_WG
    rng = np.random.default_rng(0)
    obj_O = np.column_stack([rng.uniform(-0.02, 0.02, (300, 2)), rng.uniform(0.0, 0.05, 300)])
    return q0, X_OG, obj_O


def test_lift_off_resting_as_at_t0_costs_zero_and_only_sinking_costs(piper, fk, grid):
    from jfto_drake.collision import CollisionCfg, RobotSceneCollision

    q0, X_OG, obj_O = _resting_object_on_table(piper, depth=0.004)
    q = torch.tensor(np.repeat(q0[None, None], 10, axis=1))  # never lifts
    X = torch.tensor(X_OG)
    with_lift = RobotSceneCollision(piper, grid, obj_O, config=CollisionCfg(liftoff_fraction=0.3), fk=fk)
    no_lift = RobotSceneCollision(piper, grid, obj_O, config=CollisionCfg(liftoff_fraction=0.0), fk=fk)
    pts, radii, active, off = with_lift.points_and_offsets_W(q, X)
    n, l = with_lift.n_spheres, 0.01
    assert active.all() and torch.all(off[0, :, :n] == 0) and torch.all(off[0, 3:] == 0)  # 3 of 10 waypoints
    d0 = grid.distance_torch(pts[0, 0, n:])
    assert float(d0.min()) < 0  # the base is in the (rounded-up) table top
    np.testing.assert_allclose(off[0, :3, n:].numpy(), np.minimum(d0.numpy() - l, 0.0)[None].repeat(3, 0), atol=1e-15)
    # resting exactly as at t = 0 costs nothing inside the window, the paper's S_C after it
    pw_obj = torch.relu(l - grid.distance_torch(pts[..., n:, :]))[0]  # (T+1, N)
    s_l, s_n = float(with_lift.score_torch(q, X)), float(no_lift.score_torch(q, X))
    assert s_n - s_l == pytest.approx(float(pw_obj[:3].sum()) / l / 9, rel=1e-9)
    assert s_n > s_l > 0
    # planted fault: the object 1 cm deeper at waypoint 1 (inside the window), same offsets
    deeper = pts.clone()
    deeper[0, 1, n:, 2] -= 0.01
    from jfto_drake.collision import collision_score_torch as S

    base = float(S(grid, pts, radii, l, active, offsets=off))
    sunk = float(S(grid, deeper, radii, l, active, offsets=off))
    d1 = grid.distance_torch(deeper[0, 1, n:])
    expect = float(torch.relu(torch.minimum(d0 - l, torch.zeros_like(d0)) + l - d1).sum()) / l / 9
    assert sunk - base == pytest.approx(expect, rel=1e-9) and expect > 0.5  # every point costs its extra depth
    # the gradient of the window's cost lifts the sunk object back up
    p = deeper.clone().requires_grad_(True)
    S(grid, p, radii, l, active, offsets=off).sum().backward()
    gz = p.grad[0, 1, n:, 2]
    low = d0 < l  # points that start within the margin: their floor is their t = 0 distance
    assert float(gz[low].max()) < 0 and float(gz.max()) <= 0  # moving up lowers the cost


def test_lift_off_cost_penalises_a_planted_sinking_trajectory_at_the_right_waypoint(piper, fk, grid):
    from jfto_drake.collision import CollisionCfg, RobotSceneCollision

    q0, X_OG, obj_O = _resting_object_on_table(piper)
    q_down = q0 + np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0])  # pushes the object into the table
    q = np.stack([q0, q_down, q0, q0, q0, q0, q0, q0, q0, q0, q0])  # 11 waypoints, window ceil(0.3 * 11) = 4
    rc = RobotSceneCollision(piper, grid, obj_O, config=CollisionCfg(liftoff_fraction=0.3), fk=fk)
    pts, radii, active, off = rc.points_and_offsets_W(torch.tensor(q[None]), torch.tensor(X_OG))
    n = rc.n_spheres
    clear = grid.distance_torch(pts[0, :, n:]) - off[0, :, n:]
    per_wp = torch.relu(0.01 - clear).sum(-1)  # the object's hinge per waypoint
    assert float(per_wp[0]) == 0.0 and float(per_wp[2:4].sum()) == 0.0  # resting as at t = 0
    assert float(per_wp[1]) > 0.0  # the sink is priced where it happens
    assert float(rc.score_torch(torch.tensor(q[None]), torch.tensor(X_OG))) > \
        float(rc.score_torch(torch.tensor(np.repeat(q0[None, None], 11, axis=1)), torch.tensor(X_OG)))


def test_hard_clearance_constraint_jacobian_and_drake_eval(piper, fk, grid):
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
    from pydrake.solvers import MathematicalProgram

    from jfto_drake.collision import CollisionCfg, RobotSceneCollision, SceneClearanceConstraint

    rng = np.random.default_rng(1)
    obj_O = rng.uniform(-0.02, 0.02, (40, 3))
    rc = RobotSceneCollision(piper, grid, obj_O, config=CollisionCfg(liftoff_fraction=0.0), fk=fk)
    X_OG = np.eye(4)
    X_OG[:3, 3] = [0.0, 0.0, -0.03]
    con = SceneClearanceConstraint(rc, X_OG)
    q = np.linspace(piper.q_home, piper.q_home + np.array([0.3, 0.8, -0.2, 0.1, 0.2, 0.3]), 5)
    c, J, act = con.value_and_jacobian(q)
    assert c.shape == (5, rc.n_spheres + 40) and J.shape == c.shape + (6,)
    h = 1e-6
    fd = np.zeros_like(J)
    for j in range(6):
        e = np.zeros_like(q)
        e[:, j] = h
        fd[..., j] = (con.value_and_jacobian(q + e)[0] - con.value_and_jacobian(q - e)[0]) / (2 * h)
    # exclude points sitting within 1e-5 of a grid cell face (the trilinear gradient jumps there)
    pts, _, _ = rc.points_W(torch.tensor(q[None]), torch.tensor(X_OG))
    u = (pts[0].numpy() - grid.origin_W) / grid.spacing
    ok = np.all(np.abs(u - np.round(u)) > 1e-4, axis=-1)
    np.testing.assert_allclose(J[ok], fd[ok], atol=1e-6)
    prog = MathematicalProgram()
    qv = prog.NewContinuousVariables(5, 6, "q")
    b = con.add_to(prog, qv)
    y = b.evaluator().Eval(InitializeAutoDiff(q.reshape(-1)))
    np.testing.assert_allclose(ExtractValue(y).ravel(), c.ravel(), atol=1e-12)
    G = ExtractGradient(y).reshape(5, -1, 5, 6)
    for t in range(5):
        np.testing.assert_allclose(G[t, :, t], J[t], atol=1e-12)
        assert np.all(G[t, :, np.arange(5) != t] == 0.0)


def test_self_collision_constraint_uses_drakes_geometry(piper):
    from jfto_drake.collision import SelfCollision

    assert piper.self_collisions(SELF_COLLIDING_Q)  # the model agrees this pose is self-colliding
    sc = SelfCollision(piper, min_distance=0.0)
    ub = sc.constraint.upper_bound()[0]
    assert sc.eval(piper.q_home)[0] <= ub
    assert sc.eval(SELF_COLLIDING_Q)[0] > ub
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
    from pydrake.solvers import MathematicalProgram

    g = ExtractGradient(sc.eval(InitializeAutoDiff(SELF_COLLIDING_Q)))
    assert g.shape == (1, 6) and np.abs(g).max() > 0
    prog = MathematicalProgram()
    qv = prog.NewContinuousVariables(3, 6, "q")
    bindings = sc.add_to(prog, qv)
    assert len(bindings) == 3 and all(b.variables().size == 6 for b in bindings)


def test_offsets_from_given_distances_equal_the_computed_ones(piper, fk, grid):
    """``_offsets`` with the field's distances handed in (the numpy route's reuse) equals the one that
    computes them, on a resting object whose lift-off and set-down windows both have offsets."""
    from jfto_drake.collision import CollisionCfg, RobotSceneCollision

    q0, X_OG, obj_O = _resting_object_on_table(piper, depth=0.004)
    q = torch.tensor(np.repeat(q0[None, None], 10, axis=1))
    rc = RobotSceneCollision(piper, grid, obj_O, config=CollisionCfg(liftoff_fraction=0.3), fk=fk)
    pts = rc.points_and_offsets_W(q, torch.tensor(X_OG))[0]
    obj = pts[:, :, rc.n_spheres:].detach()
    d = grid.distance_torch(obj.reshape(-1, 3)).reshape(obj.shape[:3]).numpy()
    ref = rc._offsets(obj, torch.float64)
    got = rc._offsets(obj, torch.float64, d)
    assert float(ref.min()) < 0  # the planted rest gives offsets to compare
    np.testing.assert_array_equal(got.numpy(), ref.numpy())
