"""jfto_drake.grasp: GPG antipodal sampler, independent check, feasibility classifier, S_G.

Public names (contract 4)::

    sample_gpg_grasps(object_points_O, gripper, mu=0.5, seed=0) -> (K, 4, 4) X_OG
    sample_gpg(object_points_O, gripper, config, seed)          -> GPGResult
    check_grasp(X_OG, object_points_O, gripper, ...)             -> CheckResult
    GraspModel.fit(object_points_O, seed=0, gripper=None, progress=None)
    grasp_score_torch(model, X_OG, X_OG_human, lam, gamma, tau)  # S_G, also grasp_score (numpy)
    human_pinch_to_gripper(X_WH=None, hand_keypoints_W=None)    -> X_WG
    ascend_feasibility(model, X_OG, steps)                       -> refined X_OG
    grasp_width(X_OG, object_points_O, gripper)                  -> (K,) width between the pads

Importing this package imports numpy and scipy only; torch and open3d load on use.
"""
from .check import CheckResult, check_grasp
from .criteria import GraspCriteria
from .gpg import GPGCfg, GPGResult, sample_gpg, sample_gpg_grasps
from .gripper import GripperDims, gripper_dims
from .human import human_grasps_O, human_pinch_to_gripper, pinch_from_keypoints
from .model import GraspModel, GraspModelCfg
from .refine import ascend_feasibility
from .score import grasp_score, grasp_score_grad, grasp_score_torch, human_distance, human_distance_torch
from .width import grasp_width

__all__ = [
    "CheckResult", "check_grasp", "GraspCriteria", "GPGCfg", "GPGResult", "sample_gpg",
    "sample_gpg_grasps", "GripperDims", "gripper_dims", "human_grasps_O", "human_pinch_to_gripper",
    "pinch_from_keypoints", "GraspModel", "GraspModelCfg", "grasp_score", "grasp_score_grad",
    "grasp_score_torch", "human_distance", "human_distance_torch", "ascend_feasibility", "grasp_width",
]
