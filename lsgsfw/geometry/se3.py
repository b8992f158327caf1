"""Rigid poses (``cam_from_world`` 4x4), se(3) increments, camera centres, midpoints and errors."""

from __future__ import annotations

import torch

from .so3 import hat, one_minus_cos_over_theta2, quat_slerp, quat_to_rotmat, rotation_angle_deg, rotmat_to_quat, so3_exp


def make_pose(R: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """``[..., 4, 4]`` pose from rotation ``[..., 3, 3]`` and translation ``[..., 3]``."""
    pose = torch.zeros(*R.shape[:-2], 4, 4, dtype=R.dtype, device=R.device)
    pose[..., :3, :3] = R
    pose[..., :3, 3] = t
    pose[..., 3, 3] = 1.0
    return pose


def pose_from_qvec_tvec(qvec, tvec, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """``[4, 4]`` cam_from_world from a COLMAP qvec (wxyz) and tvec."""
    q = torch.as_tensor(qvec, dtype=dtype)
    t = torch.as_tensor(tvec, dtype=dtype)
    return make_pose(quat_to_rotmat(q), t)


def pose_to_qvec_tvec(cam_from_world: torch.Tensor) -> tuple[list[float], list[float]]:
    """COLMAP qvec (wxyz, w >= 0) and tvec lists of a ``[4, 4]`` pose."""
    q = rotmat_to_quat(cam_from_world[:3, :3].double())
    return q.tolist(), cam_from_world[:3, 3].double().tolist()


def invert_pose(pose: torch.Tensor) -> torch.Tensor:
    """Inverse of rigid poses ``[..., 4, 4]``."""
    R = pose[..., :3, :3]
    t = pose[..., :3, 3]
    Rt = R.transpose(-1, -2)
    return make_pose(Rt, -(Rt @ t[..., None])[..., 0])


def camera_center(cam_from_world: torch.Tensor) -> torch.Tensor:
    """World position ``[..., 3]`` of the camera centre, ``-R^T t``."""
    R = cam_from_world[..., :3, :3]
    t = cam_from_world[..., :3, 3]
    return -(R.transpose(-1, -2) @ t[..., None])[..., 0]


def pose_from_rotation_center(R: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
    """cam_from_world ``[..., 4, 4]`` from world-to-camera rotation and camera centre ``[..., 3]``."""
    return make_pose(R, -(R @ center[..., None])[..., 0])


def se3_exp(xi: torch.Tensor) -> torch.Tensor:
    """Exponential map of se(3) twists ``xi = [rho (3), phi (3)]`` ``[..., 6]`` to ``[..., 4, 4]``.

    The increment is applied by left multiplication, ``cam_from_world <- se3_exp(xi) @ cam_from_world``,
    so ``phi`` rotates about the *camera* axes and ``rho`` translates in camera coordinates (to first order).
    """
    rho, phi = xi[..., :3], xi[..., 3:]
    R = so3_exp(phi)
    theta2 = (phi * phi).sum(-1, keepdim=True)[..., None]
    small = theta2 < 1e-8
    theta2_safe = torch.where(small, torch.ones_like(theta2), theta2)
    theta = theta2_safe.sqrt()
    b = torch.where(small, 0.5 - theta2 / 24.0, one_minus_cos_over_theta2(theta))
    c = torch.where(small, 1.0 / 6.0 - theta2 / 120.0, (theta - torch.sin(theta)) / (theta2_safe * theta))
    K = hat(phi)
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device).expand_as(K)
    V = eye + b * K + c * (K @ K)
    return make_pose(R, (V @ rho[..., None])[..., 0])


def apply_increment(xi: torch.Tensor, cam_from_world: torch.Tensor) -> torch.Tensor:
    """``se3_exp(xi) @ cam_from_world`` for ``xi`` ``[..., 6]`` and poses ``[..., 4, 4]``."""
    return se3_exp(xi) @ cam_from_world


def pose_midpoint(pose_a: torch.Tensor, pose_b: torch.Tensor, t: float = 0.5) -> torch.Tensor:
    """Geometric interpolation of two cam_from_world poses: centres linearly, rotations by slerp."""
    qa = rotmat_to_quat(pose_a[:3, :3])
    qb = rotmat_to_quat(pose_b[:3, :3])
    R = quat_to_rotmat(quat_slerp(qa, qb, t))
    center = (1 - t) * camera_center(pose_a) + t * camera_center(pose_b)
    return pose_from_rotation_center(R, center)


def rotation_error_deg(est_cam_from_world: torch.Tensor, gt_cam_from_world: torch.Tensor) -> torch.Tensor:
    """Angle in degrees of ``R_est R_gt^T`` ``[...]``."""
    R_est = est_cam_from_world[..., :3, :3].double()
    R_gt = gt_cam_from_world[..., :3, :3].double()
    return rotation_angle_deg(R_est @ R_gt.transpose(-1, -2))


def center_error(est_cam_from_world: torch.Tensor, gt_cam_from_world: torch.Tensor) -> torch.Tensor:
    """Distance between the camera centres ``[...]`` in scene units."""
    return (camera_center(est_cam_from_world.double()) - camera_center(gt_cam_from_world.double())).norm(dim=-1)


def look_at(center: torch.Tensor, target: torch.Tensor, up: torch.Tensor | None = None) -> torch.Tensor:
    """cam_from_world ``[4, 4]`` of a camera at ``center`` looking at ``target`` (OpenCV axes).

    ``up`` is the world direction that should appear upwards in the image (default +z).
    """
    center = torch.as_tensor(center, dtype=torch.float64)
    target = torch.as_tensor(target, dtype=torch.float64)
    up = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64) if up is None else torch.as_tensor(up, dtype=torch.float64)
    z = target - center
    z = z / z.norm()
    x = torch.linalg.cross(z, up)  # image right; then y = z x x points to image down, i.e. -up
    if x.norm() < 1e-9:  # looking along up: pick any perpendicular x
        x = torch.linalg.cross(z, torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
    x = x / x.norm()
    y = torch.linalg.cross(z, x)
    R = torch.stack([x, y, z])  # rows: camera axes in world coordinates
    return pose_from_rotation_center(R, center)
