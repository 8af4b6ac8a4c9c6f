"""The feasibility ascent's line search, one model evaluation per step, against its plain form:
each step evaluates the logit and its gradient at the current poses, tries a step, and keeps
it where the logit does not fall. Random weights: the bookkeeping does not depend on them."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from jfto_drake import geometry as G
from jfto_drake.grasp import GraspModel
from jfto_drake.grasp.encoding import EncodingCfg
from jfto_drake.grasp.mlp import make_torch_mlp, torch_mlp_weights
from jfto_drake.grasp.refine import ascend_feasibility


def _plain_ascent(model, X0, steps, step=0.05, l_t=0.01, l_r=0.15, min_step=1e-3, grow=1.5):
    X = np.array(X0, dtype=float)
    D = np.array([l_t * l_t] * 3 + [l_r * l_r] * 3)
    s = np.full(len(X), step)
    for _ in range(steps):
        z_now, g = model.logit_grad(X)
        norm = np.sqrt(np.einsum("ni,i,ni->n", g, D, g))[:, None]
        X_try = G.perturb(X, s[:, None] * D * g / np.maximum(norm, 1e-12))
        up = model.logit(X_try) >= z_now
        X[up] = X_try[up]
        s = np.where(up, np.minimum(s * grow, step), np.maximum(s * 0.5, min_step))
    return X


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(3)
    enc = EncodingCfg(half_width=0.15, rotation="axes", n_bands_pos=5, n_bands_rot=3)
    return GraspModel(enc, (32, 32), torch_mlp_weights(make_torch_mlp(enc.dim, (32, 32))))


@pytest.mark.parametrize("n, steps", [(3, 0), (3, 1), (3, 7), (300, 12)])
def test_ascent_equals_the_plain_two_evaluation_loop(model, n, steps):
    rng = np.random.default_rng(n + steps)
    X0 = G.perturb(np.repeat(np.eye(4)[None], n, 0), np.c_[rng.normal(size=(n, 3)) * 0.05, rng.normal(size=(n, 3))])
    X = ascend_feasibility(model, X0, steps=steps)
    np.testing.assert_array_equal(X, _plain_ascent(model, X0, steps))
    assert np.all(model.logit(X) >= model.logit(X0))
    if steps >= 7:
        assert np.mean(model.logit(X) > model.logit(X0) + 1e-9) > 0.5   # most poses moved up
