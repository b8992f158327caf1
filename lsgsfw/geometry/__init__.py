"""Geometry: so(3)/se(3), quaternions (wxyz), slerp, pose midpoints and pose errors."""

from .se3 import (
    apply_increment,
    camera_center,
    center_error,
    invert_pose,
    look_at,
    make_pose,
    pose_from_qvec_tvec,
    pose_from_rotation_center,
    pose_midpoint,
    pose_to_qvec_tvec,
    rotation_error_deg,
    se3_exp,
)
from .so3 import hat, quat_slerp, quat_to_axis_angle, quat_to_rotmat, rotation_angle_deg, rotmat_to_quat, so3_exp, so3_log

__all__ = [
    "apply_increment", "camera_center", "center_error", "invert_pose", "look_at", "make_pose",
    "pose_from_qvec_tvec", "pose_from_rotation_center", "pose_midpoint", "pose_to_qvec_tvec",
    "rotation_error_deg", "se3_exp", "hat", "quat_slerp", "quat_to_axis_angle", "quat_to_rotmat",
    "rotation_angle_deg", "rotmat_to_quat", "so3_exp", "so3_log",
]
