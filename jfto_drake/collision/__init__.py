"""jfto_drake.collision: distance fields from the scene cloud, S_C, and verification.

Public names::

    from jfto_drake.collision import (ExactDistanceField, GridDistanceField, LearnedDistanceField,
                                      collision_score_torch, RobotSceneCollision, verify_trajectory)
    field = GridDistanceField.from_points(demos.scene_points_W)   # the planner's field
    S_C = collision_score_torch(field, points_W, radii, margin=0.01)  # (B,)
    result = verify_trajectory(piper, q, demos.scene_points_W, X_OG, demos.object_points_O)
    windows = task_windows(demos)   # lift-off window + contact phases: give the cost and the verifier the same
    RobotSceneCollision(piper, field, demos.object_points_O, windows=windows)
    verify_trajectory(..., windows=windows)

Heavy dependencies (torch, pydrake) load on first use of the names that need them.
"""
from __future__ import annotations

from jfto_drake.collision.fields import DistanceField, ExactDistanceField, GridDistanceField
from jfto_drake.collision.score import DEFAULT_MARGIN_M, collision_score_torch
from jfto_drake.collision.solid import HeightmapSolid, SceneCloudError

_LAZY = {
    "LearnedDistanceField": "jfto_drake.collision.learned",
    "LearnedFieldCfg": "jfto_drake.collision.learned",
    "RobotSceneCollision": "jfto_drake.collision.robot_terms",
    "CollisionCfg": "jfto_drake.collision.robot_terms",
    "SceneClearanceConstraint": "jfto_drake.collision.constraints",
    "SelfCollision": "jfto_drake.collision.constraints",
    "add_self_collision_constraints": "jfto_drake.collision.constraints",
    "verify_trajectory": "jfto_drake.collision.verify",
    "scene_verifier": "jfto_drake.collision.verify",
    "SceneVerifier": "jfto_drake.collision.verify",
    "SceneVerifyCfg": "jfto_drake.collision.verify",
    "VerificationResult": "jfto_drake.collision.verify",
    "CollisionWindows": "jfto_drake.collision.windows",
    "ContactPhase": "jfto_drake.collision.windows",
    "task_windows": "jfto_drake.collision.windows",
    "liftoff_waypoints": "jfto_drake.collision.windows",
}

__all__ = ["DEFAULT_MARGIN_M", "DistanceField", "ExactDistanceField", "GridDistanceField", "HeightmapSolid",
           "SceneCloudError", "collision_score_torch", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
