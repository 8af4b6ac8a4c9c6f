"""SE(3) math. ``jfto_drake.geometry`` is numpy; ``jfto_drake.geometry.lie_torch`` mirrors it in torch.

Importing this package does not import torch.
"""
from .lie import (
    hat,
    vee,
    cross3,
    so3_exp,
    so3_log,
    so3_right_jacobian_inv,
    se3_exp,
    se3_log,
    se3_inverse,
    se3_compose,
    make_pose,
    perturb,
    pose_to_vec6,
    vec6_to_pose,
    pose_distance,
    rotation_angle,
    random_rotations,
    matrix_to_quat,
    quat_to_matrix,
    quat_to_rotvec,
    haar_log_density_expcoords,
    project_to_so3,
    orthonormality_error,
)

rotvec_to_matrix = so3_exp
matrix_to_rotvec = so3_log

__all__ = [
    "cross3",
    "hat", "vee", "so3_exp", "so3_log", "so3_right_jacobian_inv", "se3_exp", "se3_log", "se3_inverse", "se3_compose",
    "make_pose", "perturb", "pose_to_vec6", "vec6_to_pose", "pose_distance", "rotation_angle",
    "random_rotations", "matrix_to_quat", "quat_to_matrix", "quat_to_rotvec",
    "haar_log_density_expcoords", "project_to_so3", "orthonormality_error",
    "rotvec_to_matrix", "matrix_to_rotvec",
]
