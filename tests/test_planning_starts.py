"""Initial guesses and grasp geometry of the planner, on the real Piper FK and a box.

- the solver starts from the program's initial guess (planted: a flat cost must return it);
- the smooth grasp tests agree with ``check_grasp`` on planted faults and have the
  gradient of their finite differences;
- batched IK starts follow a reachable demonstration continuously and rank a reachable
  grasp before an unreachable one; blends of two demonstrations are followed too.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake.planning.adapter import torch_value_and_grad
from jfto_drake.planning.program import add_cost, build_trajectory_program
from jfto_drake.planning.solvers import SnoptCfg, solve_program

from test_planning_grasp_on_object import box_grasp  # noqa: F401  (fixture)


def test_solver_starts_from_the_initial_guess():
    """A constant cost: SNOPT returns its start. Drake orders a (T+1, n) variable matrix
    column-major; a row-major initial-guess vector scrambled every start before the fix."""
    rng = np.random.default_rng(0)
    q_init = rng.uniform(-1, 1, size=(4, 3))
    tp = build_trajectory_program(4, -2 * np.ones(3), 2 * np.ones(3), None, 0.1, q_init=q_init)
    add_cost(tp, torch_value_and_grad(lambda x: 0.0 * x.sum()), "flat")
    res = solve_program(tp, SnoptCfg())
    np.testing.assert_allclose(res.q, q_init, atol=1e-12)


def _shift(X, d_G):
    Y = np.array(X, float)
    Y[:3, 3] = Y[:3, 3] + Y[:3, :3] @ np.asarray(d_G, float)
    return Y


def test_grasp_geometry_matches_check_grasp_on_planted_faults(box_grasp):  # noqa: F811
    from jfto_drake.grasp import check_grasp
    from jfto_drake.grasp.grasp_geometry import GraspGeometry

    P, N, dims, X_OG = box_grasp
    gg = GraspGeometry(P, dims)
    # a GPG grasp, off centre along the closing axis, pushed in along the approach (palm hits),
    # and moved 20 cm away (nothing between the pads)
    cases = {"gpg": X_OG, "off_centre": _shift(X_OG, [0, 0.009, 0]), "palm": _shift(X_OG, [0, 0, 0.06]),
             "away": _shift(X_OG, [0.2, 0, 0])}
    X = np.stack(list(cases.values()))
    r = check_grasp(X, P, dims, normals_O=N)
    ok = gg.satisfied(X)
    v = gg.values(torch.as_tensor(X)).numpy()
    assert r.valid[0] and ok[0]
    assert not r.valid[1:].any() and not ok[1:].any()
    lo, hi = gg.bounds()
    assert abs(v[1, 1]) > hi[1] and v[1, 0] <= 1e-9          # off centre, nothing in the fingers
    assert v[2, 0] > 0.0                                      # object points inside the palm box
    assert v[3, 2] < 1e-6 and v[3, 0] == pytest.approx(0.0, abs=1e-9)  # empty closing region
    # centre: a shift of the grasp by e along y_G moves the centre of a centred grasp by -e
    e = 0.001
    v_e = gg.values(torch.as_tensor(_shift(X_OG, [0, e, 0])[None])).numpy()[0]
    assert v_e[1] - v[0, 1] == pytest.approx(-e, abs=2e-4)


def test_grasp_geometry_gradient_matches_finite_differences(box_grasp):  # noqa: F811
    from jfto_drake.geometry import lie_torch as GT
    from jfto_drake.grasp.grasp_geometry import GraspGeometry

    P, N, dims, X_OG = box_grasp
    gg = GraspGeometry(P, dims)
    X0 = torch.as_tensor(_shift(X_OG, [0.0, 0.003, 0.018]))  # slightly off centre, palm near the box
    xi = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    f = lambda z: gg.values((X0 @ GT.se3_exp(z))[None])[0]  # noqa: E731
    J = torch.autograd.functional.jacobian(f, xi).numpy()
    h = 1e-6
    fd = np.stack([(f(torch.tensor(h * ei)) - f(torch.tensor(-h * ei))).detach().numpy() / (2 * h)
                   for ei in np.eye(6)], axis=1)
    np.testing.assert_allclose(J[:2], fd[:2], rtol=1e-4, atol=1e-6)   # penetration and centre rows
    np.testing.assert_allclose(J[2], fd[2], rtol=1e-4, atol=1e-3)     # count (a sum of ~100 terms)


@pytest.fixture(scope="module")
def piper_paths():
    """The Piper's FK, and two object paths made by FK of smooth joint paths (reachable with
    the grasp X_OG by construction: X_WO = X_WG(q_t) inv(X_OG))."""
    from jfto_drake.geometry import se3_inverse
    from jfto_drake.robot import Piper, PiperTorchFK

    piper = Piper()
    fk = PiperTorchFK(piper)
    s = np.linspace(0, 1, 17)[:, None]
    qa = piper.q_home + s * np.array([0.6, 0.3, -0.2, 0.3, 0.2, 0.5])
    qb = piper.q_home + s * np.array([-0.6, 0.2, -0.3, -0.3, 0.1, -0.5])
    X_OG = np.eye(4)
    X_OG[:3, 3] = [0.0, 0.0, 0.02]
    with torch.no_grad():
        X_WO = np.stack([fk.X_WG(torch.as_tensor(q)).numpy() @ se3_inverse(X_OG) for q in (qa, qb)])
    return piper, fk, X_WO, X_OG, (qa, qb)


def test_batched_starts_follow_a_reachable_demonstration(piper_paths):
    from jfto_drake.planning.starts import make_starts_batched

    piper, fk, X_WO, X_OG, _ = piper_paths
    far = np.array(X_OG)
    far[:3, 3] = [0.0, 0.0, 0.9]          # the object held 0.9 m from G: out of reach along the path
    S = make_starts_batched(fk, piper.q_lower, piper.q_upper, piper.q_home, X_WO, np.stack([far, X_OG]), 2,
                            v_max=piper.v_max, dt=0.1)
    assert S[0].grasp_index == 1 and S[0].reach_fraction == 1.0
    assert S[1].grasp_index == 0 and S[1].reach_fraction < 0.5
    with torch.no_grad():
        X = fk.X_WG(torch.as_tensor(S[0].q)).numpy()
    target = X_WO[S[0].demo] @ X_OG
    assert np.max(np.linalg.norm(X[:, :3, 3] - target[:, :3, 3], axis=1)) < 5e-3
    assert np.max(np.abs(np.diff(S[0].q, axis=0))) < 0.2  # continuous: each waypoint from the previous


def test_blend_starts_follow_each_blend(piper_paths):
    from jfto_drake.planning.starts import blend_starts

    piper, fk, X_WO, X_OG, (qa, qb) = piper_paths
    S = blend_starts(fk, piper.q_lower, piper.q_upper, piper.q_home, X_WO, X_OG, 0, 1, [0.0, 0.3, 1.0])
    assert [s.demo for s in S] == [0, 0, 1]
    for s, w in zip(S, (0.0, 0.3, 1.0)):
        assert s.reached.all()
        with torch.no_grad():
            p = fk.X_WG(torch.as_tensor(s.q)).numpy()[:, :3, 3]
        p_target = ((1 - w) * X_WO[0, :, :3, 3] + w * X_WO[1, :, :3, 3]) + \
            (X_WO[0 if w < 0.5 else 1, :, :3, :3] @ X_OG[:3, 3])
        assert np.max(np.linalg.norm(p - p_target, axis=1)) < 5e-3
        assert np.max(np.abs(np.diff(s.q, axis=0))) < 0.25


def test_shared_fk_gives_the_plain_fk_values_and_gradients_in_one_pass(piper_paths):
    """One FK pass inside ``shared()`` serves X_WG and the link poses; values and gradients as
    with the plain FK, and no sharing outside the scope (two backward passes work)."""
    from jfto_drake.planning.fk_cache import SharedFK

    piper, fk, _, _, (qa, _) = piper_paths
    sfk = SharedFK(fk, opening=0.04)
    q = torch.tensor(qa, requires_grad=True)

    def f(F, scope):
        with scope():
            a = F.X_WG(q.reshape(-1, 6))[:, :3, 3].sum()
            b = F.link_poses(q.reshape(-1, 6), 0.04)[:, 3, :3, 3].square().sum()
        return a + b

    import contextlib

    v_ref = f(fk, contextlib.nullcontext)
    (g_ref,) = torch.autograd.grad(v_ref, q)
    sfk.passes = 0
    v = f(sfk, sfk.shared)
    (g,) = torch.autograd.grad(v, q)
    assert sfk.passes == 1
    assert float(v) == pytest.approx(float(v_ref), rel=1e-12)
    np.testing.assert_allclose(g.numpy(), g_ref.numpy(), rtol=1e-10, atol=1e-12)
    # outside the scope every call is a pass of its own
    sfk.passes = 0
    v2 = sfk.X_WG(q.reshape(-1, 6)).sum() + sfk.link_poses(q.reshape(-1, 6), 0.04).sum()
    torch.autograd.grad(v2, q)
    assert sfk.passes == 1 and sfk._last is None  # X_WG delegated, link_poses counted, nothing cached


def test_grid_field_cache_round_trip(tmp_path):
    """The grid field stored beside the models loads back identical (values and distances)."""
    from types import SimpleNamespace

    from jfto_drake.task_models import _grid_field_cached

    xs = np.linspace(0.0, 0.3, 16)
    P = np.array([[x, y, 0.0] for x in xs for y in xs])
    demos = SimpleNamespace(scene_points_W=P)
    a = _grid_field_cached(demos, tmp_path)
    assert len(list(tmp_path.glob("grid_*.npz"))) == 1
    b = _grid_field_cached(demos, tmp_path)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.origin_W, b.origin_W)
    assert a.spacing == b.spacing
    q = np.random.default_rng(0).uniform([-0.1, -0.1, -0.05], [0.4, 0.4, 0.3], size=(50, 3))
    np.testing.assert_array_equal(a.distance(q), b.distance(q))


def test_reseat_starts_turns_a_tilted_grasp_back_within_the_bounds(box_grasp):  # noqa: F811
    """Planted: the flush box grasp turned 10 deg about its approach axis and shifted 2 mm along
    the closing axis fails the smooth bounds; ``seat_search`` finds a grasp within them turned
    back to within one grid step (2.5 deg) and re-centred, which ``check_grasp`` accepts, and
    ``reseat_starts`` replaces only that start, only when the new guess reaches as far."""
    from jfto_drake.geometry import rotation_angle
    from jfto_drake.grasp import check_grasp
    from jfto_drake.grasp.grasp_geometry import GraspGeometry, GraspGeometryCfg
    from jfto_drake.planning.starts import Start, reseat_starts

    P, N, dims, _ = box_grasp
    gg = GraspGeometry(P, dims, GraspGeometryCfg(n_points=1000), normals_O=N)   # 1000 of the 3000 points: fast
    X0 = np.eye(4)
    X0[:3, :3] = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])   # pads on the x faces
    c, s = np.cos(np.deg2rad(10.0)), np.sin(np.deg2rad(10.0))
    D = np.eye(4)
    D[:2, :2] = [[c, -s], [s, c]]
    X_bad = _shift(X0 @ D, [0.0, 0.002, 0.0])
    assert gg.satisfied(X0[None])[0] and not gg.satisfied(X_bad[None])[0]
    X_seat, ok = gg.seat_search(np.stack([X_bad, X0]))
    assert ok.all() and gg.satisfied(X_seat).all()
    assert check_grasp(X_seat, P, dims, normals_O=N).valid.all()
    assert np.rad2deg(rotation_angle(X_seat[0, :3, :3], X0[:3, :3])) <= 2.5 + 1e-6
    np.testing.assert_allclose(X_seat[1], X0, atol=1e-12)          # already within: unchanged
    assert abs(gg.values(torch.as_tensor(X_seat[:1]))[0, 1]) < 5e-4    # re-centred
    reached = np.ones(20, bool)
    starts = [Start(np.zeros((20, 6)), X_bad, 0, 7, reached, "gpg"), Start(np.zeros((20, 6)), X0, 1, 8, reached, "gpg")]
    calls = []

    def follow(X, demo, frac=1.0):
        calls.append(demo)
        return Start(np.ones((20, 6)), X, demo, -1, np.arange(20) < round(20 * frac), "new")

    out = reseat_starts(starts, gg, lambda X: True, follow)
    assert calls == [0] and out[0].source == "gpg+seated" and out[0].grasp_index == 7
    assert gg.satisfied(out[0].X_OG[None])[0] and out[1] is starts[1]
    # a seated guess reaching 90% is taken; one reaching 60% is not, nor a grasp the verification's
    # check rejects: then the start within the bounds comes first
    out = reseat_starts(starts, gg, lambda X: True, lambda X, d: follow(X, d, 0.9))
    assert out[0].source == "gpg+seated" and out[0].reach_fraction == pytest.approx(0.9) and out[1] is starts[1]
    assert reseat_starts(starts, gg, lambda X: True, lambda X, d: follow(X, d, 0.6)) == [starts[1], starts[0]]
    assert reseat_starts(starts, gg, lambda X: False, follow) == [starts[1], starts[0]]


def test_t0_ranking_ignores_the_reach_along_the_demonstration(monkeypatch):
    """The sequential baseline's ranking (``rank_by="t0"``) knows only the first waypoint.

    A fake IK (``batched_ik``) reaches every first waypoint whose target lies at x < 1.5 m and,
    along the path, only targets at x < 0.5 m. Grasp A (x offset 1 m, best score) is reached at
    t = 0 only; B (no offset, worst score) all along; C (2 m, a middle score) not even at t = 0.
    Ranked by the trajectory: B, A, C; ranked at t = 0: A, B, C.
    """
    import jfto_drake.planning.starts as S

    def fake_ik(fk, X_target, q_init, q_lower, q_upper, iters=30, **kw):
        x = np.asarray(X_target)[:, 0, 3]
        err = np.where(x < (1.5 if iters == 40 else 0.5), 0.0, 1.0)
        return np.zeros((len(x), 6)), err, err

    monkeypatch.setattr(S, "batched_ik", fake_ik)
    T1 = 5
    X_WO = np.tile(np.eye(4), (1, T1, 1, 1))
    X_OG = np.tile(np.eye(4), (3, 1, 1))
    X_OG[0, 0, 3], X_OG[2, 0, 3] = 1.0, 2.0
    score = np.array([0.0, 1.0, 0.5])  # lower first
    lo, hi = -np.ones(6), np.ones(6)
    args = (None, lo, hi, np.zeros(6), X_WO, X_OG, 3, score)
    by_traj = S.make_starts_batched(*args)
    by_t0 = S.make_starts_batched(*args, rank_by="t0")
    assert [s.grasp_index for s in by_traj] == [1, 0, 2]
    assert [s.grasp_index for s in by_t0] == [0, 1, 2]
    assert by_t0[0].reached.tolist() == [True] + [False] * (T1 - 1)   # still followed (stage 2's guess)
    with pytest.raises(ValueError, match="rank_by"):
        S.make_starts_batched(*args, rank_by="reach")


def test_follow_grasps_equals_one_call_per_pair_and_the_ik_cache_reuses_solutions(piper_paths, monkeypatch):
    """``follow_grasps`` gives, for every (grasp, demonstration) pair at once, what ``make_starts_batched``
    gives for that pair alone (the same seeds per pair: bit for bit here); and with a ``cache`` a second
    ``make_starts_batched`` on the same inputs calls no IK and returns the same starts, while a change of
    the candidates misses the cache."""
    import jfto_drake.planning.starts as S

    piper, fk, X_WO, X_OG, _ = piper_paths
    X2 = _shift(X_OG, [0.0, 0.0, 0.01])
    pairs = [(X_OG, 1), (X2, 0), (X_OG, 0)]
    many = S.follow_grasps(fk, piper.q_lower, piper.q_upper, piper.q_home, X_WO, np.stack([p[0] for p in pairs]),
                           [p[1] for p in pairs], seed=0)
    for (X, d), s in zip(pairs, many):
        one = S.make_starts_batched(fk, piper.q_lower, piper.q_upper, piper.q_home, X_WO, X[None], 1, demos_to_use=[d])[0]
        np.testing.assert_array_equal(s.q, one.q)
        np.testing.assert_array_equal(s.reached, one.reached)
        assert s.demo == one.demo == d and np.array_equal(s.X_OG, X)
    assert S.follow_grasps(fk, piper.q_lower, piper.q_upper, piper.q_home, X_WO, np.zeros((0, 4, 4)), []) == []
    with pytest.raises(ValueError, match="demonstrations"):
        S.follow_grasps(fk, piper.q_lower, piper.q_upper, piper.q_home, X_WO, np.stack([X_OG, X2]), [0])

    cache: dict = {}
    args = (fk, piper.q_lower, piper.q_upper, piper.q_home, X_WO, np.stack([X2, X_OG]), 2)
    first = S.make_starts_batched(*args, cache=cache)
    calls = []
    real_ik = S.batched_ik
    monkeypatch.setattr(S, "batched_ik", lambda *a, **k: calls.append(1) or real_ik(*a, **k))
    again = S.make_starts_batched(*args, cache=cache, valid=np.array([False, True]))   # another ranking only
    assert calls == [] and len(cache) == 1
    assert {s.grasp_index: s.q.tobytes() for s in first} == {s.grasp_index: s.q.tobytes() for s in again}
    S.make_starts_batched(fk, piper.q_lower, piper.q_upper, piper.q_home, X_WO, np.stack([X_OG, X2]), 2, cache=cache)
    assert calls and len(cache) == 2                                   # other candidates: IK again


def test_reseat_starts_makes_the_new_guesses_in_one_follow_many_call(box_grasp):  # noqa: F811
    from jfto_drake.grasp.grasp_geometry import GraspGeometry, GraspGeometryCfg
    from jfto_drake.planning.starts import Start, reseat_starts

    P, N, dims, _ = box_grasp
    gg = GraspGeometry(P, dims, GraspGeometryCfg(n_points=1000), normals_O=N)
    X0 = np.eye(4)
    X0[:3, :3] = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    c, s = np.cos(np.deg2rad(10.0)), np.sin(np.deg2rad(10.0))
    D = np.eye(4)
    D[:2, :2] = [[c, -s], [s, c]]
    X_bad = _shift(X0 @ D, [0.0, 0.002, 0.0])
    reached = np.ones(20, bool)
    starts = [Start(np.zeros((20, 6)), X_bad, 3, 7, reached, "gpg"), Start(np.zeros((20, 6)), X0, 1, 8, reached, "gpg"),
              Start(np.zeros((20, 6)), X_bad.copy(), 2, 9, reached, "human")]
    batches = []

    def follow_many(Xs, demos):
        batches.append(list(demos))
        return [Start(np.ones((20, 6)), X, d, -1, reached, "new") for X, d in zip(Xs, demos)]

    def follow(X, demo):
        raise AssertionError("follow_many was given: follow must not be called")

    out = reseat_starts(starts, gg, lambda X: True, follow, follow_many=follow_many)
    assert batches == [[3, 2]]                                         # one call, the two starts outside the bounds
    assert [s.source for s in out] == ["gpg+seated", "gpg", "human+seated"]
    assert [s.grasp_index for s in out] == [7, 8, 9] and out[1] is starts[1]


def test_grasp_geometry_rank_is_stored_and_keyed(box_grasp, tmp_path, monkeypatch):  # noqa: F811
    """The rank of the candidates by the smooth grasp tests is written once and read back (no second
    computation); other settings of the tests are another key."""
    from dataclasses import replace

    from jfto_drake.grasp.grasp_geometry import GraspGeometry, GraspGeometryCfg
    from jfto_drake.task_models import grasp_geometry_rank_cached

    P, N, dims, _ = box_grasp
    gg = GraspGeometry(P, dims, GraspGeometryCfg(n_points=1000), normals_O=N)
    X0 = np.eye(4)
    X0[:3, :3] = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    X = np.stack([X0, _shift(X0, [0.0, 0.004, 0.0]), _shift(X0, [0.3, 0.0, 0.0])])
    r = grasp_geometry_rank_cached(gg, X, tmp_path)
    np.testing.assert_array_equal(r, gg.rank(X))
    assert r[0] == 0.0 and r[2] == 2.0
    assert len(list(tmp_path.glob("grasp_geometry_rank_*.npy"))) == 1
    monkeypatch.setattr(GraspGeometry, "rank", lambda self, X: (_ for _ in ()).throw(AssertionError("recomputed")))
    np.testing.assert_array_equal(grasp_geometry_rank_cached(gg, X, tmp_path), r)
    g2 = GraspGeometry(P, dims, replace(gg.cfg, centre_tol_m=0.001), normals_O=N)
    with pytest.raises(AssertionError, match="recomputed"):
        grasp_geometry_rank_cached(g2, X, tmp_path)
