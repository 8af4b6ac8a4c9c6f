"""The cup planning context the numpy-route tests share: the real Piper and torch FK, a random-weight
grasp classifier of the default architecture (no training: the routes, not the models, are under
test), the cup's human grasps, and the first human grasp reached by IK at t = 0."""
from __future__ import annotations

import numpy as np
import torch


def cup_context(n_waypoints: int, density=None, field=None, grasp_score_fn=None):
    """``(ctx, q0, X_WG0)``: the context (smooth grasp tests off) and the grasp at t = 0."""
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.data.registry import resolve_task
    from jfto_drake.grasp.encoding import EncodingCfg
    from jfto_drake.grasp.model import GraspModel, GraspModelCfg, make_torch_mlp, torch_mlp_weights
    from jfto_drake.planning.fk_cache import SharedFK
    from jfto_drake.task_models import carry_opening, human_grasps_gripper_O
    from jfto_drake.planning.problem import PlanningContext, ProblemCfg
    from jfto_drake.robot import Piper, PiperTorchFK

    torch.manual_seed(0)
    demos = DemoSet.load(resolve_task("cup"))
    piper = Piper()
    opening = carry_opening(demos, piper)
    enc, hidden = EncodingCfg(), GraspModelCfg().hidden
    model = GraspModel(enc, hidden, torch_mlp_weights(make_torch_mlp(enc.dim, hidden)))
    density = density(demos) if callable(density) else density
    field = field(demos) if callable(field) else field
    ctx = PlanningContext(demos=demos, piper=piper, fk=SharedFK(PiperTorchFK(piper), opening), density=density,
                          grasp_model=model, field=field, X_OG_human=human_grasps_gripper_O(demos),
                          cfg=ProblemCfg(n_waypoints=n_waypoints, grasp_geometry_constraint=False), opening=opening,
                          grasp_score_fn=grasp_score_fn)
    X_WG0 = ctx.X_WO_demos[0, 0] @ ctx.X_OG_human[0]
    q0, _ = piper.ik(X_WG0)
    return ctx, np.asarray(q0, float), X_WG0
