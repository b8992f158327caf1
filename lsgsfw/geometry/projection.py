"""Pinhole projection helpers (pixel centres at +0.5, OpenCV axes)."""

from __future__ import annotations

import torch

from ..types import Camera
from .se3 import invert_pose


def pixel_ray_camera(pixel: torch.Tensor, camera: Camera) -> torch.Tensor:
    """Camera-frame ray ``[..., 3]`` with z = 1 through continuous pixel coordinates ``[..., 2]``."""
    K = camera.K.to(pixel.dtype)
    x = (pixel[..., 0] - K[0, 2]) / K[0, 0]
    y = (pixel[..., 1] - K[1, 2]) / K[1, 1]
    return torch.stack([x, y, torch.ones_like(x)], -1)


def project_to_pixels(points_camera: torch.Tensor, camera: Camera, min_depth: float = 1e-6) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Continuous pixel coordinates ``u``, ``v`` ``[...]`` of camera-frame points ``[..., 3]`` (pixel
    centres at +0.5: ``floor`` gives the pixel) and the bool ``[...]`` of those in front (z >
    ``min_depth``); points behind get finite, meaningless coordinates (z replaced by 1)."""
    z = points_camera[..., 2]
    in_front = z > min_depth
    safe_z = torch.where(in_front, z, torch.ones_like(z))
    u = camera.fx * points_camera[..., 0] / safe_z + camera.cx
    v = camera.fy * points_camera[..., 1] / safe_z + camera.cy
    return u, v, in_front


def backproject_pixel(
    pixel: torch.Tensor,
    depth: torch.Tensor,
    alpha: torch.Tensor,
    camera: Camera,
    cam_from_world: torch.Tensor,
    radius: int = 2,
    min_alpha: float = 0.5,
) -> tuple[torch.Tensor, float] | None:
    """World point ``[3]`` and its depth at ``pixel`` ``[2]`` from an expected-depth map ``[H, W]``.

    The depth is the mean over the ``(2r+1)^2`` neighbourhood of pixels whose alpha is at least
    ``min_alpha`` (low-alpha pixels have unreliable expected depth). ``None`` when no pixel qualifies.
    """
    height, width = depth.shape
    col = int(torch.clamp(pixel[0].floor(), 0, width - 1))
    row = int(torch.clamp(pixel[1].floor(), 0, height - 1))
    r0, r1 = max(0, row - radius), min(height, row + radius + 1)
    c0, c1 = max(0, col - radius), min(width, col + radius + 1)
    window_depth = depth[r0:r1, c0:c1].double()
    valid = (alpha[r0:r1, c0:c1] >= min_alpha) & (window_depth > 0) & torch.isfinite(window_depth)
    if not bool(valid.any()):
        return None
    d = float(window_depth[valid].mean())
    point_cam = pixel_ray_camera(pixel.double(), camera) * d
    world_from_cam = invert_pose(cam_from_world.double())
    point_world = world_from_cam[:3, :3] @ point_cam + world_from_cam[:3, 3]
    return point_world, d
