"""The coarse sphere set of the optimizer's collision cost: containment, coverage, use."""
from __future__ import annotations

import collections

import numpy as np
import pytest
import torch

from jfto_drake.planning.coarse_spheres import CoarseSphereCfg, CoarseSpherePiper, coarse_sphere_set, enclosing_sphere


@pytest.fixture(scope="module")
def piper():
    from jfto_drake.robot import Piper

    return Piper()


def test_enclosing_sphere_closed_forms():
    """Two spheres: the smallest container has radius (d + r1 + r2) / 2; one sphere: itself."""
    C = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    c, r = enclosing_sphere(C, np.array([0.01, 0.03]))
    assert r == pytest.approx((0.1 + 0.04) / 2, abs=1e-7)
    np.testing.assert_allclose(c, [0.06, 0.0, 0.0], atol=1e-3)  # radius flat to 2nd order off the axis
    c1, r1 = enclosing_sphere(C[:1], np.array([0.02]))
    assert r1 == pytest.approx(0.02) and np.allclose(c1, 0.0)
    # equal spheres on a regular tetrahedron (edge a): centre at the centroid, radius a sqrt(6)/4 + r
    a, r_eq = 0.08, 0.012
    T = a / np.sqrt(2) * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / 2 + [0.3, -0.1, 0.2]
    ct, rt = enclosing_sphere(T, np.full(4, r_eq))
    assert rt == pytest.approx(a * np.sqrt(6) / 4 + r_eq, abs=1e-7)
    np.testing.assert_allclose(ct, T.mean(0), atol=1e-5)
    # a sphere inside another: the outer one
    co, ro = enclosing_sphere(np.array([[0.0, 0, 0], [0.01, 0, 0]]), np.array([0.05, 0.01]))
    assert ro == pytest.approx(0.05, abs=1e-7) and np.allclose(co, 0.0, atol=1e-5)
    with pytest.raises(ValueError, match="centres"):
        enclosing_sphere(np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError, match="excess_m"):
        CoarseSphereCfg(excess_m=-1.0)


@pytest.mark.parametrize("excess", [0.01, 0.02])
def test_coarse_spheres_contain_their_fine_spheres(piper, excess):
    fine = piper.sphere_set
    coarse, members = coarse_sphere_set(fine, CoarseSphereCfg(excess_m=excess))
    assert len(coarse) < len(fine)
    covered = np.concatenate(members)
    assert sorted(covered.tolist()) == list(range(len(fine)))          # each fine sphere exactly once
    for j, m in enumerate(members):
        assert all(fine.link_names[i] == coarse.link_names[j] for i in m)
        gap = np.linalg.norm(fine.centers_L[m] - coarse.centers_L[j], axis=1) + fine.radii[m] - coarse.radii[j]
        assert gap.max() <= 1e-12                                       # contained
        if len(m) > 1 and coarse.link_names[j] not in ("base_link",):
            # the excess bound holds wherever k-means could meet it within max_per_link
            n_link = collections.Counter(coarse.link_names)[coarse.link_names[j]]
            if n_link < 12:
                assert coarse.radii[j] <= fine.radii[m].max() + excess + 1e-9
    for finger in ("link7", "link8"):                                   # fingers kept fine
        np.testing.assert_array_equal(coarse.for_link(finger)[0], fine.for_link(finger)[0])


class _PlaneField:
    """Signed distance to the plane z = 0.2 (m): exact and 1-Lipschitz."""

    def distance(self, p):
        return np.asarray(p)[..., 2] - 0.2

    def distance_torch(self, p):
        return p[..., 2] - 0.2


def test_coarse_collision_cost_is_conservative(piper):
    """Through RobotSceneCollision: every fine sphere's clearance >= its coarse sphere's, so the
    coarse minimum clearance is a lower bound of the fine one, with fewer spheres."""
    from jfto_drake.collision import RobotSceneCollision
    from jfto_drake.robot import PiperTorchFK

    fk = PiperTorchFK(piper)
    coarse, _ = coarse_sphere_set(piper.sphere_set, CoarseSphereCfg(excess_m=0.02))
    f = RobotSceneCollision(piper, _PlaneField(), fk=fk)
    c = RobotSceneCollision(CoarseSpherePiper(piper, coarse), _PlaneField(), fk=fk)
    assert c.n_spheres < f.n_spheres / 2
    q = torch.as_tensor(np.random.default_rng(0).uniform(-0.8, 0.8, (1, 16, 6)))
    q[..., 2] = -q[..., 2].abs()
    d_f = f.clearance_torch(q)[0].amin(-1)
    d_c = c.clearance_torch(q)[0].amin(-1)
    assert torch.all(d_c <= d_f + 1e-12)
    assert torch.all(d_f - d_c <= 0.05)   # not uselessly conservative (coarse radii <= fine + 2 cm + centre shift)
