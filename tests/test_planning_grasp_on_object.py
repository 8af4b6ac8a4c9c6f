"""Keeping the grasp on the object: the geometric verification and the S_O objective term.

Integration found a ``jfto plan --task cup`` plan verified with G 0.68 m from the cup
(the classifier alone accepted it). These tests plant that fault: in verification with
the grasp module's real ``check_grasp`` on a box, and in the optimisation with a toy
grasp score that pulls G away from the object.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake.planning.adam import AdamCfg, solve_adam
from jfto_drake.planning.objective import ObjectiveCfg
from jfto_drake.planning.program import add_cost, build_trajectory_program
from jfto_drake.planning.solvers import SnoptCfg, solve_program
from jfto_drake.planning.verify import PathCheck, geometric_grasp_checker, verify_plan

from test_planning_objective import _objective, toy  # noqa: F401  (fixture)


def _box_mesh(sx: float, sy: float, sz: float):
    """Closed, outward-wound box mesh (V (8, 3), F (12, 3)) centred at the origin."""
    V = np.array([[x, y, z] for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2) for z in (-sz / 2, sz / 2)])
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return V, F


@pytest.fixture(scope="module")
def box_grasp():
    """A box 3 x 3 x 10 cm with mesh normals, the robot's gripper, and one GPG grasp on it."""
    from jfto_drake.grasp import GPGCfg, gripper_dims, sample_gpg
    from jfto_drake.grasp.cloud import mesh_points_normals
    from jfto_drake.robot import Piper

    P, N = mesh_points_normals(*_box_mesh(0.03, 0.03, 0.10), 3000, seed=0)
    dims = gripper_dims(Piper().gripper)
    X = sample_gpg(P, dims, GPGCfg(), 0, normals_O=N).X_OG
    assert len(X) > 0
    return P, N, dims, np.asarray(X[0])


def _no_collision(q, X_OG):
    return PathCheck(min_clearance_m=1.0, in_collision=False)


def test_verification_rejects_grasp_moved_off_the_object(box_grasp):
    P, N, dims, X_OG = box_grasp
    check = geometric_grasp_checker(P, N, dims)
    q = np.zeros((3, 6))
    lim = np.full(6, 3.0)
    ok = verify_plan(q, X_OG, -lim, lim, lim, 0.5, _no_collision, lambda X: 0.99, grasp_check=check)
    assert ok.success and ok.grasp_valid and ok.grasp_failed_tests == []
    # flushness is reported beside the verdict (not checked): finite for a grasp with points between the pads
    assert np.isfinite([ok.grasp_seat_rotation_deg, ok.grasp_flush_tilt_deg, ok.grasp_contact_offset_m]).all()
    d_ok = np.linalg.norm(P - X_OG[:3, 3], axis=1).min()
    assert ok.grasp_to_object_m == pytest.approx(d_ok, abs=1e-12) and d_ok < 0.02
    # planted fault: the same grasp 0.2 m away; the classifier stand-in still accepts it
    X_far = X_OG.copy()
    X_far[:3, 3] += X_OG[:3, :3] @ np.array([0.2, 0.0, 0.0])
    v = verify_plan(q, X_far, -lim, lim, lim, 0.5, _no_collision, lambda X: 0.99, grasp_check=check)
    assert not v.success and not v.grasp_valid
    assert v.grasp_failed_tests and "too_few_points" in v.grasp_failed_tests
    msg = [f for f in v.failures if "grasp" in f]
    assert len(msg) == 1 and "geometric" in msg[0]
    assert v.grasp_to_object_m == pytest.approx(np.linalg.norm(P - X_far[:3, 3], axis=1).min(), abs=1e-12)
    assert v.grasp_to_object_m > 0.1


def test_grasp_on_object_term_closed_form_and_gradient(toy):  # noqa: F811
    fk, s, q_star, X_WO_demo = toy
    p_obj = torch.tensor([[0.1, -0.05, 0.02]], dtype=torch.float64)
    cfg = ObjectiveCfg(beta=0.0, gamma=0.0, smooth_weight=0.0, grasp_contact_weight=100.0)
    obj = _objective(toy, cfg=cfg, grasp_points_O=p_obj)
    q = (q_star + 0.05 * torch.randn_like(q_star))[None]
    X_OG = obj.grasp_and_object(q)[1]
    d = float((p_obj[0] - X_OG[0, :3, 3]).norm())
    h = max(d - cfg.grasp_contact_tol_m, 0.0)
    assert d > 0.05
    t = obj.terms(q)
    assert float(t["S_O"][0]) == pytest.approx(np.sqrt(h * h + 1e-6) - 1e-3, rel=1e-9)
    off = _objective(toy, cfg=ObjectiveCfg(beta=0.0, gamma=0.0, smooth_weight=0.0, grasp_contact_weight=0.0),
                     grasp_points_O=p_obj).terms(q)
    assert float(t["score"][0]) == pytest.approx(float(off["score"][0]) - 100.0 * float(t["S_O"][0]), rel=1e-12)
    # an object point at G's origin: no penalty
    on = _objective(toy, cfg=cfg, grasp_points_O=X_OG[:, :3, 3].detach()).terms(q)
    assert float(on["S_O"][0]) == 0.0
    # gradient of the flat cost through q_0 (S_O depends on the grasp only)
    vg = obj.flat_cost()
    x = q[0].numpy().reshape(-1)
    _, g = vg(x)
    for i in range(6):
        e = np.zeros_like(x)
        e[i] = 1e-6
        fd = (vg(x + e)[0] - vg(x - e)[0]) / 2e-6
        assert g[i] == pytest.approx(fd, rel=1e-5, abs=1e-6)


def test_optimisation_keeps_the_grasp_on_the_object(toy):  # noqa: F811
    """A grasp score that pulls G 0.2 m off the object: without S_O the solvers follow it,
    with S_O (default weight) G stays within the tolerance of the object."""
    fk, s, q_star, X_WO_demo = toy
    X_OG0 = (GT_inv(X_WO_demo[0]) @ fk.X_WG(q_star[:1]))[0]
    rng = np.random.default_rng(0)
    pts_O = X_OG0[:3, 3].numpy() + rng.normal(scale=0.005, size=(200, 3))   # object around the grasp
    p_far = X_OG0[:3, 3] + torch.tensor([0.2, 0.0, 0.0], dtype=torch.float64)

    def pull(X_OG):  # linear pull towards p_far, 16 per m at beta = 0.8
        return -20.0 * torch.sqrt(((X_OG[:, :3, 3] - p_far) ** 2).sum(-1) + 1e-12)

    dists = {}
    for w in (0.0, 100.0):
        cfg = ObjectiveCfg(alpha=0.01, beta=0.8, gamma=0.0, smooth_weight=1e-3, grasp_contact_weight=w)
        obj = _objective(toy, cfg=cfg, grasp_score=pull, grasp_points_O=torch.as_tensor(pts_O))
        tp = build_trajectory_program(len(s), fk.q_lower, fk.q_upper, fk.v_max, dt=0.25, q_init=q_star.numpy())
        add_cost(tp, obj.flat_cost(), "jfto_objective")
        res = solve_program(tp, SnoptCfg())
        ares = solve_adam(obj.score, q_star.numpy()[None], fk.q_lower, fk.q_upper, fk.v_max, 0.25,
                          AdamCfg(lr=0.01, iterations=300))
        for name, qq in (("snopt", res.q), ("adam", ares.q)):
            X_OG = obj.grasp_and_object(torch.as_tensor(qq)[None])[1][0]
            dists[(name, w)] = float(np.linalg.norm(pts_O - X_OG[:3, 3].numpy(), axis=1).min())
    assert dists[("snopt", 0.0)] > 0.1, dists          # the fault: the grasp leaves the object
    assert dists[("adam", 0.0)] > 0.06, dists
    tol = ObjectiveCfg().grasp_contact_tol_m
    assert dists[("snopt", 100.0)] < tol + 0.005, dists
    assert dists[("adam", 100.0)] < tol + 0.005, dists


def GT_inv(X):
    from jfto_drake.geometry import lie_torch as GT

    return GT.se3_inverse(X)


def test_models_use_the_mesh_normals_and_the_robot_gripper():
    """figure8 (a bowl): GPG with the mesh's normals finds grasps; grasp_gripper is gripper_dims."""
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import shipped_task_dir
    from jfto_drake.grasp import gripper_dims
    from jfto_drake.task_models import grasp_candidates_O, grasp_gripper, object_normals_O
    from jfto_drake.robot import Piper

    piper = Piper()
    g = grasp_gripper(piper)
    ref = gripper_dims(piper.gripper)
    assert g.max_opening == ref.max_opening and np.array_equal(g.palm_box, ref.palm_box)
    demos = DemoSet.load(shipped_task_dir("figure8"))
    P, N = object_normals_O(demos)
    assert P.shape == N.shape == (5000, 3)
    np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0, atol=1e-9)
    c = grasp_candidates_O(demos, g, np.zeros((0, 4, 4)), n_near=8, n_spread=8, flipped=False)
    assert len(c) == 16
    # each GPG grasp followed by its twin turned half a turn about z_G (same contacts)
    c2, src = grasp_candidates_O(demos, g, np.zeros((0, 4, 4)), n_near=8, n_spread=8,
                                 return_sources=True)
    assert len(c2) == 32 and list(src[:2]) == ["gpg_near_human", "gpg_near_human+flip"]
    np.testing.assert_allclose(c2[1], c2[0] @ np.diag([-1.0, -1.0, 1.0, 1.0]), atol=1e-12)
